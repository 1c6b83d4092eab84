"""Tests of examples/scaleout_tracking.py (a tiny session, in this process)."""

from __future__ import annotations

import importlib.util
from pathlib import Path

import pytest

pytestmark = pytest.mark.slow  # a long end-to-end file: scheduled first (tests/conftest.py)

EXAMPLE = Path(__file__).resolve().parents[2] / "examples" / "scaleout_tracking.py"


def test_chunked_tracking_example(tmp_path, capsys):
    spec = importlib.util.spec_from_file_location("scaleout_tracking", EXAMPLE)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    assert mod.main(["--out", str(tmp_path), "--frames", "5", "--workers", "0", "--chunk", "2", "--size", "64", "--evals", "10"]) == 0
    out = capsys.readouterr().out
    assert "overlap of chunks [0, 1]" in out and "mean joint error over 5 frames" in out

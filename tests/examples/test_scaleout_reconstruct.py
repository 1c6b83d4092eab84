"""Tests of examples/scaleout_reconstruct.py (a tiny session, the tasks in this process)."""

from __future__ import annotations

import importlib.util
from pathlib import Path

import pytest

pytestmark = pytest.mark.slow  # a long end-to-end file: scheduled first (tests/conftest.py)

EXAMPLE = Path(__file__).resolve().parents[2] / "examples" / "scaleout_reconstruct.py"


def test_reconstruct_as_tasks_example(tmp_path, capsys):
    spec = importlib.util.spec_from_file_location("scaleout_reconstruct", EXAMPLE)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    assert mod.main(["--out", str(tmp_path), "--workers", "0", "--frames", "2"]) == 0
    out = capsys.readouterr().out
    assert "4/4 tasks of the run" in out and "the same" in out

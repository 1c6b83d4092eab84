"""Tests of examples/export_performance.py (a tiny synthetic reconstruction)."""

from __future__ import annotations

import importlib.util
from pathlib import Path

import numpy as np
import pytest

EXAMPLE = Path(__file__).resolve().parents[2] / "examples" / "export_performance.py"


@pytest.fixture(scope="module")
def example():
    spec = importlib.util.spec_from_file_location("export_performance", EXAMPLE)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def test_exports_every_format(example, tmp_path, capsys):
    pytest.importorskip("pxr", reason="usd-core is not installed")
    assert example.main(["--out", str(tmp_path), "--frames", "3", "--resolution", "8"]) == 0
    out = capsys.readouterr().out
    for name in ("performance.glb", "performance.usda", "performance.bvh", "performance.trc"):
        assert (tmp_path / name).is_file() and name in out
    assert len(list((tmp_path / "keypoints3d").glob("*.json"))) == 3
    from studiocap.export import read_performance
    from studiocap.export.gltf import read_glb

    perf = read_performance(tmp_path / "recon")
    assert np.abs(read_glb(tmp_path / "performance.glb").vertices - perf.vertices).max() < 1e-6


def test_bad_recon_exits_2(example, tmp_path, capsys):
    assert example.main(["--out", str(tmp_path), "--recon", str(tmp_path / "absent")]) == 2
    assert "no such reconstruction output folder" in capsys.readouterr().err

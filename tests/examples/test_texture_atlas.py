"""Tests of examples/texture_atlas.py (run small: 96 px cameras, a 128-texel atlas)."""

from __future__ import annotations

import importlib.util
from pathlib import Path

import cv2
import pytest

EXAMPLE = Path(__file__).resolve().parents[2] / "examples" / "texture_atlas.py"


def _load():
    spec = importlib.util.spec_from_file_location("texture_atlas", EXAMPLE)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def test_bakes_and_writes_an_atlas(tmp_path, capsys):
    pytest.importorskip("xatlas", reason="texture atlases need xatlas (the export extra)")
    assert _load().main(["--out", str(tmp_path), "--size", "96", "--atlas", "128"]) == 0
    for name in ("frame.obj", "frame.mtl", "frame.png", "frame.glb"):
        assert (tmp_path / name).is_file()
    assert (cv2.imread(str(tmp_path / "frame.png")).max(axis=2) > 0).mean() > 0.3
    assert "texels seen by a camera" in capsys.readouterr().out


def test_bad_arguments_exit_2(tmp_path, capsys):
    assert _load().main(["--out", str(tmp_path), "--atlas", "10"]) == 2
    assert "--atlas between 64 and 8192" in capsys.readouterr().err

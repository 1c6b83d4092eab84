"""Tests of examples/free_viewpoint.py (run small: 96 px, 3 views)."""

from __future__ import annotations

import importlib.util
from pathlib import Path

import cv2

EXAMPLE = Path(__file__).resolve().parents[2] / "examples" / "free_viewpoint.py"


def _load():
    spec = importlib.util.spec_from_file_location("free_viewpoint", EXAMPLE)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def test_renders_a_turntable_and_checks_the_hidden_camera(tmp_path, capsys):
    assert _load().main(["--out", str(tmp_path), "--size", "96", "--views", "3"]) == 0
    strip = cv2.imread(str(tmp_path / "turntable.png"))
    assert strip.shape == (96, 3 * 96, 3)
    for k in range(3):
        assert (strip[:, 96 * k: 96 * (k + 1)].max(axis=2) > 0).sum() > 200  # the actor shows
    assert cv2.imread(str(tmp_path / "hidden.png")).shape == (96, 3 * 96, 3)
    out = capsys.readouterr().out
    assert "PSNR" in out and "mask IoU" in out


def test_bad_arguments_exit_2(tmp_path, capsys):
    assert _load().main(["--out", str(tmp_path), "--size", "10"]) == 2
    assert "--size must be >= 64" in capsys.readouterr().err

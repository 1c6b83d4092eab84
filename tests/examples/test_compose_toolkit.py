"""Runs examples/compose_toolkit.py on small sizes and checks what it writes."""

from __future__ import annotations

import importlib.util
import subprocess
import sys
from pathlib import Path

import cv2
import numpy as np
import pytest

SCRIPT = Path(__file__).resolve().parents[2] / "examples" / "compose_toolkit.py"


def run(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, str(SCRIPT), *args], capture_output=True, text=True, timeout=120)


def test_example_writes_pngs_and_reports_energy(tmp_path):
    out = tmp_path / "pics"
    res = run(str(out), "--size", "64", "--cameras", "2", "--subdivisions", "2")
    assert res.returncode == 0, res.stderr
    names = sorted(p.name for p in out.glob("*.png"))
    assert names == sorted(f"c{k}_{n}.png" for k in range(2) for n in ("silhouette", "xor", "inner", "outer"))
    sil = cv2.imread(str(out / "c0_silhouette.png"), cv2.IMREAD_GRAYSCALE)
    assert sil.shape == (64, 64) and set(np.unique(sil)) == {0, 255}
    xor = cv2.imread(str(out / "c0_xor.png"))
    # red (model only) or blue (image only): the shift shows; grey where both
    assert ((xor[..., 2] == 255) | (xor[..., 0] == 255)).any()
    assert (xor == 128).all(axis=2).any()
    energy = int(res.stdout.split("E_F = ")[1].split()[0])
    assert energy > 0


def load_example():
    spec = importlib.util.spec_from_file_location("compose_toolkit", SCRIPT)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def test_example_without_shift_has_zero_energy(tmp_path, capsys):
    mod = load_example()
    assert mod.main([str(tmp_path / "zero"), "--size", "48", "--cameras", "1", "--subdivisions", "1", "--shift", "0"]) == 0
    assert "E_F = 0 px" in capsys.readouterr().out


def test_example_rejects_bad_arguments(tmp_path, capsys):
    mod = load_example()
    with pytest.raises(SystemExit) as info:
        mod.main([str(tmp_path), "--size", "2"])
    assert info.value.code == 2
    assert "--size must be >= 8" in capsys.readouterr().err

"""The fit_one_frame example runs, lowers EF and joint error, and writes its pictures."""

import contextlib
import importlib.util
import io
from pathlib import Path

import cv2
import pytest

ROOT = Path(__file__).resolve().parents[2]
spec = importlib.util.spec_from_file_location("fit_one_frame", ROOT / "examples" / "fit_one_frame.py")
example = importlib.util.module_from_spec(spec)
spec.loader.exec_module(example)


@pytest.fixture(scope="module")
def run(tmp_path_factory):
    """``main(--out DIR --size 128 --resolution 12 --seed 1)`` once for the module: returns
    ``(exit code, what it printed, DIR, the figures fit_one_frame returned to main)`` (the
    figures are the same with and without ``out``: it only adds the pictures)."""
    out = tmp_path_factory.mktemp("fit_one_frame")
    figures = []
    real = example.fit_one_frame
    buf = io.StringIO()
    with pytest.MonkeyPatch.context() as mp, contextlib.redirect_stdout(buf):
        mp.setattr(example, "fit_one_frame", lambda **kw: figures.append(real(**kw)) or figures[-1])
        rc = example.main(["--out", str(out), "--size", "128", "--resolution", "12", "--seed", "1"])
    return rc, buf.getvalue(), out, figures[0]


def test_example_fits_and_writes(run):
    rc, text, out, _ = run
    assert rc == 0
    assert "EF (XOR pixels over 8 cameras)" in text and "wrote overlays" in text
    for i in range(8):
        pic = cv2.imread(str(out / f"overlay_c{i}.png"))
        assert pic is not None and pic.shape == (128, 128, 3)
    assert (out / "fitted.ply").stat().st_size > 0


def test_example_figures_improve(run):
    f = run[3]  # example.fit_one_frame(size=128, resolution=12, seed=1), as main ran it
    assert f["ef_after_px"] < 0.5 * f["ef_before_px"]
    assert f["joint_error_after_m"] < 0.5 * f["joint_error_before_m"]
    assert f["iou_after"] > f["iou_before"]

"""The fit_one_frame example runs, lowers EF and joint error, and writes its pictures."""

import importlib.util
from pathlib import Path

import cv2

ROOT = Path(__file__).resolve().parents[2]
spec = importlib.util.spec_from_file_location("fit_one_frame", ROOT / "examples" / "fit_one_frame.py")
example = importlib.util.module_from_spec(spec)
spec.loader.exec_module(example)


def test_example_fits_and_writes(tmp_path, capsys):
    assert example.main(["--out", str(tmp_path), "--size", "128", "--resolution", "12"]) == 0
    text = capsys.readouterr().out
    assert "EF (XOR pixels over 8 cameras)" in text and "wrote overlays" in text
    for i in range(8):
        pic = cv2.imread(str(tmp_path / f"overlay_c{i}.png"))
        assert pic is not None and pic.shape == (128, 128, 3)
    assert (tmp_path / "fitted.ply").stat().st_size > 0


def test_example_figures_improve():
    f = example.fit_one_frame(size=128, resolution=12, seed=1)
    assert f["ef_after_px"] < 0.5 * f["ef_before_px"]
    assert f["joint_error_after_m"] < 0.5 * f["joint_error_before_m"]
    assert f["iou_after"] > f["iou_before"]

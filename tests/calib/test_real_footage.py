"""Calibration on real footage (../shared/data): caliscope's 4 webcams and Pose2Sim's intrinsics photos.

Skipped when the data folder is absent. The issue-15 figures are measured by
``bench/bench_calibrate_real.py``; these tests hold the calibration to them with a margin.
"""

from __future__ import annotations

import os
import sys
from pathlib import Path

import numpy as np
import pytest

DATA = Path(__file__).resolve().parents[2].parent / "shared" / "data"
sys.path.insert(0, str(Path(__file__).resolve().parents[2] / "bench"))


def need(name: str) -> Path:
    p = DATA / name
    if not p.is_dir():
        pytest.skip(f"real data {p} absent")
    return p


pytestmark = pytest.mark.slow  # two calibrations of real footage: scheduled first (tests/conftest.py)


@pytest.fixture(scope="session")
def caliscope():
    from calib.boards import read_board
    from calib.pipeline import calibrate_images

    src = need("caliscope-4cam-charuco")
    board = read_board(src / "charuco.toml")  # caliscope's own board file
    assert board.square_length_m == pytest.approx(0.054) and board.marker_length_m == pytest.approx(0.0405)
    lines: list[str] = []
    return src, calibrate_images(src, board, color=False, progress=lines.append), lines


def test_caliscope_rig_agrees_with_caliscope(caliscope):
    from bench_calibrate_real import read_caliscope_rotations, rot_angle_deg, triangulated_rms

    src, res, lines = caliscope
    ref = read_caliscope_rotations(src / "camera_array.toml")
    names = res.rig.names
    assert names == ["cam_0", "cam_1", "cam_2", "cam_3"]
    errs = []
    for a in range(4):
        for b in range(a + 1, 4):
            Ri, Rj = res.rig[names[a]].R, res.rig[names[b]].R
            Qi, Qj = ref[names[a]][1], ref[names[b]][1]
            errs.append(rot_angle_deg((Rj @ Ri.T).T @ (Qj @ Qi.T)))
    assert np.median(errs) < 2.5  # issue 15 (measured 1.57)
    rms, n = triangulated_rms(res.rig, res.calibration.observations)
    assert rms <= 1.3 and n > 300
    text = "\n".join(lines)
    assert "timestamps.csv" in text  # frames matched by the timestamps
    assert "cam_1: board found in 44 of 48 frames (44 seen from behind, mirrored)" in text
    assert "held:" in text


def test_pose2sim_intrinsics_only(tmp_path):
    from bench_calibrate_real import read_qca_focals

    from calib.boards import Board
    from calib.pipeline import calibrate_intrinsics_images

    src = need("pose2sim-demo")
    for d in sorted((src / "calibration" / "intrinsics").iterdir()):
        os.symlink(d, tmp_path / d.name.split("_")[1])
    res = calibrate_intrinsics_images(tmp_path, Board("chessboard", 5, 8, 0.06))
    ref = read_qca_focals(src / "calibration" / "Calib.qca.txt")
    err = [abs(c.K[0, 0] / ref[c.name][0] - 1) for c in res.rig]
    # measured 0.06 / 0.17 / 0.14 / 0.22 % (cam04 was 1.06 % before outlier corners were left out;
    # plain OpenCV on the same photos 0.92 %)
    assert max(err) < 0.005

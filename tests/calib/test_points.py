"""``calibrate --points``: the points file and poses from clicked points."""

from __future__ import annotations

import numpy as np
import pytest

from calib.points import pose_from_points, read_points
from toolkit.camera import look_at

CAM = look_at("c3", [2.5, -2.0, 1.8], [0, 0, 0.3], size=(640, 480), focal_px=550.0, dist=(-0.05, 0.01, 0, 0, 0))


def write_points(path, cam, pts, noise=0.0, rng=None):
    uv = cam.project(np.array(list(pts.values())))
    if noise:
        uv = uv + noise * rng.normal(size=uv.shape)
    lines = ['format = "studiocap-points/1"', "[points]"]
    lines += [f"{k} = [{v[0]}, {v[1]}, {v[2]}]" for k, v in pts.items()]
    lines += [f"[cameras.{cam.name}]"] + [f"{k} = [{u[0]}, {u[1]}]" for k, u in zip(pts, uv)]
    path.write_text("\n".join(lines) + "\n")


PTS = {"a": [0, 0, 0], "b": [1, 0, 0], "c": [1, 1, 0], "d": [0, 1, 0], "e": [0.5, 0.5, 1.0], "f": [0.2, 0.8, 0.5]}


def test_pose_from_clicked_points(tmp_path):
    f = tmp_path / "points.toml"
    write_points(f, CAM, {k: np.array(v, float) for k, v in PTS.items()}, noise=0.3, rng=np.random.default_rng(0))
    cp = read_points(f)
    start = CAM.with_pose(np.eye(3), np.array([0, 0, 5.0]))
    pp = pose_from_points(start, cp.cameras["c3"], cp.points)
    assert pp.n_points == 6 and pp.rms_px < 0.6
    assert np.linalg.norm(pp.camera.centre - CAM.centre) < 0.03


def test_bad_points_files(tmp_path):
    f = tmp_path / "p.toml"
    f.write_text('format = "studiocap-points/1"\n[points]\na = [0, 0]\n[cameras.c0]\na = [1, 2]\n')
    with pytest.raises(ValueError, match="points.a must be 3 finite numbers"):
        read_points(f)
    f.write_text('format = "studiocap-points/1"\n[points]\na = [0, 0, 0]\n[cameras.c0]\nb = [1, 2]\n')
    with pytest.raises(ValueError, match="not in \\[points\\]"):
        read_points(f)
    f.write_text('format = "studiocap-points/1"\n[points]\na = [0, 0, 0]\n[cameras.c0]\na = [1, 2]\n')
    cp = read_points(f)
    with pytest.raises(ValueError, match="at least 4"):
        pose_from_points(CAM, cp.cameras["c0"], cp.points)
    with pytest.raises(ValueError, match="no such points file"):
        read_points(tmp_path / "missing.toml")

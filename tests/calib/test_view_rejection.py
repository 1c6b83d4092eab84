"""View rejection never leaves a camera without views (synthetic detections, no rendering)."""

from __future__ import annotations

import cv2
import numpy as np

from calib.boards import Board
from calib.detect import CameraDetections, Detection
from calib.solve import calibrate_rig
from toolkit.camera import look_at

BOARD = Board("charuco", 8, 6, 0.05, 0.035, "DICT_4X4_50")
CAMS = [look_at(f"c{i}", [2.2 * np.cos(a), 2.2 * np.sin(a), 1.4], [0, 0, 1.0], size=(640, 480), focal_px=600.0)
        for i, a in enumerate(np.radians([-90, -60, -120]))]


def test_a_camera_whose_views_are_all_poor_keeps_them(recwarn):
    rng = np.random.default_rng(0)
    pts = BOARD.corner_points() - [0.175, 0.125, 0]
    per_cam = [[] for _ in CAMS]
    for _ in range(14):
        R = cv2.Rodrigues(np.array([np.pi / 2, 0, 0]) + rng.uniform(-0.35, 0.35, 3))[0]
        X = pts @ R.T + np.array([rng.uniform(-0.2, 0.2), rng.uniform(-0.2, 0.2), rng.uniform(0.8, 1.2)])
        for c, cam in enumerate(CAMS):
            uv = cam.project(X) + rng.normal(scale=3.0 if c == 2 else 0.05, size=(len(X), 2))
            per_cam[c].append(Detection(np.arange(len(X)), uv, False))
    dets = [CameraDetections(cam.name, cam.size, per_cam[c]) for c, cam in enumerate(CAMS)]
    lines: list[str] = []
    res = calibrate_rig(dets, BOARD, intrinsics_model="given", fix_k3=True, zero_tangent=True, progress=lines.append)
    text = "\n".join(lines)
    assert "warning: camera c2" in text and "all kept" in text
    assert np.isfinite(res.bundle.camera_rms_px).all()
    assert np.all(np.isfinite(res.rig["c2"].t))

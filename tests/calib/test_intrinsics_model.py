"""Intrinsics the views can support: degenerate view sets refused, the model chosen by held-out error."""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from calib.boards import Board
from calib.detect import Detection
from calib.intrinsics_model import MODELS, assess_views, select_intrinsics
from toolkit.camera import look_at

BOARD = Board("charuco", 8, 6, 0.05, 0.035, "DICT_4X4_50")
CAM = look_at("c0", [0, -3, 1], [0, 0, 1], size=(640, 480), focal_px=600.0, dist=(-0.1, 0.03, 0.0, 0.0, 0.0))


def views(n, rng, *, tilt=0.5, noise_px=0.2):
    pts = BOARD.corner_points()
    out = []
    for _ in range(n):
        R = cv2.Rodrigues(rng.uniform(-tilt, tilt, 3))[0]
        t = np.array([rng.uniform(-0.15, 0.05), rng.uniform(-0.12, 0.02), rng.uniform(0.6, 1.0)])
        uv = cv2.projectPoints(pts @ R.T + t, np.zeros(3), np.zeros(3), CAM.K, CAM.dist)[0].reshape(-1, 2)
        uv = uv + noise_px * rng.normal(size=uv.shape)
        ok = (uv[:, 0] >= 0) & (uv[:, 0] < 640) & (uv[:, 1] >= 0) & (uv[:, 1] < 480)
        ids = np.flatnonzero(ok)
        out.append(Detection(ids, uv[ids], False) if len(ids) >= 6 else None)
    return out


def test_one_static_view_is_refused():
    one = views(1, np.random.default_rng(0))[0]
    s = assess_views([one] * 20, BOARD, CAM.size)
    assert s.n_views == 20 and s.n_distinct == 1
    assert any("one static view" in p for p in s.problems)
    with pytest.raises(ValueError, match="one static view"):
        select_intrinsics([one] * 20, BOARD, CAM.size)


def test_fronto_parallel_views_are_refused():
    flat = views(12, np.random.default_rng(1), tilt=0.02)
    s = assess_views(flat, BOARD, CAM.size)
    assert any("fronto-parallel" in p for p in s.problems)


def test_model_choice_holds_what_the_views_do_not_need():
    vs = views(16, np.random.default_rng(2))
    ch = select_intrinsics(vs, BOARD, CAM.size)
    assert not ch.support.problems
    assert ch.model in {m.name for m in MODELS}
    assert set(ch.heldout_px) == {m.name for m in MODELS}
    # the truth has square pixels, a centred principal point and no tangential terms:
    # the simplest model wins and its held-out error is no worse than the full model's
    assert "p1" not in ch.free and "k3" not in ch.free
    assert "fy = fx (square pixels)" in ch.held
    assert abs(ch.intrinsics.K[0, 0] - 600) < 3
    assert ch.heldout_px[ch.model] <= 1.03 * min(ch.heldout_px.values())
    # flags leave out the candidates that estimate what they hold
    ch2 = select_intrinsics(vs, BOARD, CAM.size, fix_aspect=True, zero_tangent=True, fix_k3=True)
    assert set(ch2.heldout_px) == {"f k1 k2", "f c k1 k2"}


def test_too_few_views_to_compare_models_keep_the_simplest_and_say_so():
    vs = [v for v in views(12, np.random.default_rng(3)) if v is not None][:4]
    ch = select_intrinsics(vs, BOARD, CAM.size)
    assert ch.model == MODELS[0].name
    assert "too few views (4) to compare the models on held-out views" in ch.reason and "inf" not in ch.reason
    assert abs(ch.intrinsics.K[0, 0] - 600) < 15


def test_rig_calibration_names_the_camera_with_degenerate_views():
    from calib.detect import CameraDetections
    from calib.solve import calibrate_rig

    good = views(12, np.random.default_rng(3))
    static = [views(1, np.random.default_rng(4))[0]] * 12
    dets = [CameraDetections("c0", CAM.size, good), CameraDetections("c1", CAM.size, static)]
    with pytest.raises(ValueError, match="camera c1: its board views cannot determine its intrinsics: one static view"):
        calibrate_rig(dets, BOARD)

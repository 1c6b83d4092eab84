"""Tests of studiocap/take_keypoints.py's reprojection figures: over the inliers and over every detection."""

from __future__ import annotations

import numpy as np
import pytest

from studiocap.take_keypoints import TakeKeypoints, triangulate_take_keypoints
from toolkit.camera import look_at

F, K = 6, 13


def _setup():
    cams = [look_at(f"c{i}", [3.0 * np.cos(a), 3.0 * np.sin(a), 1.6], [0, 0, 1.0], size=(320, 240), focal_px=300.0)
            for i, a in enumerate(np.linspace(0, 2 * np.pi, 5, endpoint=False))]
    rng = np.random.default_rng(1)
    X = rng.uniform([-0.2, -0.1, 0.1], [0.2, 0.1, 1.8], size=(F, K, 3))
    uv = np.stack([np.stack([c.project(X[i]) for c in cams]) for i in range(F)]) + rng.normal(0, 0.5, (F, len(cams), K, 2))
    return cams, uv, np.ones(uv.shape[:3])


def test_a_rejected_detection_counts_in_the_figure_over_all_detections_only():
    cams, uv, conf = _setup()
    uv[:, 2, 4] += [60.0, 0.0]  # camera c2 misplaces one joint by 60 px in every frame
    kps = triangulate_take_keypoints(cams, range(F), uv, conf)
    inl, every = kps.camera_rms(), kps.camera_rms(inliers_only=False)
    assert np.all(inl < 1.5)  # the outlier is rejected: the inlier figure does not see it
    assert every[2] > 0.9 * 60.0 / np.sqrt(K)  # ... the figure over every detection does
    assert np.all(np.delete(every, 2) < 1.5)
    assert kps.outlier_fraction[2] == pytest.approx(1 / K)
    assert kps.detections(inliers_only=False) - kps.detections() == F
    assert kps.rms(inliers_only=False) > kps.rms()
    assert kps.detection_px.shape == (F, len(cams), K)


def test_keypoints_without_per_detection_errors_say_so():
    cams, uv, conf = _setup()
    kps = triangulate_take_keypoints(cams, range(F), uv, conf)
    bare = TakeKeypoints(*[getattr(kps, f) for f in ("camera_names", "frames", "detected_uv", "detected_conf", "uv", "conf",
                                                        "points", "point_conf", "reprojection_px", "swapped",
                                                        "outlier_fraction")])
    assert np.allclose(bare.camera_rms(), kps.camera_rms())
    with pytest.raises(ValueError, match="detection_px"):
        bare.camera_rms(inliers_only=False)

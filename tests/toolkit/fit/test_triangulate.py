"""Tests of toolkit.fit.triangulate: exact projections, noise, outlier cameras, bad input."""

import numpy as np
import pytest

from toolkit.camera import look_at
from toolkit.fit.triangulate import Triangulation, reprojection_rms, triangulate_keypoints


def _ring(n=6, size=(400, 400), dist=(-0.05, 0.01, 0.0, 0.0, 0.0)):
    cams = []
    for i in range(n):
        a = 2 * np.pi * i / n
        eye = [3.5 * np.cos(a), 3.5 * np.sin(a), 1.2 + 0.8 * (i % 2)]
        cams.append(look_at(f"c{i}", eye, [0.0, 0.0, 1.0], size=size, focal_px=350.0, dist=dist))
    return cams


@pytest.fixture(scope="module")
def rig():
    return _ring()


@pytest.fixture(scope="module")
def points():
    return np.random.default_rng(3).uniform([-0.4, -0.4, 0.2], [0.4, 0.4, 1.8], (15, 3))


def _project(cams, X):
    return np.stack([c.project(X) for c in cams])


def test_exact_projections_give_the_points_back(rig, points):
    uv = _project(rig, points)
    r = triangulate_keypoints(rig, uv, np.ones(uv.shape[:2]))
    assert isinstance(r, Triangulation)
    np.testing.assert_allclose(r.points, points, atol=1e-7)
    assert r.inliers.all()
    assert np.nanmax(r.reprojection_px) < 1e-5
    np.testing.assert_allclose(r.confidence, 1.0)


def test_two_cameras_suffice_and_one_does_not(rig, points):
    uv = _project(rig, points)
    conf = np.zeros(uv.shape[:2])
    conf[[0, 1], :5] = 1.0  # two cameras see the first five
    conf[2, 5:] = 1.0       # one camera sees the rest
    r = triangulate_keypoints(rig, uv, conf)
    np.testing.assert_allclose(r.points[:5], points[:5], atol=1e-6)
    assert np.isnan(r.points[5:]).all()
    assert (r.confidence[5:] == 0).all()
    assert np.isnan(r.reprojection_px[3:]).all()  # cameras 3.. saw nothing


def test_an_outlier_camera_is_rejected(rig, points):
    uv = _project(rig, points)
    uv[2] += [60.0, -40.0]  # a camera that disagrees (bad calibration or wrong person)
    r = triangulate_keypoints(rig, uv, np.ones(uv.shape[:2]))
    assert not r.inliers[2].any() and r.inliers[[0, 1, 3, 4, 5]].all()
    np.testing.assert_allclose(r.points, points, atol=1e-6)
    rms_in, rms_all = reprojection_rms(r), reprojection_rms(r, inliers_only=False)
    assert np.isnan(rms_in[2]) and rms_all[2] == pytest.approx(np.hypot(60, 40), rel=0.05)


def test_confident_cameras_win_over_noisy_ones(rig, points):
    rng = np.random.default_rng(0)
    uv = _project(rig, points) + rng.normal(0, 0.5, (6, 15, 2))
    uv[[4, 5]] += rng.normal(0, 8.0, (2, 15, 2))
    conf = np.ones((6, 15))
    conf[[4, 5]] = 0.35
    weighted = triangulate_keypoints(rig, uv, conf, threshold_px=50)
    flat = triangulate_keypoints(rig, uv, np.ones((6, 15)), threshold_px=50)
    e_w = np.linalg.norm(weighted.points - points, axis=1).mean()
    e_f = np.linalg.norm(flat.points - points, axis=1).mean()
    assert e_w < e_f


def test_low_confidence_and_nan_detections_are_ignored(rig, points):
    uv = _project(rig, points)
    uv[0, 0] = np.nan
    uv[1, 1] += 500.0
    conf = np.ones((6, 15))
    conf[1, 1] = 0.1  # below min_confidence: the wild detection takes no part
    r = triangulate_keypoints(rig, uv, conf)
    np.testing.assert_allclose(r.points, points, atol=1e-6)
    assert not r.inliers[0, 0] and not r.inliers[1, 1]
    assert np.isnan(r.reprojection_px[0, 0]) and np.isnan(r.reprojection_px[1, 1])


def test_points_behind_the_cameras_are_not_accepted():
    cams = _ring(2, dist=(0, 0, 0, 0, 0))
    X = np.array([[0.0, 0.0, 1.0]])
    uv = _project(cams, X)
    r = triangulate_keypoints(cams, uv, np.ones((2, 1)))
    np.testing.assert_allclose(r.points, X, atol=1e-9)
    # The same pixels with one camera turned around: no point lies in front of both.
    R = cams[1].R
    flipped = [cams[0], cams[1].with_pose(np.diag([-1.0, 1.0, -1.0]) @ R, np.diag([-1.0, 1.0, -1.0]) @ cams[1].t)]
    r2 = triangulate_keypoints(flipped, uv, np.ones((2, 1)))
    assert np.isnan(r2.points).all()


def test_empty_keypoints(rig):
    r = triangulate_keypoints(rig, np.zeros((6, 0, 2)), np.zeros((6, 0)))
    assert r.points.shape == (0, 3) and r.inliers.shape == (6, 0)


@pytest.mark.parametrize(
    "kwargs, match",
    [
        (dict(uv=np.zeros((5, 3, 2)), confidence=np.ones((6, 3))), r"uv must have shape \(6, k, 2\)"),
        (dict(uv=np.zeros((6, 3, 2)), confidence=np.ones((6, 4))), r"confidence must have shape \(6, 3\)"),
        (dict(uv=np.zeros((6, 3, 2)), confidence=np.ones((6, 3)), threshold_px=0), "threshold_px"),
        (dict(uv=np.zeros((6, 3, 2)), confidence=np.ones((6, 3)), min_views=1), "min_views"),
    ],
)
def test_bad_input(rig, kwargs, match):
    with pytest.raises(ValueError, match=match):
        triangulate_keypoints(rig, **kwargs)


def test_bad_cameras_and_result():
    with pytest.raises(TypeError):
        triangulate_keypoints(["c0"], np.zeros((1, 1, 2)), np.ones((1, 1)))
    with pytest.raises(TypeError, match="result must be a Triangulation"):
        reprojection_rms((1, 2, 3, 4))


def test_a_camera_with_left_and_right_exchanged_is_mirrored_back(rig, points):
    uv = _project(rig, points)
    pairs = np.array([[0, 1], [2, 3], [4, 5], [6, 7]])
    uv[3, pairs.ravel()] = uv[3, pairs[:, ::-1].ravel()]  # camera 3 sees the person "from behind"
    plain = triangulate_keypoints(rig, uv, np.ones((6, 15)))
    assert not plain.inliers[3, :8].any() and not plain.swapped.any()
    fixed = triangulate_keypoints(rig, uv, np.ones((6, 15)), mirror=pairs)
    assert fixed.swapped.tolist() == [False, False, False, True, False, False]
    assert fixed.inliers.all()
    np.testing.assert_allclose(fixed.points, points, atol=1e-6)
    # nothing exchanged: nothing changes
    clean = triangulate_keypoints(rig, _project(rig, points), np.ones((6, 15)), mirror=pairs)
    assert not clean.swapped.any()
    with pytest.raises(ValueError, match="mirror indices"):
        triangulate_keypoints(rig, uv, np.ones((6, 15)), mirror=[[0, 15]])


def _moving(points, n=24):
    """The points moving on a smooth path over ``n`` frames: (n, k, 3)."""
    t = np.arange(n)[:, None, None]
    return points[None] + 0.05 * np.concatenate([np.sin(0.4 * t), np.cos(0.3 * t), 0 * t], axis=2)


def test_a_late_camera_is_found_by_its_sync_offset(rig, points):
    from toolkit.fit.triangulate import estimate_frame_offsets

    X = _moving(points, 12)  # 12 frames suffice for offsets up to 3 (and take half the time of 24)
    uv = np.stack([_project(rig, x) for x in X])  # (f, c, k, 2)
    late = uv.copy()
    late[:, 2] = np.roll(uv[:, 2], 2, axis=0)  # camera 2 shows frame t at t + 2
    offs, cost = estimate_frame_offsets(rig, late, np.ones(late.shape[:3]), max_offset=3)
    assert offs.tolist() == [0, 0, 2, 0, 0, 0]
    assert cost.shape == (6, 7)
    with pytest.raises(ValueError, match="3 cameras"):
        estimate_frame_offsets(rig[:2], late[:, :2], np.ones(late[:, :2].shape[:3]))


def test_a_shifted_principal_point_is_found_and_outliers_counted(rig, points):
    from toolkit.fit.triangulate import camera_outlier_fraction, estimate_image_offsets

    X = _moving(points, 6)
    uv = np.stack([_project(rig, x) for x in X])
    uv[:, 4] += [3.0, -5.0]
    off = estimate_image_offsets(rig, uv, np.ones(uv.shape[:3]))
    np.testing.assert_allclose(off[4], [3.0, -5.0], atol=0.3)
    assert np.all(np.abs(off[[0, 1, 2, 3, 5]]) < 1.5)
    bad = uv.copy()
    bad[:, 1] += 60.0
    tris = [triangulate_keypoints(rig, b, np.ones(b.shape[:2])) for b in bad]
    frac, n = camera_outlier_fraction(tris)
    assert frac[1] == 1.0 and np.all(frac[[0, 2, 3, 4, 5]] == 0) and n.tolist() == [90] * 6

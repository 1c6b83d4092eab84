"""The keypoint term (toolkit.fit.keypoint_term, issue 14): the robust losses, its cost, in the pose
energy and the pose fit, tracking's re-initialization and its hip-line check."""

import numpy as np
import pytest

from toolkit.body.skeleton import JOINT_NAMES, forward_kinematics
from toolkit.camera import look_at
from toolkit.fit.energy import SilhouetteEnergy
from toolkit.fit.keypoint_checks import hip_line_turn_deg
from toolkit.fit.keypoint_term import KeypointTerm, keypoint_energy, robust_loss
from toolkit.fit.landmarks import KEYPOINT_JOINTS
from toolkit.fit.pose import fit_pose_block
from toolkit.fit.tracking import PoseOptions, track_poses

KJ = [JOINT_NAMES.index(n) for n in KEYPOINT_JOINTS]


def _term(scene, pose):
    X = scene.joints(pose)[KJ]
    uv = np.stack([c.project(X) for c in scene.cameras])
    return KeypointTerm(scene.cameras, uv, np.ones(uv.shape[:2]))


def _energy(scene, pose, *, weight=1.0, levels=2):
    return SilhouetteEnergy(scene.masks(pose), scene.cameras, levels=levels, keypoints=_term(scene, pose),
                            keypoint_weight=weight)


def test_robust_losses():
    r = np.array([0.0, 1.0, 10.0, 1000.0])
    np.testing.assert_allclose(robust_loss(r, loss="l2"), r * r)
    np.testing.assert_allclose(robust_loss(r, loss="huber", scale=10), [0, 0.5, 50, 10 * 995])
    gm = robust_loss(r, loss="geman_mcclure", scale=10)
    np.testing.assert_allclose(gm[:3], [0, 100 / 101, 50])
    assert gm[3] < 100  # saturates at scale^2
    with pytest.raises(ValueError, match="loss"):
        robust_loss(r, loss="cauchy")


def test_keypoint_energy_is_zero_at_the_truth_and_robust_to_an_outlier(skeleton, sample_pose):
    cams = [look_at(f"c{i}", [3 * np.cos(a), 3 * np.sin(a), 1.5], [0, 0, 1], size=(320, 320), focal_px=300)
            for i, a in enumerate(np.linspace(0, 2 * np.pi, 4, endpoint=False))]
    X = forward_kinematics(skeleton, sample_pose()).positions[KJ]
    uv = np.stack([c.project(X) for c in cams])
    conf = np.ones((4, 13))
    term = KeypointTerm(cams, uv, conf)
    assert term(X) == pytest.approx(0.0, abs=1e-12)
    moved = X + [0.05, 0, 0]
    assert term(moved) > 0
    assert keypoint_energy(moved, cams, uv, conf) == pytest.approx(term(moved))
    uv_bad = uv.copy()
    uv_bad[0, 0] += 300.0
    gm = KeypointTerm(cams, uv_bad, conf)(X)
    l2 = KeypointTerm(cams, uv_bad, conf, loss="l2")(X)
    assert gm <= 100.0 / 52 + 1e-9 and l2 > 1000
    assert term.of_positions(forward_kinematics(skeleton, sample_pose()).positions) == pytest.approx(0.0, abs=1e-12)
    assert KeypointTerm(cams, uv, np.zeros((4, 13)))(X) == 0.0
    with pytest.raises(ValueError, match="uv must have shape"):
        KeypointTerm(cams, uv[:, :5], conf)


def test_keypoint_cost_is_zero_at_the_truth_and_grows_with_the_offset(scene):
    p = scene.pose()
    e = _energy(scene, p)
    assert e.has_keypoints
    assert e.keypoint_cost(scene.joints(p)) == pytest.approx(0.0, abs=1e-9)
    off = [e.keypoint_cost(scene.joints(p) + [d, 0, 0]) for d in (0.01, 0.03)]
    assert 0 < off[0] < off[1]
    assert SilhouetteEnergy(scene.masks(p), scene.cameras, levels=2).keypoint_cost(scene.joints(p)) == 0.0
    assert not _energy(scene, p, weight=0.0).has_keypoints


def test_energy_refuses_keypoints_of_other_cameras(scene):
    p = scene.pose()
    term = _term(scene, p)
    with pytest.raises(ValueError, match="same"):
        SilhouetteEnergy(scene.masks(p)[:3], scene.cameras[:3], keypoints=term)
    with pytest.raises(TypeError, match="KeypointTerm"):
        SilhouetteEnergy(scene.masks(p), scene.cameras, keypoints=object())


def test_the_pose_fit_reports_and_lowers_the_keypoint_term(scene):
    truth = scene.pose()
    e = _energy(scene, truth)
    start = truth.copy()
    start[0] += 0.06
    k0 = e.keypoint_cost(scene.joints(start), level=1)
    r = fit_pose_block(scene.model, scene.shape, start, e, ("root",), level=1, max_evals=60)
    assert 0 <= r.keypoint_px < 0.5 * k0
    assert r.objective == pytest.approx(r.xor_px + r.keypoint_px)


def test_tracking_reinitializes_a_frame_from_its_keypoints(scene):
    truth = scene.pose(yaw=0.5)
    e = _energy(scene, truth, levels=2)
    flipped = truth.copy()
    flipped[5] += np.pi  # facing backwards: the silhouettes barely tell, the keypoints do
    calls = []

    def reinit(frame):
        calls.append(frame)
        return truth

    r = track_poses(scene.model, scene.shape, [e], flipped, levels=[1], options=PoseOptions(max_evals=30, sweeps=1),
                    reinit=reinit, retry_ratio=0.0, retry_factor=0.0, rng=0)
    assert calls == [0] and r.reinitialized is not None and r.reinitialized[0]
    assert abs(np.angle(np.exp(1j * (r.poses[0][5] - truth[5])))) < 0.3


def test_hip_line_turn_measures_the_turn_about_the_vertical(scene):
    p = scene.pose(yaw=0.5)
    X = scene.joints(p)[KJ]
    turned = p.copy()
    turned[5] += np.radians(25)
    turned[3] += np.radians(10)  # a lean does not count: the angle is about +Z
    assert hip_line_turn_deg(scene.joints(p), X) == pytest.approx(0.0, abs=1e-6)
    assert hip_line_turn_deg(scene.joints(turned), X) == pytest.approx(25.0, abs=1.5)
    conf = np.ones(len(KEYPOINT_JOINTS))
    conf[KEYPOINT_JOINTS.index("hip_r")] = 0.1
    assert np.isnan(hip_line_turn_deg(scene.joints(turned), X, conf))
    with pytest.raises(ValueError, match="positions"):
        hip_line_turn_deg(scene.joints(p)[:13], X)


def test_tracking_refits_a_frame_whose_pose_doubts_its_keypoints(scene):
    truth = scene.pose(yaw=0.5)
    e = _energy(scene, truth, levels=2)
    X = scene.joints(truth)[KJ]
    drifted = truth.copy()
    drifted[5] += np.radians(35)  # the pelvis turned, as a slow drift in a turn leaves it
    calls = []

    def reinit(frame):
        calls.append(frame)
        return truth

    def doubt(frame, pose):
        return hip_line_turn_deg(scene.joints(pose), X) > 20.0

    opts = PoseOptions(max_evals=5, sweeps=1)  # too few evaluations to undo the turn alone
    kw = dict(levels=[1], options=opts, reinit=reinit, retry_ratio=np.inf, rng=0)
    plain = track_poses(scene.model, scene.shape, [e], drifted, **kw)
    assert calls == [] and not plain.retried[0]  # the energy did not jump: no retry without doubt
    assert abs(np.angle(np.exp(1j * (plain.poses[0][5] - truth[5])))) > np.radians(20)
    r = track_poses(scene.model, scene.shape, [e], drifted, doubt=doubt, **kw)
    assert calls == [0] and r.retried[0] and r.reinitialized[0]
    assert abs(np.angle(np.exp(1j * (r.poses[0][5] - truth[5])))) < np.radians(5)


def test_the_frame_after_a_reinitialization_starts_without_velocity(scene):
    truth = scene.pose(yaw=0.5)
    e = _energy(scene, truth, levels=2)
    drifted = truth.copy()
    drifted[5] += np.radians(35)
    X = scene.joints(truth)[KJ]
    # frames 0 and 1 keep the drift (too few evaluations to undo it); frame 1 is doubted and re-initialized
    r = track_poses(scene.model, scene.shape, [e, e, e], drifted, frames=[0, 1, 2], levels=[1],
                    options=PoseOptions(max_evals=5, sweeps=1), reinit=lambda f: truth,
                    doubt=lambda f, p: f == 1 and hip_line_turn_deg(scene.joints(p), X) > 20.0,
                    retry_ratio=np.inf, rng=0)
    assert r.reinitialized.tolist() == [False, True, False]
    # frame 2 starts from the re-initialized pose, not from 2 * truth - drifted (35 degrees the other way)
    assert abs(np.angle(np.exp(1j * (r.poses[2][5] - truth[5])))) < np.radians(5)

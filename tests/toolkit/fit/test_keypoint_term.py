"""The keypoint term in the pose energy (issue 14): cost, the pose fit, tracking's re-initialization."""

import numpy as np
import pytest

from toolkit.body.skeleton import JOINT_NAMES
from toolkit.fit.energy import SilhouetteEnergy
from toolkit.fit.keypoint_pose import KEYPOINT_JOINTS, KeypointTerm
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

"""Tests of toolkit.fit.keypoint_start: bone scales and the pose from 3D keypoints."""

import numpy as np
import pytest

from toolkit.body.skeleton import JOINT_NAMES, PARAM_NAMES, SEGMENT_NAMES, forward_kinematics
from toolkit.fit.keypoint_start import bone_scales_from_keypoints, pose_from_keypoints
from toolkit.fit.landmarks import KEYPOINT_JOINTS

KJ = [JOINT_NAMES.index(n) for n in KEYPOINT_JOINTS]
P = {n: i for i, n in enumerate(PARAM_NAMES)}


def test_bone_scales_from_a_scaled_skeleton(skeleton, sample_pose):
    s = np.full(len(SEGMENT_NAMES), 1.1)
    J = forward_kinematics(skeleton, sample_pose(), bone_scales=s).positions[KJ]
    got = bone_scales_from_keypoints(skeleton, J)
    for seg in ("upper_arm_l", "forearm_r", "thigh_l", "shank_r", "pelvis", "thorax"):
        assert got[SEGMENT_NAMES.index(seg)] == pytest.approx(1.1, abs=1e-9)
    assert np.all((got > 1.0) & (got < 1.2))


@pytest.mark.parametrize("heading", [0.0, 2.5, -1.2])
@pytest.mark.parametrize("seated", [False, True])
def test_pose_from_exact_keypoints_recovers_the_joints_and_facing(skeleton, sample_pose, heading, seated):
    p = sample_pose(heading, seated)
    J = forward_kinematics(skeleton, p).positions[KJ]
    r = pose_from_keypoints(skeleton, J)
    assert np.nanmax(r.joint_error_m) < 0.01
    assert abs(np.angle(np.exp(1j * (r.heading_rad - heading)))) < 0.05
    assert r.facing_agreement > 0.99
    if seated:
        assert r.pose[P["knee_l_rx"]] < -1.2 and r.pose[P["hip_r_rx"]] > 1.2


def test_pose_from_keypoints_copes_with_missing_limbs(skeleton, sample_pose):
    J = forward_kinematics(skeleton, sample_pose(0.7)).positions[KJ]
    J[KEYPOINT_JOINTS.index("wrist_l")] = np.nan
    r = pose_from_keypoints(skeleton, J)
    assert np.isnan(r.joint_error_m[KEYPOINT_JOINTS.index("wrist_l")])
    assert np.nanmax(r.joint_error_m) < 0.01


def test_pose_from_keypoints_needs_the_hips(skeleton, sample_pose):
    J = forward_kinematics(skeleton, sample_pose()).positions[KJ]
    J[KEYPOINT_JOINTS.index("hip_r")] = np.nan
    with pytest.raises(ValueError, match="both hips"):
        pose_from_keypoints(skeleton, J)
    with pytest.raises(ValueError, match=r"joints must have shape \(\.\.\., 13, 3\)"):
        pose_from_keypoints(skeleton, np.zeros((12, 3)))


def test_swapped_left_and_right_shoulders_lower_the_facing_agreement(skeleton, sample_pose):
    J = forward_kinematics(skeleton, sample_pose()).positions[KJ]
    a, b = KEYPOINT_JOINTS.index("shoulder_l"), KEYPOINT_JOINTS.index("shoulder_r")
    J[[a, b]] = J[[b, a]]
    assert pose_from_keypoints(skeleton, J).facing_agreement < 0

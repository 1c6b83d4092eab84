"""Tests of toolkit.fit.keypoint_checks: the init-pose check and frames chosen for pose diversity.

The hip-line turn (``hip_line_turn_deg``) is tested with tracking, in test_keypoint_term.py.
"""

import numpy as np

from toolkit.body.skeleton import JOINT_NAMES, PARAM_NAMES, forward_kinematics
from toolkit.fit.keypoint_checks import check_init_pose, diverse_frames
from toolkit.fit.landmarks import KEYPOINT_JOINTS

KJ = [JOINT_NAMES.index(n) for n in KEYPOINT_JOINTS]


def test_the_rest_pose_shows_the_init_pose_and_a_seated_one_does_not(skeleton, sample_pose):
    rest = np.zeros(len(PARAM_NAMES))
    rest[2] = 0.95
    J = forward_kinematics(skeleton, rest).positions[KJ]
    c = check_init_pose(J)
    assert c.shows and c.reason == "" and np.all((c.arm_deg > 30) & (c.arm_deg < 90))
    seated = forward_kinematics(skeleton, sample_pose(seated=True)).positions[KJ]
    c2 = check_init_pose(seated)
    assert not c2.shows and "knees" in c2.reason
    J[KEYPOINT_JOINTS.index("knee_l")] = np.nan
    assert "knee_l" in check_init_pose(J).reason


def test_diverse_frames_pick_different_poses():
    poses = np.zeros((6, len(PARAM_NAMES)))
    poses[3, 10] = 1.0
    poses[5, 20] = -1.0
    poses[:, 0] = np.arange(6)  # where the actor stands does not count
    poses[1] = np.nan
    got = diverse_frames(poses, 3, first=0)
    assert got.tolist() == [0, 3, 5]
    assert diverse_frames(poses, 10).size == 5

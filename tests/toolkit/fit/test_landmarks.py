"""Tests of toolkit.fit.landmarks: the landmark map to the 13 joints, the hip correction, mirror pairs."""

import numpy as np
import pytest

from toolkit.fit.landmarks import KEYPOINT_JOINTS, joints_from_landmarks, landmark_joint_weights, mirror_pairs

COCO = ("nose", "left_eye", "right_eye", "left_ear", "right_ear", "left_shoulder", "right_shoulder",
        "left_elbow", "right_elbow", "left_wrist", "right_wrist", "left_hip", "right_hip",
        "left_knee", "right_knee", "left_ankle", "right_ankle")


def test_landmark_map_rows_sum_to_one_and_pick_the_named_landmarks():
    W = landmark_joint_weights(COCO)
    np.testing.assert_allclose(W.sum(axis=1), 1.0)
    assert W[KEYPOINT_JOINTS.index("elbow_r"), COCO.index("right_elbow")] == 1.0
    assert W[KEYPOINT_JOINTS.index("head"), COCO.index("left_ear")] == 0.5
    # OpenPose's spelling maps the same way
    W2 = landmark_joint_weights(["LEar" if n == "left_ear" else n for n in COCO])
    np.testing.assert_array_equal(W, W2)


def test_hip_correction_moves_the_hips_inwards_and_down():
    L = np.zeros((len(COCO), 3))
    L[COCO.index("left_hip")] = [-0.15, 0, 1.0]
    L[COCO.index("right_hip")] = [0.15, 0, 1.0]
    L[COCO.index("left_shoulder")] = [-0.2, 0, 1.5]
    L[COCO.index("right_shoulder")] = [0.2, 0, 1.5]
    J, C = joints_from_landmarks(L, np.ones(len(COCO)), COCO, hip_inset=0.2, hip_drop=0.1)
    np.testing.assert_allclose(J[KEYPOINT_JOINTS.index("hip_l")], [-0.15 + 0.2 * 0.3, 0, 1.0 - 0.05], atol=1e-12)
    np.testing.assert_allclose(J[KEYPOINT_JOINTS.index("hip_r")], [0.15 - 0.2 * 0.3, 0, 1.0 - 0.05], atol=1e-12)
    assert (C == 1).all()


def test_a_missing_landmark_leaves_its_joints_missing():
    L = np.random.default_rng(0).normal(size=(len(COCO), 2))
    c = np.ones(len(COCO))
    c[COCO.index("left_ear")] = 0
    J, C = joints_from_landmarks(L, c, COCO)
    h = KEYPOINT_JOINTS.index("head")
    assert np.isnan(J[h]).all() and C[h] == 0
    assert np.isfinite(np.delete(J, h, axis=0)).all()


def test_landmark_map_needs_the_limb_landmarks():
    with pytest.raises(ValueError, match="left_knee"):
        landmark_joint_weights([n for n in COCO if n != "left_knee"])


def test_mirror_pairs():
    p = mirror_pairs(COCO)
    assert len(p) == 8
    assert [COCO.index("left_knee"), COCO.index("right_knee")] in p.tolist()
    assert mirror_pairs(["LKnee", "RKnee", "Nose"]).tolist() == [[0, 1]]
    assert mirror_pairs(["nose"]).shape == (0, 2)

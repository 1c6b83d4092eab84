"""Tests of toolkit.fit.keypoint_pose: landmark map, bone scales, pose from keypoints, energy, file."""

import json

import numpy as np
import pytest

from toolkit.body.skeleton import JOINT_NAMES, PARAM_NAMES, SEGMENT_NAMES, Skeleton, forward_kinematics
from toolkit.camera import look_at
from toolkit.fit.keypoint_pose import (
    KEYPOINT_JOINTS,
    Keypoints3DFrame,
    KeypointTerm,
    bone_scales_from_keypoints,
    joints_from_landmarks,
    keypoint_energy,
    landmark_joint_weights,
    pose_from_keypoints,
    read_keypoints3d,
    robust_loss,
    write_keypoints3d,
)

KJ = [JOINT_NAMES.index(n) for n in KEYPOINT_JOINTS]
P = {n: i for i, n in enumerate(PARAM_NAMES)}
COCO = ("nose", "left_eye", "right_eye", "left_ear", "right_ear", "left_shoulder", "right_shoulder",
        "left_elbow", "right_elbow", "left_wrist", "right_wrist", "left_hip", "right_hip",
        "left_knee", "right_knee", "left_ankle", "right_ankle")


@pytest.fixture(scope="module")
def skeleton():
    return Skeleton.default()


def _pose(heading=0.0, seated=False):
    p = np.zeros(len(PARAM_NAMES))
    p[0:3] = 0.4, -0.3, 0.95
    p[P["root_rz"]] = heading
    p[P["shoulder_r_rx"]], p[P["elbow_r_rx"]], p[P["shoulder_l_ry"]] = 0.8, 1.1, -0.4
    if seated:
        p[2] = 0.55
        for s in "lr":
            p[P[f"hip_{s}_rx"]], p[P[f"knee_{s}_rx"]] = 1.45, -1.5
    return p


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


def test_bone_scales_from_a_scaled_skeleton(skeleton):
    s = np.full(len(SEGMENT_NAMES), 1.1)
    J = forward_kinematics(skeleton, _pose(), bone_scales=s).positions[KJ]
    got = bone_scales_from_keypoints(skeleton, J)
    for seg in ("upper_arm_l", "forearm_r", "thigh_l", "shank_r", "pelvis", "thorax"):
        assert got[SEGMENT_NAMES.index(seg)] == pytest.approx(1.1, abs=1e-9)
    assert np.all((got > 1.0) & (got < 1.2))


@pytest.mark.parametrize("heading", [0.0, 2.5, -1.2])
@pytest.mark.parametrize("seated", [False, True])
def test_pose_from_exact_keypoints_recovers_the_joints_and_facing(skeleton, heading, seated):
    p = _pose(heading, seated)
    J = forward_kinematics(skeleton, p).positions[KJ]
    r = pose_from_keypoints(skeleton, J)
    assert np.nanmax(r.joint_error_m) < 0.01
    assert abs(np.angle(np.exp(1j * (r.heading_rad - heading)))) < 0.05
    assert r.facing_agreement > 0.99
    if seated:
        assert r.pose[P["knee_l_rx"]] < -1.2 and r.pose[P["hip_r_rx"]] > 1.2


def test_pose_from_keypoints_copes_with_missing_limbs(skeleton):
    J = forward_kinematics(skeleton, _pose(0.7)).positions[KJ]
    J[KEYPOINT_JOINTS.index("wrist_l")] = np.nan
    r = pose_from_keypoints(skeleton, J)
    assert np.isnan(r.joint_error_m[KEYPOINT_JOINTS.index("wrist_l")])
    assert np.nanmax(r.joint_error_m) < 0.01


def test_pose_from_keypoints_needs_the_hips(skeleton):
    J = forward_kinematics(skeleton, _pose()).positions[KJ]
    J[KEYPOINT_JOINTS.index("hip_r")] = np.nan
    with pytest.raises(ValueError, match="both hips"):
        pose_from_keypoints(skeleton, J)
    with pytest.raises(ValueError, match=r"joints must have shape \(\.\.\., 13, 3\)"):
        pose_from_keypoints(skeleton, np.zeros((12, 3)))


def test_swapped_left_and_right_shoulders_lower_the_facing_agreement(skeleton):
    J = forward_kinematics(skeleton, _pose()).positions[KJ]
    a, b = KEYPOINT_JOINTS.index("shoulder_l"), KEYPOINT_JOINTS.index("shoulder_r")
    J[[a, b]] = J[[b, a]]
    assert pose_from_keypoints(skeleton, J).facing_agreement < 0


def test_robust_losses():
    r = np.array([0.0, 1.0, 10.0, 1000.0])
    np.testing.assert_allclose(robust_loss(r, loss="l2"), r * r)
    np.testing.assert_allclose(robust_loss(r, loss="huber", scale=10), [0, 0.5, 50, 10 * 995])
    gm = robust_loss(r, loss="geman_mcclure", scale=10)
    np.testing.assert_allclose(gm[:3], [0, 100 / 101, 50])
    assert gm[3] < 100  # saturates at scale^2
    with pytest.raises(ValueError, match="loss"):
        robust_loss(r, loss="cauchy")


def test_keypoint_energy_is_zero_at_the_truth_and_robust_to_an_outlier(skeleton):
    cams = [look_at(f"c{i}", [3 * np.cos(a), 3 * np.sin(a), 1.5], [0, 0, 1], size=(320, 320), focal_px=300)
            for i, a in enumerate(np.linspace(0, 2 * np.pi, 4, endpoint=False))]
    X = forward_kinematics(skeleton, _pose()).positions[KJ]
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
    assert term.of_positions(forward_kinematics(skeleton, _pose()).positions) == pytest.approx(0.0, abs=1e-12)
    assert KeypointTerm(cams, uv, np.zeros((4, 13)))(X) == 0.0
    with pytest.raises(ValueError, match="uv must have shape"):
        KeypointTerm(cams, uv[:, :5], conf)


def test_keypoints3d_round_trip_is_strict_json(tmp_path):
    names = list(KEYPOINT_JOINTS)
    pts = np.random.default_rng(1).normal(size=(13, 3))
    pts[4] = np.nan
    frames = [Keypoints3DFrame(0, pts, np.linspace(0, 1, 13), {"c0": 1.23456, "c1": float("nan")}),
              Keypoints3DFrame(5, np.full((13, 3), np.nan), np.zeros(13), {})]
    path = write_keypoints3d(tmp_path / "keypoints3d.json", names, frames)
    doc = json.loads(path.read_text())
    assert doc["format"] == "studiocap-keypoints3d/1" and doc["frames"][0]["points"][4] is None
    assert doc["frames"][0]["reprojection_px"] == {"c0": 1.235} and len(doc["frames"][0]["points"][0]) == 4
    back = read_keypoints3d(path)
    assert back.names == tuple(names) and [f.frame for f in back.frames] == [0, 5]
    np.testing.assert_allclose(back.frames[0].points, pts, atol=1e-6)
    assert np.isnan(back.frames[1].points).all()


@pytest.mark.parametrize("text, match", [("{", "k.json: not valid JSON"), ('{"format": "studiocap-poses/1"}', "not a keypoints3d"),
                                         ('{"format": "studiocap-keypoints3d/2", "names": []}', "unknown version"),
                                         ('{"format": "studiocap-keypoints3d/1", "names": ["a"], "frames": [{"frame": 0, "points": []}]}',
                                          "malformed")])
def test_keypoints3d_reader_names_the_file(tmp_path, text, match):
    p = tmp_path / "k.json"
    p.write_text(text)
    with pytest.raises(ValueError, match=match):
        read_keypoints3d(p)


def test_mirror_pairs():
    from toolkit.fit.keypoint_pose import mirror_pairs

    p = mirror_pairs(COCO)
    assert len(p) == 8
    assert [COCO.index("left_knee"), COCO.index("right_knee")] in p.tolist()
    assert mirror_pairs(["LKnee", "RKnee", "Nose"]).tolist() == [[0, 1]]
    assert mirror_pairs(["nose"]).shape == (0, 2)


def test_the_rest_pose_shows_the_init_pose_and_a_seated_one_does_not(skeleton):
    from toolkit.fit.keypoint_pose import check_init_pose

    rest = np.zeros(len(PARAM_NAMES))
    rest[2] = 0.95
    J = forward_kinematics(skeleton, rest).positions[KJ]
    c = check_init_pose(J)
    assert c.shows and c.reason == "" and np.all((c.arm_deg > 30) & (c.arm_deg < 90))
    seated = forward_kinematics(skeleton, _pose(seated=True)).positions[KJ]
    c2 = check_init_pose(seated)
    assert not c2.shows and "knees" in c2.reason
    J[KEYPOINT_JOINTS.index("knee_l")] = np.nan
    assert "knee_l" in check_init_pose(J).reason


def test_diverse_frames_pick_different_poses():
    from toolkit.fit.keypoint_pose import diverse_frames

    poses = np.zeros((6, len(PARAM_NAMES)))
    poses[3, 10] = 1.0
    poses[5, 20] = -1.0
    poses[:, 0] = np.arange(6)  # where the actor stands does not count
    poses[1] = np.nan
    got = diverse_frames(poses, 3, first=0)
    assert got.tolist() == [0, 3, 5]
    assert diverse_frames(poses, 10).size == 5

"""Tests of toolkit/body/skeleton.py: names, limits, parameter vectors, forward kinematics."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from toolkit.body.skeleton import (
    JOINT_DOFS,
    JOINT_NAMES,
    JOINT_PARENTS,
    N_PARAMS,
    PARAM_BOUNDS,
    PARAM_NAMES,
    SEGMENT_END,
    SEGMENT_JOINT,
    SEGMENT_NAMES,
    Skeleton,
    check_bone_scales,
    check_pose,
    clip_to_limits,
    forward_kinematics,
    joint_rotations,
    pose_from_dict,
    pose_to_dict,
    within_limits,
)

SK = Skeleton.default()
J = {n: SK.joints[i] for i, n in enumerate(JOINT_NAMES)}
FORMATS_JOINTS = ["head", "shoulder_l", "shoulder_r", "elbow_l", "elbow_r", "wrist_l", "wrist_r",
                  "hip_l", "hip_r", "knee_l", "knee_r", "ankle_l", "ankle_r"]  # fmt: skip


def rest_pose() -> np.ndarray:
    p = np.zeros(N_PARAMS)
    p[:3] = J["root"]
    return p


def pose_with(**values: float) -> np.ndarray:
    p = rest_pose()
    for k, v in values.items():
        p[PARAM_NAMES.index(k)] = v
    return p


def fk(pose, scales=None):
    kin = forward_kinematics(SK, pose, bone_scales=scales)
    return {n: kin.positions[i] for i, n in enumerate(JOINT_NAMES)}, kin


def random_pose(rng: np.random.Generator) -> np.ndarray:
    p = rng.uniform(PARAM_BOUNDS[:, 0], PARAM_BOUNDS[:, 1])
    p[:3] = rng.uniform(-1, 1, 3)
    return p


# -- names and allocation --------------------------------------------------------------
def test_counts_and_required_names():
    assert len(JOINT_NAMES) == 17 and len(set(JOINT_NAMES)) == 17
    assert len(SEGMENT_NAMES) == 16 and len(set(SEGMENT_NAMES)) == 16
    assert len(PARAM_NAMES) == N_PARAMS == 35 and len(set(PARAM_NAMES)) == 35
    assert set(FORMATS_JOINTS) <= set(JOINT_NAMES)
    assert PARAM_NAMES[:6] == ("root_tx", "root_ty", "root_tz", "root_rx", "root_ry", "root_rz")


@pytest.mark.parametrize(
    "joint, n",
    [("root", 6), ("spine", 3), ("chest", 1), ("neck", 3), ("head", 0), ("shoulder_l", 3), ("shoulder_r", 3),
     ("elbow_l", 1), ("elbow_r", 1), ("wrist_l", 2), ("wrist_r", 2), ("hip_l", 3), ("hip_r", 3),
     ("knee_l", 1), ("knee_r", 1), ("ankle_l", 1), ("ankle_r", 1)],
)  # fmt: skip
def test_dof_allocation(joint, n):
    assert sum(1 for p in PARAM_NAMES if p.rsplit("_", 1)[0] == joint) == n
    assert len(JOINT_DOFS[joint]) + (3 if joint == "root" else 0) == n


def test_hierarchy_parents_precede_children():
    assert JOINT_PARENTS[0] == -1
    assert all(0 <= p < j for j, p in enumerate(JOINT_PARENTS) if j > 0)
    assert JOINT_NAMES[JOINT_PARENTS[JOINT_NAMES.index("wrist_r")]] == "elbow_r"
    assert JOINT_NAMES[SEGMENT_JOINT[SEGMENT_NAMES.index("head")]] == "neck"
    assert JOINT_NAMES[SEGMENT_END[SEGMENT_NAMES.index("head")]] == "head"


def test_bounds_shape_order_and_rest_inside():
    assert PARAM_BOUNDS.shape == (35, 2)
    assert np.all(PARAM_BOUNDS[:, 0] < PARAM_BOUNDS[:, 1])
    assert within_limits(rest_pose()).all()  # all angles zero is a valid pose
    with pytest.raises(ValueError):
        PARAM_BOUNDS[0, 0] = 5.0  # read-only


def test_bounds_are_mirrored_between_sides():
    for name in PARAM_NAMES:
        if "_l_" not in name:
            continue
        lo_l, hi_l = PARAM_BOUNDS[PARAM_NAMES.index(name)]
        lo_r, hi_r = PARAM_BOUNDS[PARAM_NAMES.index(name.replace("_l_", "_r_"))]
        if name.endswith(("shoulder_l_ry", "hip_l_ry", "wrist_l_ry")):
            assert (lo_l, hi_l) == pytest.approx((-hi_r, -lo_r))
        else:
            assert (lo_l, hi_l) == pytest.approx((lo_r, hi_r))


def test_bounds_anatomical_examples():
    b = dict(zip(PARAM_NAMES, np.rad2deg(PARAM_BOUNDS)))
    assert b["elbow_l_rx"][0] == pytest.approx(0) and 130 <= b["elbow_l_rx"][1] <= 160  # no hyperextension
    assert b["knee_r_rx"][1] == pytest.approx(0) and b["knee_r_rx"][0] <= -120  # knees bend backward only
    assert b["hip_r_rx"][1] >= 110 and b["hip_r_rx"][0] >= -45


# -- default skeleton ---------------------------------------------------------------------
def test_default_proportions():
    assert J["head"][2] == pytest.approx(1.635, abs=0.02)  # head centre of a 1.75 m adult
    assert 0.85 <= J["hip_r"][2] <= 0.95
    assert np.linalg.norm(J["shoulder_r"] - J["shoulder_l"]) == pytest.approx(0.36, abs=0.03)
    assert J["hip_r"][0] > 0 and J["shoulder_r"][0] > 0  # actor's right is +X


def test_default_is_left_right_mirror():
    m = np.array([-1.0, 1.0, 1.0])
    for n in JOINT_NAMES:
        if n.endswith("_l"):
            np.testing.assert_allclose(J[n], J[n[:-2] + "_r"] * m, atol=1e-15)
        elif not n.endswith("_r"):
            assert J[n][0] == 0


def test_default_arms_raised_45_degrees_legs_straight():
    for side in "lr":
        arm = J[f"wrist_{side}"] - J[f"shoulder_{side}"]
        cos = arm @ np.array([0, 0, -1.0]) / np.linalg.norm(arm)
        assert np.rad2deg(np.arccos(cos)) == pytest.approx(45.0)
        assert arm[1] == 0
        leg = J[f"ankle_{side}"] - J[f"hip_{side}"]
        assert abs(leg[0]) < 1e-12 and abs(leg[1]) <= 0.02


def test_skeleton_validation():
    with pytest.raises(ValueError, match=r"joints must have shape \(17, 3\)"):
        Skeleton(joints=np.zeros((3, 3)), frames=SK.frames, end_points=SK.end_points)
    bad = SK.frames.copy()
    bad[3] = np.diag([1.0, 1.0, -1.0])
    with pytest.raises(ValueError, match="frames must be rotations"):
        Skeleton(joints=SK.joints, frames=bad, end_points=SK.end_points)
    ends = SK.end_points.copy()
    ends[SEGMENT_NAMES.index("thigh_l")] += 0.1
    with pytest.raises(ValueError, match="thigh_l"):
        Skeleton(joints=SK.joints, frames=SK.frames, end_points=ends)


# -- forward kinematics: hand-worked cases ---------------------------------------------
def test_rest_pose_reproduces_rest_joints():
    P, kin = fk(rest_pose())
    np.testing.assert_allclose(kin.positions, SK.joints, atol=1e-15)
    np.testing.assert_allclose(kin.rotations, np.broadcast_to(np.eye(3), (17, 3, 3)), atol=1e-15)


def test_root_translation_moves_everything():
    P0, _ = fk(rest_pose())
    P1, _ = fk(pose_with(root_tx=J["root"][0] + 1.0, root_ty=J["root"][1] - 2.0))
    for n in JOINT_NAMES:
        np.testing.assert_allclose(P1[n] - P0[n], [1.0, -2.0, 0.0], atol=1e-14)


def test_shoulder_90_degrees_forward_puts_wrist_in_front():
    # shoulder_r_rx = +90 deg swings the whole right arm forward: wrist 0.56 m ahead of the shoulder.
    P, _ = fk(pose_with(shoulder_r_rx=np.pi / 2))
    np.testing.assert_allclose(P["wrist_r"], J["shoulder_r"] + [0.0, 0.56, 0.0], atol=1e-12)
    np.testing.assert_allclose(P["elbow_r"], J["shoulder_r"] + [0.0, 0.30, 0.0], atol=1e-12)
    np.testing.assert_allclose(P["wrist_l"], J["wrist_l"], atol=1e-15)  # the other arm stays


@pytest.mark.parametrize(
    "name, angle, direction",
    [("shoulder_r_ry", 45, (0, 0, -1)), ("shoulder_r_ry", -45, (1, 0, 0)),
     ("shoulder_l_ry", -45, (0, 0, -1)), ("shoulder_l_ry", 45, (-1, 0, 0))],
)  # fmt: skip
def test_shoulder_frontal_rotation(name, angle, direction):
    side = name.split("_")[1]
    P, _ = fk(pose_with(**{name: np.deg2rad(angle)}))
    np.testing.assert_allclose(P[f"wrist_{side}"], J[f"shoulder_{side}"] + 0.56 * np.array(direction), atol=1e-12)


def test_elbow_flexion_90_degrees():
    P, _ = fk(pose_with(elbow_r_rx=np.pi / 2))
    np.testing.assert_allclose(P["wrist_r"], J["elbow_r"] + [0.0, 0.26, 0.0], atol=1e-12)
    # The shoulder turns the bent arm with it: arm down (ry +45) and elbow at 90 -> forearm forward.
    P, _ = fk(pose_with(shoulder_r_ry=np.pi / 4, elbow_r_rx=np.pi / 2))
    np.testing.assert_allclose(P["wrist_r"], J["shoulder_r"] + [0.0, 0.26, -0.30], atol=1e-12)


def test_knee_flexion_90_degrees():
    # Rx(-90) maps (a, b, c) to (a, c, -b): the shank (0, -0.01, -0.42) turns to (0, -0.42, 0.01).
    P, _ = fk(pose_with(knee_l_rx=-np.pi / 2))
    np.testing.assert_allclose(P["ankle_l"], J["knee_l"] + [0.0, -0.42, 0.01], atol=1e-12)


def test_root_heading_90_degrees():
    # root_rz = +90 deg turns the actor from facing +Y to facing -X; its right (+X) turns to +Y.
    P, kin = fk(pose_with(root_rz=np.pi / 2))
    r = J["hip_r"] - J["root"]
    np.testing.assert_allclose(P["hip_r"], J["root"] + [-r[1], r[0], r[2]], atol=1e-12)
    np.testing.assert_allclose(kin.rotations[0] @ [0, 1, 0], [-1, 0, 0], atol=1e-15)


def test_root_euler_order_is_zyx():
    rx, ry, rz = 0.3, -0.4, 1.1
    R = joint_rotations(pose_with(root_rx=rx, root_ry=ry, root_rz=rz))[0]
    expected = Rotation.from_euler("z", rz).as_matrix() @ Rotation.from_euler("y", ry).as_matrix() @ Rotation.from_euler("x", rx).as_matrix()
    np.testing.assert_allclose(R, expected, atol=1e-15)


def test_joint_euler_order_is_xyz():
    a, b, c = 0.2, -0.5, 0.7
    R = joint_rotations(pose_with(hip_r_rx=a, hip_r_ry=b, hip_r_rz=c))[JOINT_NAMES.index("hip_r")]
    expected = Rotation.from_euler("x", a).as_matrix() @ Rotation.from_euler("y", b).as_matrix() @ Rotation.from_euler("z", c).as_matrix()
    np.testing.assert_allclose(R, expected, atol=1e-15)


def test_twist_of_upper_arm_keeps_elbow_fixed():
    P, _ = fk(pose_with(shoulder_r_rz=1.0))
    np.testing.assert_allclose(P["elbow_r"], J["elbow_r"], atol=1e-12)
    np.testing.assert_allclose(P["wrist_r"], J["wrist_r"], atol=1e-12)


def test_random_poses_preserve_bone_lengths_and_rotations(rng_seed=7):
    rng = np.random.default_rng(rng_seed)
    for _ in range(20):
        P, kin = fk(random_pose(rng))
        for j in range(1, 17):
            par = JOINT_PARENTS[j]
            assert np.linalg.norm(kin.positions[j] - kin.positions[par]) == pytest.approx(
                np.linalg.norm(SK.joints[j] - SK.joints[par]), abs=1e-12
            )
        Q = kin.rotations
        np.testing.assert_allclose(Q @ Q.transpose(0, 2, 1), np.broadcast_to(np.eye(3), Q.shape), atol=1e-12)
        np.testing.assert_allclose(np.linalg.det(Q), 1.0, atol=1e-12)


# -- bone scales ----------------------------------------------------------------------------
def test_bone_scale_scales_bone_length_exactly():
    scales = np.ones(16)
    scales[SEGMENT_NAMES.index("thigh_r")] = 1.2
    P, _ = fk(rest_pose(), scales)
    assert np.linalg.norm(P["knee_r"] - P["hip_r"]) == pytest.approx(1.2 * np.linalg.norm(J["knee_r"] - J["hip_r"]), rel=1e-14)
    # the shank rides along rigidly; the other leg is untouched
    np.testing.assert_allclose(P["ankle_r"] - P["knee_r"], J["ankle_r"] - J["knee_r"], atol=1e-15)
    np.testing.assert_allclose(P["knee_l"], J["knee_l"], atol=1e-15)


def test_random_bone_scales_in_random_pose():
    rng = np.random.default_rng(3)
    scales = rng.uniform(0.7, 1.4, 16)
    _, kin = fk(random_pose(rng), scales)
    for s, (j, e) in enumerate(zip(SEGMENT_JOINT, SEGMENT_END)):
        if e >= 0:
            assert np.linalg.norm(kin.positions[e] - kin.positions[j]) == pytest.approx(scales[s] * SK.bone_lengths[s], rel=1e-12)


def test_thorax_scale_moves_neck_and_shoulders():
    scales = np.ones(16)
    scales[SEGMENT_NAMES.index("thorax")] = 1.5
    P, _ = fk(rest_pose(), scales)
    for n in ("neck", "shoulder_l", "shoulder_r"):
        np.testing.assert_allclose(P[n] - J["chest"], 1.5 * (J[n] - J["chest"]), atol=1e-14)


@pytest.mark.parametrize("bad, match", [(np.ones(15), r"shape \(16,\)"), (np.r_[np.ones(15), 0.0], "foot_r"),
                                         (np.r_[np.ones(15), np.nan], "finite")])  # fmt: skip
def test_bone_scales_rejected(bad, match):
    with pytest.raises(ValueError, match=match):
        check_bone_scales(bad)
    with pytest.raises(ValueError, match=match):
        forward_kinematics(SK, rest_pose(), bone_scales=bad)


# -- parameter vectors ----------------------------------------------------------------------------
@pytest.mark.parametrize("bad", [np.zeros(34), np.zeros(36), np.zeros((35, 1)), np.zeros(0)])
def test_check_pose_wrong_length(bad):
    with pytest.raises(ValueError, match=r"pose must have shape \(35,\), got"):
        check_pose(bad)
    with pytest.raises(ValueError, match=r"pose must have shape \(35,\)"):
        forward_kinematics(SK, bad)


@pytest.mark.parametrize("value", [np.nan, np.inf, -np.inf])
def test_check_pose_non_finite(value):
    p = rest_pose()
    p[10] = value
    with pytest.raises(ValueError, match=r"pose must be finite, got 1 NaN or infinite"):
        check_pose(p)


def test_check_pose_type_and_copy():
    with pytest.raises(TypeError, match="pose must be a numeric array"):
        check_pose(["a"] * 35)
    with pytest.raises(TypeError, match="skeleton must be a Skeleton"):
        forward_kinematics("default", rest_pose())
    p = rest_pose()
    q = check_pose(p)
    q[0] = 99
    assert p[0] != 99


def test_clip_to_limits_enforces_joint_limits():
    p = rest_pose()
    p[PARAM_NAMES.index("elbow_r_rx")] = -0.5  # hyperextended
    p[PARAM_NAMES.index("knee_l_rx")] = 0.3  # bent forward
    p[PARAM_NAMES.index("neck_rz")] = 10.0
    assert not within_limits(p).all()
    c = clip_to_limits(p)
    assert within_limits(c).all()
    assert c[PARAM_NAMES.index("elbow_r_rx")] == 0.0
    assert c[PARAM_NAMES.index("knee_l_rx")] == 0.0
    assert c[PARAM_NAMES.index("neck_rz")] == PARAM_BOUNDS[PARAM_NAMES.index("neck_rz"), 1]
    changed = np.flatnonzero(c != p)
    assert sorted(PARAM_NAMES[i] for i in changed) == ["elbow_r_rx", "knee_l_rx", "neck_rz"]
    assert p[PARAM_NAMES.index("elbow_r_rx")] == -0.5  # input not modified


def test_clip_to_limits_batch_and_idempotent():
    rng = np.random.default_rng(0)
    P = rng.uniform(-5, 5, (6, 35))
    C = clip_to_limits(P)
    assert C.shape == P.shape
    np.testing.assert_array_equal(clip_to_limits(C), C)
    assert all(within_limits(c).all() for c in C)
    with pytest.raises(ValueError, match=r"pose must have shape \(35,\) or \(k, 35\)"):
        clip_to_limits(np.zeros(7))
    with pytest.raises(ValueError, match="finite"):
        clip_to_limits(np.full(35, np.nan))


def test_dict_round_trip():
    p = np.random.default_rng(1).normal(size=35)
    d = pose_to_dict(p)
    assert list(d) == list(PARAM_NAMES)
    np.testing.assert_array_equal(pose_from_dict(d), p)


def test_pose_from_dict_partial_and_errors():
    base = rest_pose()
    p = pose_from_dict({"elbow_l_rx": 0.5}, default=base)
    assert p[PARAM_NAMES.index("elbow_l_rx")] == 0.5 and np.sum(p != base) == 1
    with pytest.raises(ValueError, match="missing 34 parameter"):
        pose_from_dict({"elbow_l_rx": 0.5})
    with pytest.raises(ValueError, match="unknown parameter name.*elbow_x"):
        pose_from_dict({"elbow_x": 0.5}, default=base)
    with pytest.raises(ValueError, match="values must be finite"):
        pose_from_dict({"elbow_l_rx": float("nan")}, default=base)
    with pytest.raises(TypeError, match="values must be a mapping"):
        pose_from_dict([0.0] * 35)

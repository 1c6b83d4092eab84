"""Tests of toolkit.fit.skeleton_scale and .shape_block: shape blocks over frames, bone scales, the first pose."""

import numpy as np
import pytest

from toolkit.body.skeleton import SEGMENT_NAMES
from toolkit.fit.shape_block import fit_shape_block, replace_shape
from toolkit.fit.skeleton_scale import SCALE_BLOCKS, adapt_skeleton, fit_bone_scales, initial_pose


def scaled(scene, **scales):
    b = np.ones(16)
    for k, v in scales.items():
        b[SEGMENT_NAMES.index(k)] = v
    return replace_shape(scene.shape, bone_scales=b)


def test_scale_blocks_cover_every_segment_once():
    flat = [s for b in SCALE_BLOCKS for s in b]
    assert sorted(flat) == sorted(SEGMENT_NAMES)


def test_replace_shape_copies():
    class NT(tuple):
        pass

    from toolkit.body.model import BodyShape

    s = BodyShape(np.ones(16), np.ones((16, 4, 4)))
    t = replace_shape(s, bone_scales=np.full(16, 2.0))
    assert s.bone_scales[0] == 1.0 and t.bone_scales[0] == 2.0
    with pytest.raises(TypeError, match="must be a BodyShape"):
        replace_shape(NT(), bone_scales=1)


def test_shape_block_over_two_frames_recovers_a_forearm_scale(scene):
    true = scaled(scene, forearm_l=1.2)
    p1 = scene.pose()
    p2 = scene.pose(x=-0.2, yaw=-0.7)
    E = [scene.energy(p1, true), scene.energy(p2, true)]
    s = SEGMENT_NAMES.index("forearm_l")

    def apply(shape, x):
        b = np.array(shape.bone_scales)
        b[s] = x[0]
        return replace_shape(shape, bone_scales=b)

    segs = [s, SEGMENT_NAMES.index("hand_l")]
    r = fit_shape_block(scene.model, scene.shape, [p1, p2], E, [1.0], apply, segs, lower=[0.7], upper=[1.4],
                        step=[0.05], level=0)
    assert abs(r.x[0] - 1.2) < 0.05
    # The energy reported is the sum of both frames' EF at the fitted value.
    sh = apply(scene.shape, r.x)
    tot = sum(e.xor(scene.model.evaluate(sh, p).V, scene.model.faces).total for e, p in zip(E, [p1, p2]))
    assert r.xor_px == pytest.approx(tot)
    with pytest.raises(ValueError, match="equal length"):
        fit_shape_block(scene.model, scene.shape, [p1], E, [1.0], apply, segs, lower=[0.7], upper=[1.4], step=[0.05])


def test_fit_bone_scales_recovers_arm_scales(scene):
    true = scaled(scene, upper_arm_l=1.15, upper_arm_r=1.15)
    p = scene.pose()
    E = [scene.energy(p, true)]
    before = E[0].xor(scene.model.evaluate(scene.shape, p).V, scene.model.faces, level=0).total
    r = fit_bone_scales(scene.model, scene.shape, [p], E, level=0, blocks=[("upper_arm_l", "upper_arm_r")])
    assert r.xor_px < before / 3
    b = r.shape.bone_scales
    assert abs(b[SEGMENT_NAMES.index("upper_arm_l")] - 1.15) < 0.05
    assert abs(b[SEGMENT_NAMES.index("upper_arm_r")] - 1.15) < 0.05
    assert r.n_evals > 0
    # Arms do not move the feet: the pose is untouched.
    np.testing.assert_array_equal(r.poses[0], p)


def test_fit_bone_scales_fits_the_root_height_with_the_legs(scene):
    true = scaled(scene, shank_l=0.9, shank_r=0.9)
    p = scene.pose()
    p_true = p.copy()
    p_true[2] -= 0.04  # 10 % shorter shanks (0.40 m) put the pelvis 4 cm lower
    E = [scene.energy(p_true, true)]
    before = E[0].xor(scene.model.evaluate(scene.shape, p).V, scene.model.faces, level=0).total
    r = fit_bone_scales(scene.model, scene.shape, [p], E, level=0, blocks=[("shank_l", "shank_r")])
    assert r.xor_px < before / 3
    # At 128 px one pixel is 3 cm, about 8 % of a shank: the scale moves the right way.
    assert np.all(r.shape.bone_scales[[SEGMENT_NAMES.index("shank_l"), SEGMENT_NAMES.index("shank_r")]] < 0.99)
    assert abs(r.poses[0, 2] - p_true[2]) < 0.015
    np.testing.assert_array_equal(np.delete(r.poses[0], 2), np.delete(p, 2))
    # Without the coupling the root stays where it was.
    r0 = fit_bone_scales(scene.model, scene.shape, [p], E, level=0, blocks=[("shank_l", "shank_r")], couple_root=False)
    assert r0.poses[0, 2] == p[2]


def test_initial_pose_finds_position_and_facing(scene):
    for yaw in (0.5, 0.5 + np.pi - 2 * np.pi):
        true = scene.pose(x=0.3, y=-0.25, yaw=yaw)
        E = scene.energy(true)
        # The facing is tested at 64 px, as the pipeline tests it at its first fitting level
        # (128 px for 512 px cameras): at this scene's coarsest level (32 px) the two facings
        # of the template in its init pose differ by a few pixels of EF (29 / 43 with the
        # knee at 0.48 m, 36 / 34 with it at 0.50 m).
        ip = initial_pose(scene.model, E, voxel_size=0.05, level=1)
        assert np.linalg.norm(ip.pose[:2] - true[:2]) < 0.04
        d = np.angle(np.exp(1j * (ip.pose[5] - yaw)))
        assert abs(d) < 0.1, (yaw, ip.pose[5], ip.yaw_xor_px)
        assert ip.xor_px == min(ip.yaw_xor_px)
        assert ip.yaw_xor_px.max() > ip.yaw_xor_px.min()


def test_initial_pose_takes_the_facing_of_the_keypoints_hip_line(scene):
    from toolkit.body.skeleton import JOINT_NAMES, forward_kinematics
    from toolkit.fit.landmarks import KEYPOINT_JOINTS

    true = scene.pose(x=0.3, y=-0.25, yaw=0.5)
    E = scene.energy(true)
    P = forward_kinematics(scene.model.skeleton, true, bone_scales=scene.shape.bone_scales).positions
    J = P[[JOINT_NAMES.index(n) for n in KEYPOINT_JOINTS]]
    conf = np.ones(len(KEYPOINT_JOINTS))
    agree = initial_pose(scene.model, E, voxel_size=0.05, level=1, keypoints=(J, conf))
    assert agree.facing_from == "keypoints" and agree.xor_px == min(agree.yaw_xor_px)
    assert abs(np.angle(np.exp(1j * (agree.pose[5] - 0.5)))) < 0.1
    # keypoints of a person facing the other way (left and right hips exchanged): they decide
    swapped = J.copy()
    hl, hr = KEYPOINT_JOINTS.index("hip_l"), KEYPOINT_JOINTS.index("hip_r")
    swapped[[hl, hr]] = J[[hr, hl]]
    other = initial_pose(scene.model, E, voxel_size=0.05, level=1, keypoints=(swapped, conf))
    assert other.facing_from == "keypoints" and other.xor_px == max(other.yaw_xor_px)
    assert abs(np.angle(np.exp(1j * (other.pose[5] - 0.5 - np.pi)))) < 0.3
    # hips unseen: the silhouettes decide
    conf[hl] = 0.0
    alone = initial_pose(scene.model, E, voxel_size=0.05, level=1, keypoints=(swapped, conf))
    assert alone.facing_from == "silhouettes" and alone.xor_px == min(alone.yaw_xor_px)


def test_adapt_skeleton_lowers_the_energy(scene):
    true = scaled(scene, thigh_l=1.1, thigh_r=1.1, thorax=1.08)
    p = scene.pose()
    p_true = p.copy()
    p_true[2] += 0.04  # longer thighs lift the pelvis
    E = [scene.energy(p_true, true)]
    e0 = E[0].xor(scene.model.evaluate(scene.shape, p).V, scene.model.faces, level=1).total
    seen = []
    r = adapt_skeleton(scene.model, scene.shape, [p], E, iterations=2, levels=[1, 1], max_evals=40,
                       progress=seen.append, rng=0)
    assert [l.split(":")[0] for l in seen] == ["skeleton adaptation iteration 1", "skeleton adaptation iteration 2"]
    assert r.xor_px[-1] < e0 / 2
    assert r.poses.shape == (1, 35)
    with pytest.raises(ValueError, match="iterations must be >= 1"):
        adapt_skeleton(scene.model, scene.shape, [p], E, iterations=0)
    with pytest.raises(ValueError, match="equal length"):
        adapt_skeleton(scene.model, scene.shape, [p, p], E)


def test_couple_joints_fits_angles_with_the_bone(scene):
    # A bent elbow seen with a wrong start angle: the forearm scale alone cannot explain
    # it; fitted together with the elbow (and wrist) angles it can.
    from toolkit.body.skeleton import PARAM_NAMES

    true = scaled(scene, forearm_r=1.15)
    p_true = scene.pose()
    e = PARAM_NAMES.index("elbow_r_rx")
    p_true[e] = 1.0
    E = [scene.energy(p_true, true)]
    start = p_true.copy()
    start[e] = 0.85
    alone = fit_bone_scales(scene.model, scene.shape, [start], E, level=0, blocks=[("forearm_r",)])
    both = fit_bone_scales(scene.model, scene.shape, [start], E, level=0, blocks=[("forearm_r",)], couple_joints=True)
    assert both.xor_px < alone.xor_px
    assert abs(both.poses[0, e] - 1.0) < 0.08
    assert abs(both.shape.bone_scales[SEGMENT_NAMES.index("forearm_r")] - 1.15) < 0.06
    # Only the elbow's and the wrist's angles moved.
    moved = {PARAM_NAMES[i] for i in np.flatnonzero(both.poses[0] != start)}
    assert moved <= {"elbow_r_rx", "wrist_r_rx", "wrist_r_ry"}

"""Tests of toolkit.fit.skeleton_scale: shape blocks over frames, bone scales, the first pose."""

import numpy as np
import pytest

from toolkit.body.skeleton import SEGMENT_NAMES
from toolkit.fit.skeleton_scale import (
    SCALE_BLOCKS,
    adapt_skeleton,
    fit_bone_scales,
    fit_shape_block,
    initial_pose,
    replace_shape,
)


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


def test_fit_bone_scales_improves_the_energy(scene):
    true = scaled(scene, upper_arm_l=1.15, upper_arm_r=1.15, shank_l=0.9, shank_r=0.9)
    p = scene.pose()
    p_true = p.copy()
    E = [scene.energy(p_true, true)]
    before = E[0].xor(scene.model.evaluate(scene.shape, p).V, scene.model.faces, level=0).total
    shape, xor, n = fit_bone_scales(scene.model, scene.shape, [p], E, level=0,
                                    blocks=[("upper_arm_l", "upper_arm_r"), ("shank_l", "shank_r")])
    assert xor < before / 3
    b = shape.bone_scales
    assert abs(b[SEGMENT_NAMES.index("upper_arm_l")] - 1.15) < 0.05
    assert abs(b[SEGMENT_NAMES.index("shank_r")] - 0.9) < 0.05
    assert n > 0


def test_initial_pose_finds_position_and_facing(scene):
    for yaw in (0.5, 0.5 + np.pi - 2 * np.pi):
        true = scene.pose(x=0.3, y=-0.25, yaw=yaw)
        E = scene.energy(true)
        ip = initial_pose(scene.model, E, voxel_size=0.05)
        assert np.linalg.norm(ip.pose[:2] - true[:2]) < 0.04
        d = np.angle(np.exp(1j * (ip.pose[5] - yaw)))
        assert abs(d) < 0.1, (yaw, ip.pose[5], ip.yaw_xor_px)
        assert ip.xor_px == min(ip.yaw_xor_px)
        assert ip.yaw_xor_px.max() > ip.yaw_xor_px.min()


def test_adapt_skeleton_lowers_the_energy(scene):
    true = scaled(scene, thigh_l=1.1, thigh_r=1.1, thorax=1.08)
    p = scene.pose()
    p_true = p.copy()
    p_true[2] += 0.04  # longer thighs lift the pelvis
    E = [scene.energy(p_true, true)]
    e0 = E[0].xor(scene.model.evaluate(scene.shape, p).V, scene.model.faces, level=1).total
    seen = []
    r = adapt_skeleton(scene.model, scene.shape, [p], E, iterations=2, levels=[1, 1], max_evals=40,
                       progress=lambda i, x: seen.append(i), rng=0)
    assert seen == [0, 1]
    assert r.xor_px[-1] < e0 / 2
    assert r.poses.shape == (1, 35)
    with pytest.raises(ValueError, match="iterations must be >= 1"):
        adapt_skeleton(scene.model, scene.shape, [p], E, iterations=0)
    with pytest.raises(ValueError, match="equal length"):
        adapt_skeleton(scene.model, scene.shape, [p, p], E)

"""Tests of the joint pivots (BodyShape.joint_offsets): the model's posing and their fit."""

import numpy as np
import pytest

from toolkit.body.model import BodyShape, read_body_json, write_body_json
from toolkit.body.skeleton import JOINT_NAMES, PARAM_NAMES
from toolkit.fit.shape_block import replace_shape
from toolkit.fit.skeleton_scale import OFFSET_BLOCKS, fit_joint_offsets

KL, KR = JOINT_NAMES.index("knee_l"), JOINT_NAMES.index("knee_r")


def _offsets(rng, root=False):
    o = rng.normal(0.0, 0.03, (len(JOINT_NAMES), 3))
    if not root:
        o[0] = 0.0
    return o


def test_zero_offsets_are_bit_identical_to_none(scene):
    rng = np.random.default_rng(1)
    sh = replace_shape(scene.shape, bone_scales=rng.uniform(0.9, 1.1, 16))
    p = scene.pose()
    p[PARAM_NAMES.index("knee_l_rx")] = -1.0
    a = scene.model.evaluate(sh, p)
    b = scene.model.evaluate(replace_shape(sh, joint_offsets=np.zeros((17, 3))), p)
    np.testing.assert_array_equal(a.V, b.V)
    np.testing.assert_array_equal(a.joints, b.joints)


def test_offsets_move_pivots_not_the_rest_surface(scene):
    o = _offsets(np.random.default_rng(2))
    sh = replace_shape(scene.shape, joint_offsets=o)
    p = scene.model.rest_pose(scene.shape)
    a, b = scene.model.evaluate(scene.shape, p), scene.model.evaluate(sh, p)
    np.testing.assert_allclose(b.V, a.V, atol=1e-12)
    np.testing.assert_allclose(b.joints - a.joints, o, atol=1e-12)
    # bending the knee turns the shank about the moved pivot: the pivot stays put
    q = p.copy()
    q[PARAM_NAMES.index("knee_l_rx")] = -1.2
    np.testing.assert_allclose(scene.model.evaluate(sh, q).joints[KL], b.joints[KL], atol=1e-12)
    assert not np.allclose(scene.model.evaluate(sh, q).V, scene.model.evaluate(scene.shape, q).V)


def test_offsets_round_trip_through_body_json(scene, tmp_path):
    o = _offsets(np.random.default_rng(3))
    sh = replace_shape(scene.shape, joint_offsets=o)
    write_body_json(tmp_path / "body.json", scene.model, sh)
    _, back = read_body_json(tmp_path / "body.json")
    np.testing.assert_array_equal(back.joint_offsets, o)
    write_body_json(tmp_path / "plain.json", scene.model, scene.shape)
    assert read_body_json(tmp_path / "plain.json")[1].joint_offsets is None
    with pytest.raises(ValueError, match="joint_offsets"):
        scene.model.check_shape(BodyShape(np.ones(16), np.ones((16, 4, 4)), None, np.zeros((16, 3))))


def test_fit_joint_offsets_finds_a_knee_pivot(scene):
    o = np.zeros((17, 3))
    o[KR] = o[KL] = [0.0, 0.0, 0.05]
    true = replace_shape(scene.shape, joint_offsets=o)
    poses = []
    for k, (x, yaw) in enumerate([(0.2, 0.5), (-0.1, -0.7)]):
        p = scene.pose(x=x, yaw=yaw)
        p[PARAM_NAMES.index("knee_l_rx")] = -1.2
        p[PARAM_NAMES.index("knee_r_rx")] = -0.8
        poses.append(p)
    E = [scene.energy(p, true) for p in poses]
    before = sum(e.xor(scene.model.evaluate(scene.shape, p).V, scene.model.faces).total for e, p in zip(E, poses))
    r = fit_joint_offsets(scene.model, scene.shape, poses, E, level=0, blocks=[("knee_l", "knee_r")])
    assert r.xor_px < before / 2
    assert r.shape.joint_offsets[KR, 2] > 0.03
    np.testing.assert_allclose(r.shape.joint_offsets[KL], r.shape.joint_offsets[KR] * [-1, 1, 1])
    assert {j for b in OFFSET_BLOCKS for j in b} <= set(JOINT_NAMES)

"""Tests of toolkit.fit.pose, .blocks and .priors: hierarchy blocks, partial rendering, pose recovery, the twist prior."""

import numpy as np
import pytest

from toolkit.body.skeleton import PARAM_BOUNDS, PARAM_NAMES, SEGMENT_NAMES
from toolkit.fit.blocks import POSE_BLOCKS, SegmentSplit, moved_segments, param_indices
from toolkit.fit.pose import fit_pose, fit_pose_block


def names(segs):
    return sorted(SEGMENT_NAMES[s] for s in segs)


def test_param_indices_hand_checked():
    np.testing.assert_array_equal(param_indices(["root"]), [0, 1, 2, 3, 4, 5])
    assert [PARAM_NAMES[i] for i in param_indices(["elbow_l", "wrist_r"])] == ["elbow_l_rx", "wrist_r_rx", "wrist_r_ry"]
    assert len(param_indices(["head"])) == 0
    # The blocks cover every parameter exactly once.
    allp = np.concatenate([param_indices(b) for b in POSE_BLOCKS])
    assert sorted(allp.tolist()) == list(range(35))


def test_moved_segments_follow_the_hierarchy():
    assert names(moved_segments(["shoulder_l"])) == ["forearm_l", "hand_l", "upper_arm_l"]
    assert names(moved_segments(["knee_r"])) == ["foot_r", "shank_r"]
    assert len(moved_segments(["root"])) == 16
    assert names(moved_segments(["chest"])) == sorted(["thorax", "head", "upper_arm_l", "upper_arm_r", "forearm_l",
                                                       "forearm_r", "hand_l", "hand_r"])
    with pytest.raises(ValueError, match="unknown joint 'toe'"):
        moved_segments(["toe"])
    with pytest.raises(ValueError, match="unknown joint"):
        param_indices(["toe"])


def test_segment_split_partitions_the_faces(scene):
    m = scene.model
    segs = moved_segments(["elbow_r"])
    sp = SegmentSplit(m.faces, m.vertex_segment, segs)
    assert len(sp.faces_moving) + len(sp.faces_fixed) == len(m.faces)
    assert set(np.unique(m.vertex_segment[sp.vertices]).tolist()) == set(segs.tolist())
    assert np.all(np.isin(m.vertex_segment[sp.faces_fixed], segs, invert=True))


def test_block_fit_recovers_an_elbow_and_renders_only_the_arm(scene):
    true = scene.pose()
    i = PARAM_NAMES.index("elbow_r_rx")
    true[i] = 0.6
    E = scene.energy(true)
    start = true.copy()
    start[i] = 0.25
    before = E.xor(scene.model.evaluate(scene.shape, start).V, scene.model.faces, level=0).total
    r = fit_pose_block(scene.model, scene.shape, start, E, ("elbow_r",), level=0)
    assert r.xor_px < before / 4
    assert abs(r.pose[i] - 0.6) < 0.06
    # Only the block's parameter moved.
    d = np.flatnonzero(r.pose != start)
    assert d.tolist() == [i]


@pytest.mark.slow  # lbfgs with finite differences: its file is scheduled first (tests/conftest.py)
@pytest.mark.parametrize("method", ["bobyqa", "lbfgs"])
def test_fit_pose_recovers_a_known_perturbation(scene, method):
    true = scene.pose()
    true[param_indices(["shoulder_l"])] += [0.3, -0.2, 0.0]
    true[param_indices(["knee_r"])] -= 0.4
    true[param_indices(["hip_r"])] += [0.3, 0.0, 0.0]
    E = scene.energy(true)
    start = true.copy()
    start[0:2] += [0.04, -0.03]
    start[5] += 0.08
    start[param_indices(["shoulder_l"])] -= [0.2, -0.15, 0.0]
    start[param_indices(["knee_r"])] += 0.25
    J_true = scene.joints(true)
    err0 = np.linalg.norm(scene.joints(start) - J_true, axis=1).mean()
    r = fit_pose(scene.model, scene.shape, start, E, levels=[1, 0], method=method, max_evals=60)
    err = np.linalg.norm(scene.joints(r.pose) - J_true, axis=1).mean()
    # 1 px is about 3 cm at the actor in these 128 px images.
    assert err < 0.025 < err0
    assert r.xor_px < 0.1 * sum(m.sum() for m in E.level(0).masks)
    assert r.n_evals > 0


def test_fit_pose_at_the_truth_stays_there(scene):
    true = scene.pose()
    E = scene.energy(true)
    r = fit_pose(scene.model, scene.shape, true, E, levels=[0])
    assert r.xor_px == 0
    np.testing.assert_allclose(r.pose, true, atol=1e-12)


def test_bad_input(scene):
    E = scene.energy(scene.pose())
    with pytest.raises(TypeError, match="energy must be a SilhouetteEnergy"):
        fit_pose(scene.model, scene.shape, scene.pose(), "E")
    with pytest.raises(ValueError, match=r"pose0 must have shape \(35,\)"):
        fit_pose(scene.model, scene.shape, np.zeros(3), E)
    with pytest.raises(ValueError, match="sweeps must be >= 1"):
        fit_pose(scene.model, scene.shape, scene.pose(), E, sweeps=0)
    with pytest.raises(ValueError, match="method must be one of"):
        fit_pose_block(scene.model, scene.shape, scene.pose(), E, ("elbow_l",), method="powell")


def test_twist_penalty_hand_worked(scene):
    from toolkit.fit.priors import TWIST_PARAMS, twist_penalty

    E = scene.energy(scene.pose())
    p = scene.pose()
    assert twist_penalty(p, E, weight=1.0) == 0.0  # the rest pose has no twist
    p[PARAM_NAMES.index("hip_l_rz")] = 0.2
    p[PARAM_NAMES.index("shoulder_r_rz")] = -0.1
    p[PARAM_NAMES.index("spine_rz")] = 0.5  # not a limb twist: free
    assert twist_penalty(p, E, level=1, weight=2.0) == pytest.approx(2.0 * E.outline_px(1) * (0.04 + 0.01))
    assert twist_penalty(p, E, weight=0.0) == 0.0
    assert set(TWIST_PARAMS) == {"hip_l_rz", "hip_r_rz", "shoulder_l_rz", "shoulder_r_rz"}
    with pytest.raises(ValueError, match="twist_weight must be >= 0"):
        fit_pose_block(scene.model, scene.shape, p, E, ("hip_l", "knee_l"), twist_weight=-1.0)


def test_twist_prior_pulls_the_twist_towards_neutral_and_reports_pure_ef(scene):
    # The true leg is twisted by 0.3 rad; EF alone moves the twist towards it from
    # 0.15 (the foot shows it a little); a strong prior trades EF for a twist nearer 0;
    # xor_px stays EF itself.
    true = scene.pose()
    i = PARAM_NAMES.index("hip_r_rz")
    true[i] = 0.3
    E = scene.energy(true)
    start = true.copy()
    start[i] = 0.15
    free = fit_pose_block(scene.model, scene.shape, start, E, ("hip_r", "knee_r"), level=0)
    held = fit_pose_block(scene.model, scene.shape, start, E, ("hip_r", "knee_r"), level=0, twist_weight=5.0)
    assert free.pose[i] > 0.15
    assert 0.0 <= held.pose[i] < free.pose[i] - 0.05
    assert held.xor_px >= free.xor_px
    ef = E.xor(scene.model.evaluate(scene.shape, held.pose).V, scene.model.faces, level=0).total
    assert held.xor_px == ef
    # A block without a twist ignores the weight.
    a = fit_pose_block(scene.model, scene.shape, start, E, ("knee_r",), level=0)
    b = fit_pose_block(scene.model, scene.shape, start, E, ("knee_r",), level=0, twist_weight=5.0)
    np.testing.assert_array_equal(a.pose, b.pose)

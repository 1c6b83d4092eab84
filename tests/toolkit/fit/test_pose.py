"""Tests of toolkit.fit.pose: hierarchy blocks, partial rendering, pose recovery, tracking."""

import numpy as np
import pytest

from toolkit.body.skeleton import PARAM_BOUNDS, PARAM_NAMES, SEGMENT_NAMES
from toolkit.fit.pose import (
    POSE_BLOCKS,
    SegmentSplit,
    fit_pose,
    fit_pose_block,
    moved_segments,
    param_indices,
    predict_pose,
    track_poses,
    turn_heading,
)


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


def test_predict_pose_constant_velocity_and_limits():
    a = np.zeros(35)
    b = np.zeros(35)
    b[0] = 0.1
    b[PARAM_NAMES.index("elbow_l_rx")] = 0.1
    p = predict_pose([a, b])
    assert p[0] == pytest.approx(0.2)
    assert p[PARAM_NAMES.index("elbow_l_rx")] == pytest.approx(0.2)
    # The elbow cannot hyperextend: 0 - 0.1 would be -0.1, clipped to the limit 0.
    q = predict_pose([b, a])
    assert q[PARAM_NAMES.index("elbow_l_rx")] == PARAM_BOUNDS[PARAM_NAMES.index("elbow_l_rx"), 0] == 0.0
    np.testing.assert_array_equal(predict_pose([b]), b)
    with pytest.raises(ValueError, match="at least one pose"):
        predict_pose([])
    with pytest.raises(ValueError, match=r"previous\[-1\] must have shape \(35,\)"):
        predict_pose([np.zeros(3)])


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


def test_track_poses_follows_a_motion(scene):
    frames = []
    for k in range(3):
        p = scene.pose(x=0.2 + 0.03 * k)
        p[PARAM_NAMES.index("elbow_l_rx")] = 0.15 * k
        frames.append(p)
    energies = [scene.energy(p) for p in frames]
    seen = []
    r = track_poses(scene.model, scene.shape, energies, frames[0], levels=[0], max_evals=40,
                    progress=lambda i, fit: seen.append(i), rng=0)
    assert seen == [0, 1, 2]
    assert r.poses.shape == (3, 35)
    for p, q in zip(r.poses, frames):
        assert np.linalg.norm(scene.joints(p) - scene.joints(q), axis=1).mean() < 0.02
    assert r.xor_px.shape == (3,) and r.retried.dtype == bool
    # Lazy energies need n_frames.
    with pytest.raises(ValueError, match="n_frames is required"):
        track_poses(scene.model, scene.shape, lambda i: energies[i], frames[0])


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


def test_hold_world_keeps_the_hips_orientation_while_the_root_turns(scene):
    from toolkit.body.skeleton import JOINT_NAMES, joint_rotations
    from toolkit.fit.pose import _HeldChildren

    p = scene.pose()
    p[param_indices(["hip_l"])] = [0.3, 0.1, -0.2]
    p[param_indices(["hip_r"])] = [-0.2, -0.1, 0.1]
    held = _HeldChildren(p, ("hip_l", "hip_r"))
    q = p.copy()
    q[3:6] += [0.05, -0.04, 0.3]
    q = held.apply(q)
    R0, R1 = joint_rotations(p), joint_rotations(q)
    for j in ("hip_l", "hip_r"):
        k = JOINT_NAMES.index(j)
        np.testing.assert_allclose(R1[0] @ R1[k], R0[0] @ R0[k], atol=1e-9)
    # ... so each thigh keeps its direction in the world, while a plain root turn swings it.
    J0, J1 = scene.joints(p), scene.joints(q)
    q2 = p.copy()
    q2[3:6] += [0.05, -0.04, 0.3]
    J2 = scene.joints(q2)
    for side in ("l", "r"):
        h, k = JOINT_NAMES.index(f"hip_{side}"), JOINT_NAMES.index(f"knee_{side}")
        np.testing.assert_allclose(J1[k] - J1[h], J0[k] - J0[h], atol=1e-9)
        assert np.linalg.norm((J2[k] - J2[h]) - (J0[k] - J0[h])) > 0.02
    with pytest.raises(ValueError, match="not a child joint of the root"):
        _HeldChildren(p, ("knee_l",))


def test_block_with_hold_world_and_torso_only(scene):
    from toolkit.body.skeleton import SEGMENT_NAMES as S

    true = scene.pose()
    E = scene.energy(true)
    start = true.copy()
    start[5] += 0.1
    r = fit_pose_block(scene.model, scene.shape, start, E, ("root",), level=0, hold_world=("hip_l", "hip_r"))
    assert r.xor_px < E.xor(scene.model.evaluate(scene.shape, start).V, scene.model.faces).total
    torso = [S.index(s) for s in ("pelvis", "abdomen", "thorax", "head")]
    r2 = fit_pose_block(scene.model, scene.shape, start, E, ("root",), level=0, only_segments=torso)
    assert abs(r2.pose[5] - true[5]) < 0.08
    with pytest.raises(ValueError, match="hold_world needs the root block"):
        fit_pose_block(scene.model, scene.shape, start, E, ("spine",), hold_world=("hip_l",))
    r3 = fit_pose(scene.model, scene.shape, start, E, levels=[0], sweeps=1, pelvis_twist=True)
    assert r3.xor_px < r.xor_px + 50


def test_turn_heading_turns_the_root_about_the_vertical_over_held_hips(scene):
    from toolkit.body.skeleton import JOINT_NAMES, joint_rotations

    p = scene.pose(yaw=0.5)
    p[param_indices(["hip_l"])] = [0.3, 0.1, -0.2]
    p[param_indices(["root"])[3:5]] = [0.04, -0.03]
    # Hand-worked: R_root = Rz Ry Rx, so a world turn about z only adds to root_rz.
    q = turn_heading(p, 0.2, hold=())
    expected = p.copy()
    expected[5] = 0.7
    np.testing.assert_allclose(q, expected, atol=0)
    c, s = np.cos(0.2), np.sin(0.2)
    Rz = np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]])
    np.testing.assert_allclose(joint_rotations(q)[0], Rz @ joint_rotations(p)[0], atol=1e-12)
    # Whole-body turn: every joint turns about the root's vertical; heights unchanged.
    J0, J1 = scene.joints(p), scene.joints(q)
    np.testing.assert_allclose(J1[:, 2], J0[:, 2], atol=1e-9)
    np.testing.assert_allclose((J1 - J1[0])[:, :2], ((J0 - J0[0]) @ Rz.T)[:, :2], atol=1e-9)
    # With the hips held (default), the thighs keep their world orientation.
    h = turn_heading(p, -0.15)
    assert h[5] == pytest.approx(0.35)
    R0, R1 = joint_rotations(p), joint_rotations(h)
    for j in ("hip_l", "hip_r"):
        k = JOINT_NAMES.index(j)
        np.testing.assert_allclose(R1[0] @ R1[k], R0[0] @ R0[k], atol=1e-9)
    assert not np.allclose(h[param_indices(["hip_l"])], p[param_indices(["hip_l"])])
    # Zero turn is the identity; the input is not modified.
    np.testing.assert_allclose(turn_heading(p, 0.0), p, atol=1e-12)
    assert p[5] == 0.5
    with pytest.raises(ValueError, match="delta must be finite"):
        turn_heading(p, float("nan"))
    with pytest.raises(ValueError, match="not a child joint of the root"):
        turn_heading(p, 0.1, hold=("knee_l",))
    with pytest.raises((ValueError, TypeError), match="pose"):
        turn_heading(p[:10], 0.1)


def test_twist_penalty_hand_worked(scene):
    from toolkit.fit.pose import TWIST_PARAMS, twist_penalty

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

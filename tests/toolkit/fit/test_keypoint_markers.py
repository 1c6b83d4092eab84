"""Virtual markers (issue 14): marker positions, the offsets' estimate, the keypoint term with them."""

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from toolkit.body.skeleton import JOINT_NAMES, SEGMENT_JOINT, SEGMENT_NAMES, forward_kinematics
from toolkit.fit.energy import SilhouetteEnergy
from toolkit.fit.keypoint_markers import estimate_marker_offsets
from toolkit.fit.keypoint_term import KeypointTerm, marker_positions
from toolkit.fit.landmarks import KEYPOINT_JOINTS, KEYPOINT_SEGMENTS
from toolkit.fit.pose import fit_pose_block

KJ = [JOINT_NAMES.index(n) for n in KEYPOINT_JOINTS]
K = {n: i for i, n in enumerate(KEYPOINT_JOINTS)}
SEG = list(SEGMENT_JOINT)


def _offsets():
    """Hips 3 cm inward and up, ankles inward and up, the rest 1-2 cm: left-right mirror images."""
    o = np.zeros((13, 3))
    for n, v in {"hip_l": (0.03, 0.0, 0.03), "ankle_l": (0.035, 0.0, 0.037), "shoulder_l": (0.02, 0.0, -0.025),
                 "knee_l": (0.025, 0.01, -0.015), "elbow_l": (0.01, -0.01, 0.0), "wrist_l": (0.0, 0.01, 0.01)}.items():
        o[K[n]] = v
        o[K[n[:-1] + "r"]] = (-v[0], v[1], v[2])
    o[K["head"]] = (0.0, 0.01, -0.03)
    return o


def _poses(scene, n, rng):
    out = []
    for _ in range(n):
        p = scene.pose(yaw=rng.uniform(-np.pi, np.pi))
        p[6:] += rng.normal(0, 0.15, p[6:].shape)
        out.append(p)
    return out


def _kinematics(scene, poses):
    kins = [forward_kinematics(scene.model.skeleton, p) for p in poses]
    return np.array([k.positions for k in kins]), np.array([k.rotations[SEG] for k in kins])


def test_the_keypoints_hang_on_the_bones_that_end_at_their_joints():
    names = [SEGMENT_NAMES[s] for s in KEYPOINT_SEGMENTS]
    assert names == ["head", "thorax", "thorax", "upper_arm_l", "upper_arm_r", "forearm_l", "forearm_r",
                     "pelvis", "pelvis", "thigh_l", "thigh_r", "shank_l", "shank_r"]


def test_marker_positions_by_hand():
    P = np.arange(17 * 3, dtype=float).reshape(17, 3)
    Q = np.tile(np.eye(3), (16, 1, 1))
    o = np.zeros((13, 3))
    o[K["hip_l"]] = (0.1, 0.0, 0.0)
    o[K["knee_r"]] = (0.0, 0.0, 0.2)
    Q[SEGMENT_NAMES.index("pelvis")] = Rotation.from_euler("z", 90, degrees=True).as_matrix()
    Q[SEGMENT_NAMES.index("thigh_r")] = Rotation.from_euler("x", 90, degrees=True).as_matrix()
    X = marker_positions(P, Q, o)
    expected = P[KJ].copy()
    expected[K["hip_l"]] += (0.0, 0.1, 0.0)  # +X turned 90 degrees about +Z is +Y
    expected[K["knee_r"]] += (0.0, -0.2, 0.0)  # +Z turned 90 degrees about +X is -Y
    np.testing.assert_allclose(X, expected, atol=1e-12)
    np.testing.assert_array_equal(marker_positions(P, Q, np.zeros((13, 3))), P[KJ])


def test_marker_positions_refuse_wrong_shapes():
    with pytest.raises(ValueError, match="rotations"):
        marker_positions(np.zeros((17, 3)), np.zeros((17, 3, 3)), np.zeros((13, 3)))
    with pytest.raises(ValueError, match="offsets"):
        marker_positions(np.zeros((17, 3)), np.zeros((16, 3, 3)), np.zeros((17, 3)))


@pytest.mark.parametrize("symmetric", [False, True])
def test_the_estimate_recovers_the_offsets_of_posed_markers(scene, symmetric):
    rng = np.random.default_rng(0)
    truth = _offsets()
    P, Q = _kinematics(scene, _poses(scene, 12, rng))
    X = np.array([marker_positions(p, q, truth) for p, q in zip(P, Q)]) + rng.normal(0, 0.003, (12, 13, 3))
    X[3, K["hip_l"]] += (0.2, 0.1, 0.0)  # a wrong triangulation: the robust mean ignores it
    X[5, K["knee_r"]] = np.nan  # a keypoint missing in a frame
    est = estimate_marker_offsets(X, np.ones((12, 13)), P, Q, prior_frames=0.0, symmetric=symmetric)
    np.testing.assert_allclose(est.offsets, truth, atol=0.004)
    assert est.n_observations[K["knee_r"]] == (11 + 12 if symmetric else 11)  # with its mirror, knee_l
    assert np.all(est.spread_m < 0.01)


def test_the_estimate_is_rotation_invariant(scene):
    rng = np.random.default_rng(1)
    P, Q = _kinematics(scene, _poses(scene, 4, rng))
    X = np.array([marker_positions(p, q, _offsets()) for p, q in zip(P, Q)]) + rng.normal(0, 0.01, (4, 13, 3))
    R = Rotation.from_euler("zyx", [1.0, 0.3, -0.2]).as_matrix()
    a = estimate_marker_offsets(X, np.ones((4, 13)), P, Q)
    b = estimate_marker_offsets(X @ R.T, np.ones((4, 13)), P @ R.T, R @ Q)
    np.testing.assert_allclose(a.offsets, b.offsets, atol=1e-10)


def test_the_prior_shrinks_and_the_cap_bounds(scene):
    P, Q = _kinematics(scene, _poses(scene, 1, np.random.default_rng(2)))
    o = np.zeros((13, 3))
    o[K["head"]] = (0.0, 0.0, 0.04)
    o[K["hip_l"]], o[K["hip_r"]] = (0.0, 0.0, 0.3), (0.0, 0.0, 0.3)
    X = marker_positions(P[0], Q[0], o)[None]
    est = estimate_marker_offsets(X, np.ones((1, 13)), P, Q, prior_frames=1.0, max_offset_m=0.08, symmetric=False)
    np.testing.assert_allclose(est.offsets[K["head"]], (0.0, 0.0, 0.02), atol=1e-9)  # one frame against one of prior
    np.testing.assert_allclose(est.offsets[K["hip_l"]], (0.0, 0.0, 0.08), atol=1e-9)
    np.testing.assert_allclose(est.offsets[K["knee_l"]], 0.0, atol=1e-9)


def test_the_estimate_without_observations_is_zero(scene):
    P, Q = _kinematics(scene, _poses(scene, 2, np.random.default_rng(3)))
    conf = np.ones((2, 13))
    conf[:, K["wrist_l"]] = 0.1  # below min_confidence
    conf[:, K["wrist_r"]] = 0.1
    est = estimate_marker_offsets(P[:, KJ] + 0.01, conf, P, Q)
    np.testing.assert_array_equal(est.offsets[K["wrist_l"]], 0.0)
    assert est.n_observations[K["wrist_l"]] == 0 and np.isnan(est.spread_m[K["wrist_l"]])
    empty = estimate_marker_offsets(np.zeros((0, 13, 3)), np.zeros((0, 13)), np.zeros((0, 17, 3)),
                                    np.zeros((0, 16, 3, 3)))
    np.testing.assert_array_equal(empty.offsets, 0.0)


def test_the_estimate_refuses_bad_input():
    with pytest.raises(ValueError, match="positions"):
        estimate_marker_offsets(np.zeros((2, 13, 3)), np.ones((2, 13)), np.zeros((3, 17, 3)), np.zeros((2, 16, 3, 3)))
    with pytest.raises(ValueError, match="max_offset_m"):
        estimate_marker_offsets(np.zeros((1, 13, 3)), np.ones((1, 13)), np.zeros((1, 17, 3)), np.zeros((1, 16, 3, 3)),
                                max_offset_m=0.0)


def _marker_term(scene, pose, offsets):
    body = scene.model.evaluate(scene.shape, pose)
    X = marker_positions(body.joints, body.segment_transforms[:, :3, :3], offsets)
    uv = np.stack([c.project(X) for c in scene.cameras])
    return KeypointTerm(scene.cameras, uv, np.ones(uv.shape[:2]), offsets=offsets), body


def test_the_term_with_offsets_is_zero_at_the_markers_and_needs_the_rotations(scene):
    p = scene.pose()
    term, body = _marker_term(scene, p, _offsets())
    R = body.segment_transforms[:, :3, :3]
    assert term.of_positions(body.joints, rotations=R) == pytest.approx(0.0, abs=1e-12)
    plain = KeypointTerm(scene.cameras, term.uv, np.ones(term.uv.shape[:2]))
    assert plain.of_positions(body.joints) > 0.1  # the joints are centimetres from the markers
    with pytest.raises(ValueError, match="rotations are required"):
        term.of_positions(body.joints)
    zero = KeypointTerm(scene.cameras, term.uv, np.ones(term.uv.shape[:2]), offsets=np.zeros((13, 3)))
    assert zero.offsets is None and zero.of_positions(body.joints) == plain.of_positions(body.joints)
    with pytest.raises(ValueError, match="offsets"):
        KeypointTerm(scene.cameras, term.uv, np.ones(term.uv.shape[:2]), offsets=np.zeros((13, 2)))


def test_the_pose_fit_with_offsets_lands_on_the_pose_not_on_the_joints(scene):
    truth = scene.pose()
    term, _ = _marker_term(scene, truth, _offsets())
    e = SilhouetteEnergy(scene.masks(truth), scene.cameras, levels=2, keypoints=term, keypoint_weight=1.0)
    start = truth.copy()
    start[0] += 0.05
    r = fit_pose_block(scene.model, scene.shape, start, e, ("root",), level=1, max_evals=60)
    assert abs(r.pose[0] - truth[0]) < 0.02
    assert r.objective == pytest.approx(r.xor_px + r.keypoint_px)

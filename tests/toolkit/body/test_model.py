"""Tests of toolkit/body/model.py: shaping, posing, partial evaluation, body.json, PLY."""

from __future__ import annotations

import json

import numpy as np
import open3d as o3d
import pytest

from toolkit.body.ffd import ffd_deform
from toolkit.body.model import BODY_FORMAT, BodyModel, BodyShape, PosedBody, read_body_json, write_body_json, write_posed_ply
from toolkit.body.skeleton import JOINT_NAMES, N_PARAMS, PARAM_BOUNDS, PARAM_NAMES, SEGMENT_JOINT, SEGMENT_NAMES
from toolkit.mesh import read_mesh, read_vertex_labels

FORMATS_JOINTS = ["head", "shoulder_l", "shoulder_r", "elbow_l", "elbow_r", "wrist_l", "wrist_r",
                  "hip_l", "hip_r", "knee_l", "knee_r", "ankle_l", "ankle_r"]  # fmt: skip


@pytest.fixture(scope="module")
def model():
    return BodyModel(12)


@pytest.fixture
def ident(model):
    return BodyShape.identity(model)


def skeleton_pose(model):
    p = np.zeros(N_PARAMS)
    p[:3] = model.skeleton.joints[0]
    return p


def set_(pose, **values):
    p = np.array(pose, dtype=float)
    for k, v in values.items():
        p[PARAM_NAMES.index(k)] = v
    return p


def random_shape(model, seed=0, displacements=True):
    rng = np.random.default_rng(seed)
    return BodyShape(
        bone_scales=rng.uniform(0.8, 1.2, 16),
        ffd=rng.uniform(0.7, 1.3, (16, 4, 4)),
        displacements=rng.uniform(-0.005, 0.005, model.n_vertices) if displacements else None,
    )


def random_pose(seed=0):
    rng = np.random.default_rng(seed)
    p = rng.uniform(PARAM_BOUNDS[:, 0], PARAM_BOUNDS[:, 1])
    p[:3] = rng.uniform(-1, 1, 3)
    return p


def seg_rows(model, name):
    return model.vertex_segment == SEGMENT_NAMES.index(name)


def test_model_attributes(model):
    assert model.n_vertices == len(model.rest_vertices) == len(model.vertex_segment)
    assert model.faces.shape[1] == 3 and model.faces.max() == model.n_vertices - 1
    assert model.param_names == PARAM_NAMES and model.joint_names == JOINT_NAMES and model.segment_names == SEGMENT_NAMES
    assert "BodyModel(resolution=12" in repr(model)
    np.testing.assert_allclose(np.linalg.norm(model.rest_normals, axis=1), 1.0, atol=1e-12)


def test_identity_at_skeleton_pose_is_the_template(model, ident):
    posed = model.evaluate(ident, skeleton_pose(model))
    np.testing.assert_allclose(posed.V, model.rest_vertices, atol=1e-15)
    np.testing.assert_array_equal(posed.F, model.faces)
    np.testing.assert_allclose(posed.joints, model.skeleton.joints, atol=1e-15)


def test_identity_ffd_changes_nothing(model):
    # With all-ones control values the result equals pure scaling + rigid motion.
    rng = np.random.default_rng(4)
    scales = rng.uniform(0.8, 1.2, 16)
    pose = random_pose(4)
    posed = model.evaluate(BodyShape(scales, np.ones((16, 4, 4))), pose)
    for s in range(16):
        rows = model.vertex_segment == s
        X = model.rest_vertices[rows] - model.skeleton.joints[SEGMENT_JOINT[s]]
        T = posed.segment_transforms[s]
        np.testing.assert_allclose(posed.V[rows], (X * scales[s]) @ T[:3, :3].T + T[:3, 3], rtol=0, atol=1e-15)
    # and something other than ones does change the body (the test above can fail)
    ffd = np.ones((16, 4, 4))
    ffd[2, 0, 1] = 1.2
    assert not np.array_equal(model.evaluate(BodyShape(scales, ffd), pose).V, posed.V)


def test_model_ffd_matches_reference_ffd(model):
    shape = random_shape(model, displacements=False)
    s = SEGMENT_NAMES.index("thigh_r")
    rows = model.vertex_segment == s
    X = model.rest_vertices[rows] - model.skeleton.joints[SEGMENT_JOINT[s]]
    u, f, left = model.template.frames[s]
    ref = ffd_deform(X, shape.ffd[s], axis=u, front=f, left=left, t_range=tuple(model.template.t_ranges[s]))
    np.testing.assert_allclose(model.deformed_offsets(shape, "thigh_r"), shape.bone_scales[s] * ref, atol=1e-15)


def test_sagittal_curve_moves_thorax_only_in_sagittal_plane(model, ident):
    pose = skeleton_pose(model)
    ffd = np.ones((16, 4, 4))
    t = SEGMENT_NAMES.index("thorax")
    ffd[t, 0] = [1.3, 1.1, 0.9, 1.4]  # sagittal front
    ffd[t, 1] = [0.8, 1.2, 1.2, 0.7]  # sagittal back
    D = model.evaluate(BodyShape(np.ones(16), ffd), pose).V - model.evaluate(ident, pose).V
    rows = seg_rows(model, "thorax")
    assert np.all(D[~rows] == 0.0)  # other segments untouched
    front = model.template.frames[t, 1]
    np.testing.assert_allclose(np.cross(D[rows], front), 0.0, atol=1e-15)  # moves along e_front only
    assert np.abs(D[rows]).max() > 0.005


def test_frontal_curve_in_posed_body_moves_along_posed_left(model, ident):
    pose = random_pose(2)
    ffd = np.ones((16, 4, 4))
    s = SEGMENT_NAMES.index("upper_arm_l")
    ffd[s, 2] = 1.5  # frontal left: a constant curve
    posed = model.evaluate(BodyShape(np.ones(16), ffd), pose)
    D = posed.V - model.evaluate(ident, pose).V
    rows = seg_rows(model, "upper_arm_l")
    left_world = posed.segment_transforms[s, :3, :3] @ model.template.frames[s, 2]
    np.testing.assert_allclose(np.cross(D[rows], left_world), 0.0, atol=1e-14)
    assert np.all(D[~rows] == 0.0)


def test_bone_scale_scales_length_and_geometry(model, ident):
    pose = skeleton_pose(model)
    scales = np.ones(16)
    s = SEGMENT_NAMES.index("forearm_r")
    scales[s] = 1.25
    shape = BodyShape(scales, np.ones((16, 4, 4)))
    J = model.joint_positions(shape, pose)
    J0 = model.joint_positions(ident, pose)
    assert np.linalg.norm(J["wrist_r"] - J["elbow_r"]) == pytest.approx(1.25 * np.linalg.norm(J0["wrist_r"] - J0["elbow_r"]), rel=1e-14)
    V = model.evaluate(shape, pose).V
    rows = seg_rows(model, "forearm_r")
    np.testing.assert_allclose(V[rows] - J["elbow_r"], 1.25 * (model.rest_vertices[rows] - J0["elbow_r"]), atol=1e-15)
    hand = seg_rows(model, "hand_r")  # carried rigidly by the moved wrist
    np.testing.assert_allclose(V[hand] - J["wrist_r"], model.rest_vertices[hand] - J0["wrist_r"], atol=1e-15)


def test_shoulder_rotation_moves_hand_rigidly(model, ident):
    pose = set_(skeleton_pose(model), shoulder_r_rx=np.pi / 2)
    posed = model.evaluate(ident, pose)
    J0 = model.joint_positions(ident, skeleton_pose(model))
    np.testing.assert_allclose(posed.joints[JOINT_NAMES.index("wrist_r")], J0["shoulder_r"] + [0, 0.56, 0], atol=1e-12)
    # The rotation about the arm frame's x axis: A Rx(90) A^T with A = Ry(-45 deg); the hand
    # turns rigidly with it about the shoulder.
    c = np.sqrt(0.5)
    A = np.array([[c, 0, -c], [0, 1, 0], [c, 0, c]])
    Rx = np.array([[1.0, 0, 0], [0, 0, -1], [0, 1, 0]])
    hand = seg_rows(model, "hand_r")
    r = model.rest_vertices[hand] - J0["shoulder_r"]
    np.testing.assert_allclose(posed.V[hand] - J0["shoulder_r"], r @ (A @ Rx @ A.T).T, atol=1e-12)


def test_segment_transforms_are_rigid_and_match_joints(model):
    posed = model.evaluate(random_shape(model), random_pose(5))
    T = posed.segment_transforms
    assert T.shape == (16, 4, 4)
    np.testing.assert_allclose(T[:, :3, :3] @ T[:, :3, :3].transpose(0, 2, 1), np.broadcast_to(np.eye(3), (16, 3, 3)), atol=1e-12)
    np.testing.assert_array_equal(T[:, 3], np.broadcast_to([0, 0, 0, 1.0], (16, 4)))
    np.testing.assert_array_equal(T[:, :3, 3], posed.joints[list(SEGMENT_JOINT)])


def signed_volume(V, F):
    T = V[F]
    return np.einsum("ij,ij->i", T[:, 0], np.cross(T[:, 1], T[:, 2])).sum() / 6.0


def test_posed_segments_stay_closed_and_outward(model):
    shape = random_shape(model, seed=3)
    posed = model.evaluate(shape, random_pose(3))
    for s, name in enumerate(SEGMENT_NAMES):
        part = model.evaluate(shape, random_pose(3), segments=[name])
        m = o3d.geometry.TriangleMesh(o3d.utility.Vector3dVector(part.V), o3d.utility.Vector3iVector(part.F.astype(np.int32)))
        assert m.is_watertight() and m.is_edge_manifold() and m.is_vertex_manifold(), name
        assert signed_volume(part.V, part.F) > 0, name
    assert posed.V.shape == (model.n_vertices, 3)


def test_displacements_along_template_normals(model, ident):
    d = np.random.default_rng(0).uniform(-0.01, 0.01, model.n_vertices)
    shape = BodyShape(np.ones(16), np.ones((16, 4, 4)), d)
    pose = skeleton_pose(model)
    np.testing.assert_allclose(model.evaluate(shape, pose).V - model.rest_vertices, d[:, None] * model.rest_normals, atol=1e-15)
    pose = random_pose(1)
    posed = model.evaluate(shape, pose)
    D = posed.V - model.evaluate(ident, pose).V
    for s in range(16):
        rows = model.vertex_segment == s
        Q = posed.segment_transforms[s, :3, :3]
        np.testing.assert_allclose(D[rows], d[rows, None] * model.rest_normals[rows] @ Q.T, atol=1e-15)


def test_partial_evaluation_equals_full(model):
    shape, pose = random_shape(model, seed=7), random_pose(7)
    full = model.evaluate(shape, pose)
    names = ["thigh_r", "pelvis", "hand_l"]
    part = model.evaluate(shape, pose, segments=names)
    idx = model.vertex_indices(names)
    assert np.all(np.diff(idx) > 0)  # segment order
    np.testing.assert_array_equal(part.V, full.V[idx])
    np.testing.assert_array_equal(part.joints, full.joints)
    sub = np.isin(model.vertex_segment[full.F[:, 0]], model.segment_indices(names))
    np.testing.assert_array_equal(part.V[part.F], full.V[full.F[sub]])
    single = model.evaluate(shape, pose, segments=[SEGMENT_NAMES.index("head")])
    np.testing.assert_array_equal(single.V, full.V[seg_rows(model, "head")])
    empty = model.evaluate(shape, pose, segments=[])
    assert empty.V.shape == (0, 3) and empty.F.shape == (0, 3)


def test_joint_positions_by_name(model):
    shape, pose = random_shape(model), random_pose(8)
    J = model.joint_positions(shape, pose)
    assert list(J) == list(JOINT_NAMES) and set(FORMATS_JOINTS) <= set(J)
    posed = model.evaluate(shape, pose)
    for i, n in enumerate(JOINT_NAMES):
        np.testing.assert_array_equal(J[n], posed.joints[i])
    np.testing.assert_array_equal(J["root"], pose[:3])  # root translation = root joint position


@pytest.mark.parametrize("seed", [None, 1, 2])
def test_rest_pose_stands_on_the_floor_at_origin(model, seed):
    shape = BodyShape.identity(model) if seed is None else random_shape(model, seed=seed)
    pose = model.rest_pose(shape)
    assert pose[0] == 0 and pose[1] == 0 and np.all(pose[3:] == 0)
    V = model.evaluate(shape, pose).V
    assert V[:, 2].min() == pytest.approx(0.0, abs=1e-12)
    feet = np.isin(model.vertex_segment, [SEGMENT_NAMES.index("foot_l"), SEGMENT_NAMES.index("foot_r")])
    assert V[feet, 2].min() == V[:, 2].min()
    ident_height = model.evaluate(BodyShape.identity(model), model.rest_pose(BodyShape.identity(model))).V[:, 2].max()
    assert ident_height == pytest.approx(1.75, abs=0.02)


# -- bad input ---------------------------------------------------------------------------------------
@pytest.mark.parametrize(
    "kw, err, match",
    [(dict(bone_scales=np.ones(15)), ValueError, r"shape.bone_scales must have shape \(16,\)"),
     (dict(bone_scales=-np.ones(16)), ValueError, "shape.bone_scales must be > 0"),
     (dict(ffd=np.ones((16, 4, 3))), ValueError, r"shape.ffd must have shape \(16, 4, 4\)"),
     (dict(ffd=np.full((16, 4, 4), np.nan)), ValueError, "shape.ffd must be finite"),
     (dict(displacements=np.zeros(5)), ValueError, r"shape.displacements must have shape"),
     (dict(bone_scales="big"), TypeError, "shape.bone_scales must be a numeric array")],
)  # fmt: skip
def test_bad_shape_rejected(model, ident, kw, err, match):
    with pytest.raises(err, match=match):
        model.evaluate(ident._replace(**kw), skeleton_pose(model))


def test_bad_pose_and_segments_rejected(model, ident):
    with pytest.raises(ValueError, match=r"pose must have shape \(35,\), got \(34,\)"):
        model.evaluate(ident, np.zeros(34))
    with pytest.raises(ValueError, match="pose must be finite"):
        model.evaluate(ident, np.full(35, np.nan))
    with pytest.raises(TypeError, match="shape must be a BodyShape"):
        model.evaluate((np.ones(16), np.ones((16, 4, 4))), np.zeros(35))
    with pytest.raises(ValueError, match="unknown segment 'tail'"):
        model.evaluate(ident, np.zeros(35), segments=["tail"])
    with pytest.raises(ValueError, match="segments must be <= 15"):
        model.evaluate(ident, np.zeros(35), segments=[16])
    with pytest.raises(ValueError, match="resolution must be >= 8"):
        BodyModel(2)


# -- files ------------------------------------------------------------------------------------------
def test_body_json_round_trip_bit_for_bit(tmp_path, model):
    shape = random_shape(model, seed=11)
    path = tmp_path / "body.json"
    write_body_json(path, model, shape)
    doc = json.loads(path.read_text())
    assert doc["format"] == BODY_FORMAT and doc["resolution"] == 12 and len(doc["bone_scales"]) == 16
    m2, s2 = read_body_json(path)
    assert m2.resolution == model.resolution and m2.n_vertices == model.n_vertices
    for a, b in zip(s2, shape):
        np.testing.assert_array_equal(a, b)
    pose = random_pose(11)
    np.testing.assert_array_equal(m2.evaluate(s2, pose).V, model.evaluate(shape, pose).V)


def test_body_json_custom_skeleton_and_missing_skeleton(tmp_path):
    from toolkit.body.skeleton import SEGMENT_JOINT, SEGMENT_NAMES, Skeleton

    sk = Skeleton.default()
    joints = sk.joints.copy()
    joints[:, 2] *= 1.1  # a taller rest skeleton
    ends = sk.end_points.copy()
    ends[:, 2] *= 1.1
    m = BodyModel(8, skeleton=Skeleton(joints=joints, frames=sk.frames, end_points=ends))
    shape = BodyShape.identity(m)
    write_body_json(tmp_path / "b.json", m, shape)
    m2, _ = read_body_json(tmp_path / "b.json")
    np.testing.assert_array_equal(m2.skeleton.joints, joints)
    np.testing.assert_array_equal(m2.rest_vertices, m.rest_vertices)
    # The taller skeleton's legs are meshed along its own (longer) thighs and shanks.
    for seg in ("thigh_l", "shank_r"):
        s = SEGMENT_NAMES.index(seg)
        V = m.rest_vertices[m.vertex_segment == s]
        along = (V - joints[SEGMENT_JOINT[s]]) @ (m.skeleton.bone_vectors[s] / m.skeleton.bone_lengths[s])
        V0 = BodyModel(8).rest_vertices[BodyModel(8).vertex_segment == s]
        along0 = (V0 - sk.joints[SEGMENT_JOINT[s]]) @ (sk.bone_vectors[s] / sk.bone_lengths[s])
        np.testing.assert_allclose(np.ptp(along) / np.ptp(along0), 1.1, rtol=1e-3)
    m0 = BodyModel(8)
    write_body_json(tmp_path / "d.json", m0, BodyShape.identity(m0))
    doc = json.loads((tmp_path / "d.json").read_text())
    del doc["skeleton"]  # absent: the default skeleton
    (tmp_path / "c.json").write_text(json.dumps(doc))
    m3, _ = read_body_json(tmp_path / "c.json")
    np.testing.assert_array_equal(m3.skeleton.joints, sk.joints)
    np.testing.assert_array_equal(m3.rest_vertices, m0.rest_vertices)


def test_body_json_without_displacements(tmp_path, model, ident):
    write_body_json(tmp_path / "b.json", model, ident)
    m2, s2 = read_body_json(tmp_path / "b.json")
    assert s2.displacements is None
    np.testing.assert_array_equal(m2.rest_vertices, model.rest_vertices)


@pytest.mark.parametrize(
    "edit, match",
    [(lambda d: d.update(format="studiocap-body/2"), "body format version 'studiocap-body/2' is not supported"),
     (lambda d: d.update(format="other/1"), "format is 'other/1', not a studiocap-body"),
     (lambda d: d.pop("bone_scales"), "missing key 'bone_scales'"),
     (lambda d: d.update(ffd=[[1.0]]), r"shape.ffd must have shape"),
     (lambda d: d.update(n_vertices=3), "n_vertices 3 does not match"),
     (lambda d: d.update(resolution=3), "resolution must be >= 8"),
     (lambda d: d.update(skeleton="tall"), "skeleton must be an object"),
     (lambda d: d["skeleton"].update(joints=[[0.0, 0.0, 0.0]]), r"joints must have shape \(17, 3\)")],
)  # fmt: skip
def test_load_body_json_errors(tmp_path, model, ident, edit, match):
    path = tmp_path / "body.json"
    write_body_json(path, model, ident)
    doc = json.loads(path.read_text())
    edit(doc)
    path.write_text(json.dumps(doc))
    with pytest.raises(ValueError, match=match) as info:
        read_body_json(path)
    assert str(path) in str(info.value)


def test_load_body_json_missing_or_garbage(tmp_path):
    with pytest.raises(ValueError, match="no such body file"):
        read_body_json(tmp_path / "nope.json")
    (tmp_path / "g.json").write_text("{not json")
    with pytest.raises(ValueError, match="g.json: not valid JSON"):
        read_body_json(tmp_path / "g.json")


def test_write_posed_ply_with_segment_labels(tmp_path, model):
    posed = model.evaluate(random_shape(model), random_pose(9))
    path = tmp_path / "posed.ply"
    write_posed_ply(path, posed, model)
    mesh = read_mesh(path)
    np.testing.assert_array_equal(mesh.V, posed.V)
    np.testing.assert_array_equal(mesh.F, posed.F)
    np.testing.assert_array_equal(read_vertex_labels(path, name="segment"), model.vertex_segment)
    part = model.evaluate(BodyShape.identity(model), random_pose(9), segments=["head"])
    with pytest.raises(ValueError, match="partial evaluation"):
        write_posed_ply(tmp_path / "p.ply", part, model)
    with pytest.raises(TypeError, match="posed must be a PosedBody"):
        write_posed_ply(tmp_path / "p.ply", (posed.V, posed.F), model)
    assert isinstance(posed, PosedBody)


# -- shape parameters by name ---------------------------------------------------------------------
def test_shape_names():
    from toolkit.body.model import BONE_SCALE_NAMES, FFD_NAMES

    assert len(BONE_SCALE_NAMES) == 16 and len(FFD_NAMES) == 256 and len(set(FFD_NAMES)) == 256
    assert FFD_NAMES[0] == "ffd_pelvis_sagittal_front_0"
    # ffd.ravel() order: [segment, curve, control]
    assert FFD_NAMES[2 * 16 + 3 * 4 + 1] == "ffd_thorax_frontal_right_1"


def test_shape_dict_round_trip(model):
    from toolkit.body.model import shape_from_dict, shape_to_dict

    shape = random_shape(model, seed=5)
    d = shape_to_dict(shape)
    back = shape_from_dict(d, default=shape)
    np.testing.assert_array_equal(back.bone_scales, shape.bone_scales)
    np.testing.assert_array_equal(back.ffd, shape.ffd)
    np.testing.assert_array_equal(back.displacements, shape.displacements)
    one = shape_from_dict({"scale_thigh_l": 1.1, "ffd_head_frontal_left_2": 0.9})
    assert one.bone_scales[SEGMENT_NAMES.index("thigh_l")] == 1.1 and np.sum(one.bone_scales != 1) == 1
    assert one.ffd[3, 2, 2] == 0.9 and np.sum(one.ffd != 1) == 1 and one.displacements is None
    with pytest.raises(ValueError, match="unknown shape parameter name.*scale_tail"):
        shape_from_dict({"scale_tail": 1.0})
    with pytest.raises(ValueError, match="must be > 0.*thigh_l"):
        shape_from_dict({"scale_thigh_l": -1.0})
    with pytest.raises(ValueError, match="values must be finite"):
        shape_from_dict({"ffd_head_frontal_left_2": np.nan})
    with pytest.raises(TypeError, match="shape must be a BodyShape"):
        shape_to_dict({})


def test_model_ffd_basis_precomputed(model):
    from toolkit.body.ffd import bspline_basis

    assert model.ffd_basis.shape == (model.n_vertices, 4)
    np.testing.assert_allclose(model.ffd_basis.sum(axis=1), 1.0, atol=1e-14)
    np.testing.assert_array_equal(model.ffd_basis, bspline_basis(model.ffd_t))
    for s in range(16):  # every segment spans the whole curve
        t = model.ffd_t[model.vertex_segment == s]
        assert t.min() == pytest.approx(0.0, abs=1e-12) and t.max() == pytest.approx(1.0, abs=1e-12)
    # a constant front curve c scales the sagittal-front offsets by exactly c: check via the basis
    ffd = np.ones((16, 4, 4))
    ffd[0, 0] = [1.0, 2.0, 2.0, 1.0]
    pose = skeleton_pose(model)
    D = model.evaluate(BodyShape(np.ones(16), ffd), pose).V - model.rest_vertices
    rows = model.vertex_segment == 0
    front = model.template.frames[0, 1]
    X = model.rest_vertices[rows] - model.skeleton.joints[0]
    s = np.maximum(X @ front, 0)
    c = model.ffd_basis[rows] @ ffd[0, 0]
    np.testing.assert_allclose(D[rows], ((c - 1) * s)[:, None] * front, atol=1e-15)


def test_segment_indices_forms(model):
    np.testing.assert_array_equal(model.segment_indices("head"), [3])
    np.testing.assert_array_equal(model.segment_indices(["foot_r", 0, "foot_r", "pelvis"]), [0, 15])  # sorted, unique
    idx = model.vertex_indices(["head"])
    np.testing.assert_array_equal(idx, np.flatnonzero(model.vertex_segment == 3))
    with pytest.raises(TypeError, match="segments must be an integer"):
        model.segment_indices([1.5])


def test_poses_json_round_trip_and_shape_checks(tmp_path):
    import json

    from toolkit.body.model import read_poses_json, write_poses_json

    p = tmp_path / "p.json"
    with pytest.raises(ValueError, match=r"poses must have shape \(k, 35\)"):
        write_poses_json(p, np.zeros((2, 3)), np.zeros((2, 17, 3)))
    with pytest.raises(ValueError, match=r"joints must have shape \(2, 17, 3\)"):
        write_poses_json(p, np.zeros((2, 35)), np.zeros((2, 16, 3)))
    with pytest.raises(ValueError, match="frames must have 1 entries"):
        write_poses_json(p, np.ones((1, 35)), np.zeros((1, 17, 3)), frames=[1, 2])
    write_poses_json(p, np.ones((1, 35)), np.zeros((1, 17, 3)), frames=[7])
    doc = read_poses_json(p)
    assert doc["frames"] == [{"frame": 7, "values": [1.0] * 35, "positions": [[0.0, 0.0, 0.0]] * 17}]
    assert len(doc["params"]) == 35 and "head" in doc["joints"]
    assert not list(tmp_path.glob("*.tmp*"))
    p.write_text(json.dumps({"format": "studiocap-poses/2"}))
    with pytest.raises(ValueError, match="this studiocap reads studiocap-poses/1"):
        read_poses_json(p)

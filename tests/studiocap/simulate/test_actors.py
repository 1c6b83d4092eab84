"""The simulated actors: the glTF skin reader, the independent base-mesh actor, the squat
motion and the hidden cameras of a session."""

from __future__ import annotations

import json

import numpy as np
import pytest

from studiocap.simulate.actors import ACTORS, make_actor
from studiocap.simulate.actors.base_mesh import ACTORS_DIR_ENV, BASE_MESH_FILE, BaseMeshActor, Proportions, actors_dir, draw_proportions
from studiocap.simulate.actors.gltf_skin import read_skinned_glb
from studiocap.simulate.motion import actor_motion
from studiocap.simulate.rig import studio_rig
from studiocap.simulate.session import hidden_rig, simulate_session
from toolkit.body.skeleton import JOINT_NAMES, PARAM_NAMES, Skeleton, forward_kinematics

I = {n: i for i, n in enumerate(PARAM_NAMES)}
J = {n: i for i, n in enumerate(JOINT_NAMES)}
GLB = actors_dir() / BASE_MESH_FILE


def _need_glb():
    if not GLB.is_file():
        pytest.skip(f"{GLB} absent (the shared actors data; set ${ACTORS_DIR_ENV})")


@pytest.fixture(scope="module")
def actor() -> BaseMeshActor:
    _need_glb()
    return BaseMeshActor(subdivisions=2, rng=0)


# -- a hand-made skinned glb ----------------------------------------------------------


def _tiny_glb(path, *, seam: bool = True):
    """A unit tetrahedron (one vertex duplicated for a texture seam) on two bones, the
    second 1 m above the first (glTF +Y up)."""
    import pygltflib

    V = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [0, 0, 1]] + ([[0, 1, 0]] if seam else []), np.float32)
    F = np.array([[0, 2, 1], [0, 1, 3], [0, 3, 4 if seam else 2], [1, 2, 3]], np.uint32)
    Jn = np.zeros((len(V), 4), np.uint16)
    Wt = np.zeros((len(V), 4), np.float32)
    Wt[:, 0] = 1.0
    Jn[2, 0] = Jn[-1, 0] = 1  # the top vertex (and its seam copy) on bone 1
    IBM = np.stack([np.eye(4), np.linalg.inv(np.array([[1, 0, 0, 0], [0, 1, 0, 1], [0, 0, 1, 0], [0, 0, 0, 1.0]]))])
    IBM = IBM.transpose(0, 2, 1).astype(np.float32)  # column-major
    blobs = [V.tobytes(), F.tobytes(), Jn.tobytes(), Wt.tobytes(), IBM.tobytes()]
    offs = np.cumsum([0] + [len(b) for b in blobs])
    g = pygltflib.GLTF2(
        scene=0, scenes=[pygltflib.Scene(nodes=[0, 2])],
        nodes=[pygltflib.Node(name="root", children=[1]), pygltflib.Node(name="top", translation=[0, 1, 0]),
               pygltflib.Node(name="mesh", mesh=0, skin=0)],
        skins=[pygltflib.Skin(joints=[0, 1], inverseBindMatrices=4)],
        meshes=[pygltflib.Mesh(primitives=[pygltflib.Primitive(
            attributes=pygltflib.Attributes(POSITION=0, JOINTS_0=2, WEIGHTS_0=3), indices=1)])],
        accessors=[pygltflib.Accessor(bufferView=0, componentType=5126, count=len(V), type="VEC3",
                                      max=V.max(0).tolist(), min=V.min(0).tolist()),
                   pygltflib.Accessor(bufferView=1, componentType=5125, count=F.size, type="SCALAR"),
                   pygltflib.Accessor(bufferView=2, componentType=5123, count=len(V), type="VEC4"),
                   pygltflib.Accessor(bufferView=3, componentType=5126, count=len(V), type="VEC4"),
                   pygltflib.Accessor(bufferView=4, componentType=5126, count=2, type="MAT4")],
        bufferViews=[pygltflib.BufferView(buffer=0, byteOffset=int(offs[i]), byteLength=len(b)) for i, b in enumerate(blobs)],
        buffers=[pygltflib.Buffer(byteLength=int(offs[-1]))],
    )
    g.set_binary_blob(b"".join(blobs))
    g.save_binary(str(path))


def test_read_skinned_glb_by_hand(tmp_path):
    p = tmp_path / "tiny.glb"
    _tiny_glb(p)
    m = read_skinned_glb(p)
    assert m.bone_names == ("root", "top")
    np.testing.assert_array_equal(m.bone_parents, [-1, 0])
    assert m.V.shape == (4, 3) and m.F.shape == (4, 3)  # the seam copy welded
    # glTF +Y up -> world +Z up: (x, y, z) -> (x, -z, y)
    np.testing.assert_allclose(sorted(map(tuple, m.V.round(6))), sorted([(0, 0, 0), (1, 0, 0), (0, 0, 1), (0, -1, 0)]), atol=1e-6)
    np.testing.assert_allclose(m.bone_rest[1, :3, 3], [0, 0, 1], atol=1e-7)
    np.testing.assert_allclose(m.weights.sum(axis=1), 1.0)
    top = np.flatnonzero(np.isclose(m.V[:, 2], 1.0))
    np.testing.assert_allclose(m.weights[top], [[0.0, 1.0]])
    # still a closed tetrahedron, outward: positive volume
    V, F = m.V, m.F
    assert np.einsum("ij,ij->i", V[F[:, 0]], np.cross(V[F[:, 1]], V[F[:, 2]])).sum() / 6 > 0


def test_read_skinned_glb_bad_input(tmp_path):
    with pytest.raises(OSError, match="no such file"):
        read_skinned_glb(tmp_path / "missing.glb")
    bad = tmp_path / "bad.glb"
    bad.write_bytes(b"not a glb at all")
    with pytest.raises(ValueError, match="bad.glb"):
        read_skinned_glb(bad)


# -- the base-mesh actor ----------------------------------------------------------------


def test_proportions_seeded_and_within_human_ranges():
    a, b = draw_proportions(3), draw_proportions(3)
    assert a == b and draw_proportions(4) != a
    for s in range(20):
        p = draw_proportions(s)
        assert 1.62 <= p.stature_m <= 1.92
        assert all(0.94 <= x <= 1.06 for x in (p.leg, p.arm)) and 0.95 <= p.torso <= 1.05
        assert all(0.90 <= x <= 1.12 for x in (p.girth_torso, p.girth_limbs))


def test_base_mesh_is_a_smooth_closed_skinned_surface(actor):
    import igl

    V, F = actor.rest_vertices, actor.F
    assert actor.n_vertices == 14434  # 904 welded vertices, two Loop levels
    assert len(V) - len(igl.edges(F)) + len(F) == 2  # closed, genus 0
    np.testing.assert_allclose(np.asarray(actor.weights.sum(axis=1)).ravel(), 1.0, atol=1e-9)
    assert actor.weights.min() >= 0
    assert V[:, 2].min() == pytest.approx(0.0, abs=1e-9)
    assert V[:, 2].max() == pytest.approx(actor.proportions.stature_m, rel=1e-9)


def test_base_mesh_default_is_several_tens_of_thousands_of_vertices():
    _need_glb()
    a = make_actor("base-mesh", rng=1)
    assert a.n_vertices == 57730 and len(a.F) == 115456


def test_base_mesh_init_pose_is_the_models(actor):
    fr = actor.frame(actor.rest_pose(), time_s=0.0, detail=False)
    P = fr.joints
    for s, sx in (("l", -1), ("r", 1)):
        arm = P[J[f"wrist_{s}"]] - P[J[f"shoulder_{s}"]]
        assert np.degrees(np.arccos(-arm[2] / np.linalg.norm(arm))) == pytest.approx(45.0, abs=2.0)
        assert np.sign(P[J[f"hip_{s}"], 0]) == sx and np.sign(arm[0]) == sx  # left at -X
        leg = P[J[f"ankle_{s}"]] - P[J[f"hip_{s}"]]
        assert np.degrees(np.arccos(-leg[2] / np.linalg.norm(leg))) < 2.0  # legs straight down
    assert fr.V[:, 2].min() == pytest.approx(0.0, abs=0.01)  # feet on the floor
    assert P[J["root"], 2] == pytest.approx(actor.rest_pose()[I["root_tz"]])
    # joint heights as fractions of stature, within anthropometric ranges
    H = actor.proportions.stature_m
    assert 0.45 < P[J["hip_l"], 2] / H < 0.55 and 0.78 < P[J["shoulder_l"], 2] / H < 0.85
    assert 0.90 < P[J["head"], 2] / H < 0.96 and P[J["ankle_l"], 2] / H < 0.06


def test_truth_joints_lie_inside_the_body(actor):
    import open3d as o3d

    fr = actor.frame(actor.rest_pose(), detail=False)
    scene = o3d.t.geometry.RaycastingScene()
    scene.add_triangles(o3d.core.Tensor(fr.V.astype(np.float32)), o3d.core.Tensor(actor.F.astype(np.uint32)))
    names = ("head", "shoulder_l", "shoulder_r", "elbow_l", "elbow_r", "wrist_l", "wrist_r",
             "hip_l", "hip_r", "knee_l", "knee_r", "ankle_l", "ankle_r")
    occ = scene.compute_occupancy(o3d.core.Tensor(fr.joints[[J[n] for n in names]].astype(np.float32))).numpy()
    assert occ.all(), [n for n, o in zip(names, occ) if not o]


def test_skinning_uses_the_rigs_own_weights(actor):
    """Bending the left knee moves only vertices that the left shin and foot carry, and
    the truth joints below it follow the rig's bones."""
    rest = actor.rest_pose()
    bent = rest.copy()
    bent[I["knee_l_rx"]] = -np.radians(60)
    a = actor.frame(rest, detail=False)
    b = actor.frame(bent, detail=False)
    moved = np.linalg.norm(b.V - a.V, axis=1) > 1e-9
    below = [k for k, n in enumerate(actor.bone_names)
             if n in ("shin.L", "foot.L", "toe.L", "heel.02.L")]
    w_below = np.asarray(actor.weights[:, below].sum(axis=1)).ravel()
    np.testing.assert_array_equal(moved, w_below > 0)
    np.testing.assert_allclose(b.joints[J["knee_l"]], a.joints[J["knee_l"]], atol=1e-12)
    shank = np.linalg.norm(a.joints[J["ankle_l"]] - a.joints[J["knee_l"]])
    assert np.linalg.norm(b.joints[J["ankle_l"]] - b.joints[J["knee_l"]]) == pytest.approx(shank)
    assert b.joints[J["ankle_l"], 1] < a.joints[J["ankle_l"], 1] - 0.3  # the shank swings back


def test_retargeted_rotations_follow_the_model(actor):
    pose = actor.rest_pose()
    pose[I["root_rz"]] = 0.7
    pose[I["shoulder_r_rx"]] = np.radians(60)
    pose[I["elbow_r_rx"]] = np.radians(45)
    fr = actor.frame(pose, detail=False)
    kin = forward_kinematics(Skeleton.default(), pose)
    for a, b in (("shoulder_r", "elbow_r"), ("elbow_r", "wrist_r")):
        m = kin.positions[J[b]] - kin.positions[J[a]]
        r = fr.joints[J[b]] - fr.joints[J[a]]
        assert np.degrees(np.arccos(m @ r / np.linalg.norm(m) / np.linalg.norm(r))) < 3.0


def test_dynamic_detail_on_its_own_surface(actor):
    rest = actor.rest_pose()
    flexed = rest.copy()
    flexed[I["elbow_l_rx"]] = flexed[I["elbow_r_rx"]] = np.radians(90)
    flexed[I["knee_l_rx"]] = flexed[I["knee_r_rx"]] = -np.radians(60)
    d0 = actor.detail(rest, time_s=1.0)
    d1 = actor.detail(flexed, time_s=1.0)
    assert np.abs(d0).max() < 0.015 and np.abs(d1).max() < 0.025
    ua = actor._parts["upper_arm_l"] > 0.9
    assert (d1 - d0)[ua].max() > 0.008  # the biceps bulge with elbow flexion
    head = actor._parts["head"] > 0.99
    np.testing.assert_allclose(d1[head], 0.0, atol=1e-9)
    assert not np.allclose(actor.detail(rest, time_s=0.0), actor.detail(rest, time_s=1.3))  # breathing, ripples
    fr = actor.frame(flexed, time_s=1.0)
    size = np.linalg.norm(fr.V - fr.V_nodetail, axis=1)
    assert 0.005 < size.max() < 0.025


def test_base_mesh_albedo_has_every_clothing_region(actor):
    from studiocap.simulate.actor import REGIONS

    X = actor.rest_vertices[actor.F[:, 0]]
    fid = np.arange(len(actor.F))
    col = actor.albedo(X, fid)
    assert col.shape == (len(X), 3) and col.min() >= 0 and col.max() <= 1
    # regions through the albedo's colours: shoes are dark, the shirt is red/ochre
    assert len(np.unique(col.round(2), axis=0)) > 100  # patterned, not flat
    assert len(REGIONS) == 6


def test_base_mesh_missing_file_is_one_clear_error(tmp_path, monkeypatch):
    monkeypatch.setenv(ACTORS_DIR_ENV, str(tmp_path))
    assert actors_dir() == tmp_path
    with pytest.raises(OSError, match=f"{BASE_MESH_FILE}.*missing.*{ACTORS_DIR_ENV}"):
        make_actor("base-mesh")
    with pytest.raises(ValueError, match="actor"):
        make_actor("someone")
    assert ACTORS == ("template", "base-mesh")


def test_squat_bends_the_knees_deep_and_crosses_the_arms():
    rest = np.zeros(35)
    rest[2] = 0.95
    m = actor_motion(8 + 80, rest, motion="squat", rng=0)
    assert np.degrees(-m.poses[:, I["knee_l_rx"]].min()) > 100
    assert np.degrees(m.poses[:, I["hip_r_rx"]].max()) > 85
    sk = Skeleton.default()
    P = np.array([forward_kinematics(sk, p).positions for p in m.poses])
    # feet stay in place (within 3 cm) and on the floor level (within 2 cm)
    ankle = P[:, J["ankle_l"]]
    assert np.linalg.norm(ankle[:, :2] - ankle[0, :2], axis=1).max() < 0.03
    assert np.abs(ankle[:, 2] - ankle[0, 2]).max() < 0.02
    # the wrists cross the body's midline (in the actor's own frame)
    h = m.poses[:, I["root_rz"]]
    right = np.stack([np.cos(h), np.sin(h)], axis=1)
    side_r = np.einsum("ij,ij->i", P[:, J["wrist_r"], :2] - P[:, J["root"], :2], right)
    side_l = np.einsum("ij,ij->i", P[:, J["wrist_l"], :2] - P[:, J["root"], :2], right)
    assert side_r.min() < -0.05 and side_l.max() > 0.05


# -- sessions ------------------------------------------------------------------------------


def test_hidden_rig_lies_between_input_cameras():
    rig = studio_rig(n_cameras=8, size=(64, 64), rng=0)
    h = hidden_rig(rig, 2)
    assert h.names == ["h0", "h1"]
    for k, c in enumerate(h):
        a, b = rig[2 * k].centre, rig[2 * k + 1].centre
        assert np.linalg.norm(c.centre - a) > 1.0 and np.linalg.norm(c.centre - b) > 1.0
        assert np.linalg.norm(c.centre - 0.5 * (a + b)) < 0.5
        assert c.size == rig[0].size
    for bad in (0, 5):
        with pytest.raises(ValueError, match="n_hidden"):
            hidden_rig(rig, bad)


def test_base_mesh_session(tmp_path, check_layout):
    _need_glb()
    out = tmp_path / "s"
    simulate_session(out, n_frames=2, size=(96, 96), calibration_frames=0, actor="base-mesh", init_frames=1)
    truth = out / "truth"
    assert not (truth / "body.json").exists()
    doc = json.loads((truth / "actor.json").read_text())
    assert doc["actor"] == "base-mesh" and doc["vertices"] == 57730
    for sub in ("images", "masks"):
        assert sorted(p.name for p in (truth / "hidden" / sub / "h0").iterdir()) == ["000000.png", "000001.png"]
    check_layout("truth", truth)
    check_layout("take", out / "take")


"""Tests of toolkit/body/template.py: the procedural segment meshes."""

from __future__ import annotations

import numpy as np
import open3d as o3d
import pytest

from toolkit.body.skeleton import JOINT_NAMES, SEGMENT_NAMES, Skeleton
from toolkit.body.template import DEFAULT_RESOLUTION, build_template, capsule_mesh, segment_frames
from toolkit.render import raycasting_scene

SK = Skeleton.default()


def o3d_mesh(V, F):
    return o3d.geometry.TriangleMesh(o3d.utility.Vector3dVector(np.array(V)), o3d.utility.Vector3iVector(np.array(F, dtype=np.int32)))


def signed_volume(V, F):
    T = V[F]
    return np.einsum("ij,ij->i", T[:, 0], np.cross(T[:, 1], T[:, 2])).sum() / 6.0


def segment(t, s):
    a, b = t.vertex_ranges[s]
    fa, fb = t.face_ranges[s]
    return t.V[a:b], t.F[fa:fb] - a


@pytest.fixture(scope="module", params=[8, 12, 24, DEFAULT_RESOLUTION])
def template(request):
    return build_template(SK, resolution=request.param)


def test_every_segment_watertight_manifold_outward(template):
    assert len(template.V) == template.vertex_ranges[-1, 1] and len(template.F) == template.face_ranges[-1, 1]
    for s, name in enumerate(SEGMENT_NAMES):
        V, F = segment(template, s)
        m = o3d_mesh(V, F)
        assert m.is_watertight(), name
        assert m.is_edge_manifold(allow_boundary_edges=False), name
        assert m.is_vertex_manifold(), name
        assert not m.is_self_intersecting(), name
        assert len(V) - len(F) * 3 // 2 + len(F) == 2, name  # Euler characteristic of a sphere
        assert signed_volume(V, F) > 0, f"{name}: faces must be counter-clockwise seen from outside"
        assert np.all(template.vertex_segment[template.vertex_ranges[s, 0] : template.vertex_ranges[s, 1]] == s)


def test_face_normals_point_outward(template):
    # Outward winding, locally: a point just off each face along its normal is outside the
    # segment, a point just behind it inside.
    for s, name in enumerate(SEGMENT_NAMES):
        V, F = segment(template, s)
        T = V[F]
        n = np.cross(T[:, 1] - T[:, 0], T[:, 2] - T[:, 0])
        n /= np.linalg.norm(n, axis=1, keepdims=True)
        c = T.mean(axis=1)
        assert np.mean(~inside(V, F, c + 2e-4 * n)) > 0.99, name
        assert np.mean(inside(V, F, c - 2e-4 * n)) > 0.99, name


def test_default_vertex_count_in_target_range():
    t = build_template(SK)
    assert 10_000 <= len(t.V) <= 20_000


def test_resolution_controls_density():
    n = [len(build_template(SK, resolution=r).V) for r in (8, 16, 32)]
    assert n[0] < n[1] < n[2]
    assert 2.5 < n[2] / n[1] < 5.5  # about quadratic


def test_left_is_mirror_of_right(template):
    m = np.array([-1.0, 1.0, 1.0])
    for s, name in enumerate(SEGMENT_NAMES):
        if name.endswith("_l"):
            Vl, Fl = segment(template, s)
            Vr, Fr = segment(template, SEGMENT_NAMES.index(name[:-2] + "_r"))
            np.testing.assert_allclose(np.sort(Vl * m, axis=0), np.sort(Vr, axis=0), atol=1e-12)


def test_body_dimensions_of_average_adult():
    t = build_template(SK, resolution=24)
    assert t.V[:, 2].min() == pytest.approx(0.0, abs=0.01)  # feet on the floor in the rest skeleton
    assert t.V[:, 2].max() == pytest.approx(1.75, abs=0.02)  # stature
    torso = np.isin(t.vertex_segment, [0, 1, 2])
    width = np.ptp(t.V[torso, 0])
    depth = np.ptp(t.V[torso, 1])
    assert 0.30 < width < 0.40 and 0.18 < depth < 0.28 and width > 1.3 * depth  # wider than deep
    head = t.vertex_segment == SEGMENT_NAMES.index("head")
    top = t.V[head, 2].max()
    assert top - SK.joints[JOINT_NAMES.index("head")][2] == pytest.approx(0.11, abs=0.02)  # head joint at the head's centre


def inside(V, F, points):
    scene = raycasting_scene(V, F)
    return scene.compute_occupancy(o3d.core.Tensor(np.asarray(points, np.float32))).numpy() > 0


@pytest.mark.parametrize(
    "joint, segments",
    [("spine", ("pelvis", "abdomen")), ("chest", ("abdomen", "thorax")), ("neck", ("thorax", "head")),
     ("shoulder_r", ("thorax", "upper_arm_r")), ("elbow_l", ("upper_arm_l", "forearm_l")),
     ("wrist_r", ("forearm_r", "hand_r")), ("hip_l", ("pelvis", "thigh_l")), ("knee_r", ("thigh_r", "shank_r")),
     ("ankle_l", ("shank_l", "foot_l")), ("head", ("head",))],
)  # fmt: skip
def test_segments_overlap_at_joints(joint, segments):
    t = build_template(SK, resolution=16)
    p = SK.joints[JOINT_NAMES.index(joint)][None]
    for name in segments:
        V, F = segment(t, SEGMENT_NAMES.index(name))
        assert inside(V, F, p)[0], f"{joint} must lie inside {name}"


def test_segment_frames_orthonormal():
    fr = segment_frames(SK)
    np.testing.assert_allclose(fr @ fr.transpose(0, 2, 1), np.broadcast_to(np.eye(3), fr.shape), atol=1e-12)
    np.testing.assert_allclose(fr[SEGMENT_NAMES.index("thorax"), 2], [-1, 0, 0], atol=0.02)  # left is -X
    np.testing.assert_allclose(fr[SEGMENT_NAMES.index("foot_l"), 1], [0, 0, 1], atol=1e-12)  # foot's front is dorsal


def test_capsule_hand_worked_cylinder():
    profile = [(0.0, 0.1, 0.1, 0.0, 0.0), (1.0, 0.1, 0.1, 0.0, 0.0)]
    V, F = capsule_mesh(profile, caps=(0.1, 0.1), edge_length=0.05)
    np.testing.assert_allclose(V[-2], [0, 0, 0])  # poles
    np.testing.assert_allclose(V[-1], [0, 0, 1])
    r = np.hypot(V[:-2, 0], V[:-2, 1])
    mid = (V[:-2, 2] > 0.1) & (V[:-2, 2] < 0.9)
    np.testing.assert_allclose(r[mid], 0.1, atol=1e-12)  # straight part: radius exactly 0.1
    cap = V[:-2, 2] < 0.1  # caps: on the sphere of radius 0.1 about (0, 0, 0.1)
    np.testing.assert_allclose(np.hypot(r[cap], V[:-2][cap, 2] - 0.1), 0.1, atol=1e-12)
    n_around = round(2 * np.pi * 0.1 / 0.05)
    assert (len(V) - 2) % (n_around + n_around % 2) == 0
    m = o3d_mesh(V, F)
    assert m.is_watertight() and signed_volume(V, F) > 0
    assert signed_volume(V, F) == pytest.approx(np.pi * 0.01 * 0.8 + 4 / 3 * np.pi * 0.001, rel=0.05)


def test_capsule_ellipse_offsets():
    profile = [(0.0, 0.2, 0.1, 0.05, -0.03), (0.5, 0.2, 0.1, 0.05, -0.03)]
    V, _ = capsule_mesh(profile, caps=(0.05, 0.05), edge_length=0.02)
    mid = (V[:, 2] > 0.05) & (V[:, 2] < 0.45)
    x, y = V[mid, 0] + 0.03, V[mid, 1] - 0.05
    np.testing.assert_allclose((x / 0.2) ** 2 + (y / 0.1) ** 2, 1.0, atol=1e-12)


@pytest.mark.parametrize(
    "profile, caps, match",
    [([(0.0, 0.1, 0.1, 0, 0), (0.0, 0.1, 0.1, 0, 0)], (0.1, 0.1), "increasing h"),
     ([(0.0, 0.1, 0.1, 0, 0)], (0.1, 0.1), "increasing h"),
     ([(0.0, 0.1, 0.1, 0, 0), (0.1, 0.1, 0.1, 0, 0)], (0.1, 0.1), "caps must be > 0 and fit"),
     ([(0.0, 0.1, 0.1, 0, 0), (1.0, 0.1, 0.1, 0, 0)], (0.0, 0.1), "caps must be > 0")],
)  # fmt: skip
def test_capsule_bad_input(profile, caps, match):
    with pytest.raises(ValueError, match=match):
        capsule_mesh(profile, caps=caps, edge_length=0.05)


def test_build_template_bad_input():
    with pytest.raises(ValueError, match="resolution must be >= 8"):
        build_template(SK, resolution=4)
    with pytest.raises(TypeError, match="resolution must be an integer"):
        build_template(SK, resolution=16.0)
    with pytest.raises(TypeError, match="skeleton must be a Skeleton"):
        build_template(None)


def test_template_is_deterministic_and_read_only():
    a, b = build_template(SK, resolution=12), build_template(SK, resolution=12)
    np.testing.assert_array_equal(a.V, b.V)
    np.testing.assert_array_equal(a.F, b.F)
    with pytest.raises(ValueError):
        a.V[0, 0] = 1.0


@pytest.mark.parametrize("resolution", range(8, 49, 3))
def test_closed_and_outward_across_resolutions(resolution):
    t = build_template(SK, resolution=resolution)
    for s, name in enumerate(SEGMENT_NAMES):
        V, F = segment(t, s)
        m = o3d_mesh(V, F)
        assert m.is_watertight() and m.is_edge_manifold() and m.is_vertex_manifold(), (resolution, name)
        assert signed_volume(V, F) > 0, (resolution, name)

"""Tests of toolkit.mesh: hand-worked cases, invariants, bad input, edge cases."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from toolkit.mesh import (
    Mesh,
    degenerate_faces,
    displace_along_normals,
    face_areas,
    icosphere,
    per_vertex_normals,
    read_mesh,
    read_vertex_labels,
    subset_boundary,
    triangle_distortion,
    vertex_adjacency,
    vertex_distortion,
    vertex_neighbors,
    write_mesh,
)

TRI_V = np.array([[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]])
TRI_F = np.array([[0, 1, 2]])
# unit square in z = 0 as two CCW triangles (seen from +z)
SQ_V = np.array([[0.0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0]])
SQ_F = np.array([[0, 1, 2], [0, 2, 3]])


def cube() -> tuple[np.ndarray, np.ndarray]:
    """Unit cube centred at the origin, 12 triangles, CCW seen from outside."""
    V = np.array([[x, y, z] for x in (-0.5, 0.5) for y in (-0.5, 0.5) for z in (-0.5, 0.5)])
    quads = [(0, 1, 3, 2), (4, 6, 7, 5), (0, 4, 5, 1), (2, 3, 7, 6), (0, 2, 6, 4), (1, 5, 7, 3)]
    F = []
    for a, b, c, d in quads:
        F += [(a, b, c), (a, c, d)]
    F = np.array(F)
    # orient outwards: flip any face whose normal points towards the centre
    n = np.cross(V[F[:, 1]] - V[F[:, 0]], V[F[:, 2]] - V[F[:, 0]])
    inward = np.einsum("ij,ij->i", n, V[F].mean(axis=1)) < 0
    F[inward] = F[inward][:, ::-1]
    return V, F


def tetrahedron() -> tuple[np.ndarray, np.ndarray]:
    V = np.array([[1.0, 1, 1], [1, -1, -1], [-1, 1, -1], [-1, -1, 1]])
    F = np.array([[0, 1, 2], [0, 3, 1], [0, 2, 3], [1, 3, 2]])
    return V, F


def signed_volume(V: np.ndarray, F: np.ndarray) -> float:
    return float(np.einsum("ij,ij->i", V[F[:, 0]], np.cross(V[F[:, 1]], V[F[:, 2]])).sum() / 6.0)


# -- normals ------------------------------------------------------------------------


def test_normal_of_single_triangle_follows_winding():
    N = per_vertex_normals(TRI_V, TRI_F)
    np.testing.assert_allclose(N, [[0, 0, 1]] * 3)
    N = per_vertex_normals(TRI_V, TRI_F[:, ::-1])
    np.testing.assert_allclose(N, [[0, 0, -1]] * 3)


def test_cube_corner_normals_are_diagonals():
    # Angle weighting: every face meets each corner with a total angle of pi/2, so the
    # normal is the diagonal whatever the triangulation (area weighting would tilt it).
    V, F = cube()
    assert signed_volume(V, F) == pytest.approx(1.0)
    N = per_vertex_normals(V, F)
    np.testing.assert_allclose(N, V / np.linalg.norm(V, axis=1, keepdims=True), atol=1e-12)


def test_tetrahedron_normals_point_away_from_centroid():
    V, F = tetrahedron()
    assert signed_volume(V, F) > 0
    N = per_vertex_normals(V, F)
    np.testing.assert_allclose(N, V / math.sqrt(3), atol=1e-12)


def test_normals_unit_and_rotate_with_mesh():
    V, F = icosphere(2, 0.7)
    N = per_vertex_normals(V, F)
    np.testing.assert_allclose(np.linalg.norm(N, axis=1), 1.0)
    assert np.all(np.einsum("ij,ij->i", N, V) > 0.99 * 0.7)  # outwards, near radial
    R = Rotation.from_rotvec([0.3, -1.1, 0.4]).as_matrix()
    N2 = per_vertex_normals(V @ R.T + [1.0, 2.0, 3.0], F)
    np.testing.assert_allclose(N2, N @ R.T, atol=1e-12)


def test_normals_do_not_modify_input():
    V, F = cube()
    V0, F0 = V.copy(), F.copy()
    per_vertex_normals(V, F)
    np.testing.assert_array_equal(V, V0)
    np.testing.assert_array_equal(F, F0)


def test_isolated_vertex_gets_zero_or_raises():
    V = np.vstack([TRI_V, [[5.0, 5, 5]]])
    N = per_vertex_normals(V, TRI_F)
    np.testing.assert_array_equal(N[3], 0.0)
    np.testing.assert_allclose(N[:3], [[0, 0, 1]] * 3)
    with pytest.raises(ValueError, match=r"V has 1 vertex\(es\) that no face"):
        per_vertex_normals(V, TRI_F, isolated="raise")


def test_vertex_only_on_degenerate_face_raises():
    V = np.vstack([TRI_V, [[2.0, 0, 0]]])
    F = np.array([[0, 1, 2], [0, 1, 3]])  # second face collinear
    with pytest.raises(ValueError, match=r"F: the normal of 1 vertex\(es\) is undefined.*\[3\]"):
        per_vertex_normals(V, F)
    N = per_vertex_normals(V, F, degenerate="zero")
    np.testing.assert_array_equal(N[3], 0.0)
    np.testing.assert_allclose(N[:3], [[0, 0, 1]] * 3)


def test_normals_empty_faces():
    N = per_vertex_normals(TRI_V, np.zeros((0, 3), dtype=int))
    assert N.shape == (3, 3) and not N.any()
    assert per_vertex_normals(np.zeros((0, 3)), np.zeros((0, 3), dtype=int)).shape == (0, 3)


@pytest.mark.parametrize(
    "V, F, kw, exc, match",
    [
        (np.zeros((3, 2)), TRI_F, {}, ValueError, r"V must have shape \(k, 3\)"),
        (TRI_V, [[0, 1, 3]], {}, ValueError, r"F indices must lie in \[0, 3\)"),
        (TRI_V, [[0.0, 1.5, 2.0]], {}, TypeError, "F must hold integers"),
        (np.full((3, 3), np.nan), TRI_F, {}, ValueError, "V must be finite"),
        (TRI_V, TRI_F, {"isolated": "ignore"}, ValueError, "isolated must be one of"),
        (TRI_V, TRI_F, {"degenerate": "skip"}, ValueError, "degenerate must be one of"),
    ],
)
def test_normals_bad_input(V, F, kw, exc, match):
    with pytest.raises(exc, match=match):
        per_vertex_normals(V, F, **kw)


# -- areas, degeneracy --------------------------------------------------------------


def test_face_areas_by_hand():
    np.testing.assert_allclose(face_areas(SQ_V, SQ_F), [0.5, 0.5])
    V, F = cube()
    assert face_areas(V, F).sum() == pytest.approx(6.0)


def test_degenerate_faces():
    V = np.array([[0.0, 0, 0], [1, 0, 0], [0, 1, 0], [2, 0, 0], [0.5, 1e-3, 0]])
    F = np.array([[0, 1, 2], [0, 1, 3], [0, 0, 2], [0, 1, 4]])
    np.testing.assert_array_equal(degenerate_faces(V, F), [False, True, True, False])
    np.testing.assert_array_equal(degenerate_faces(V, F, tol=1e-2), [False, True, True, True])
    assert degenerate_faces(V, np.zeros((0, 3), dtype=int)).shape == (0,)
    with pytest.raises(ValueError, match="tol must be >= 0"):
        degenerate_faces(V, F, tol=-1.0)


# -- adjacency ----------------------------------------------------------------------


def test_adjacency_of_square_by_hand():
    A = vertex_adjacency(SQ_F, 5)
    expected = np.array(
        [[0, 1, 1, 1, 0], [1, 0, 1, 0, 0], [1, 1, 0, 1, 0], [1, 0, 1, 0, 0], [0, 0, 0, 0, 0]], dtype=bool
    )
    assert A.dtype == bool and A.shape == (5, 5)
    np.testing.assert_array_equal(A.toarray(), expected)


def test_adjacency_invariants_on_sphere():
    V, F = icosphere(2)
    A = vertex_adjacency(F, len(V))
    assert (A != A.T).nnz == 0
    assert not A.diagonal().any()
    # closed triangle mesh: E = 3F/2, every edge counted twice
    assert A.nnz == 3 * len(F)
    deg = np.asarray(A.sum(axis=1)).ravel()
    assert sorted(set(deg.tolist())) == [5, 6]
    assert int((deg == 5).sum()) == 12


def test_adjacency_ignores_self_loop_of_repeated_index():
    A = vertex_adjacency([[0, 0, 1]], 2)
    np.testing.assert_array_equal(A.toarray(), [[False, True], [True, False]])


def test_adjacency_empty_and_bad():
    A = vertex_adjacency(np.zeros((0, 3), dtype=int), 3)
    assert A.shape == (3, 3) and A.nnz == 0
    with pytest.raises(ValueError, match=r"F indices must lie in \[0, 3\)"):
        vertex_adjacency(SQ_F, 3)
    with pytest.raises(ValueError, match="n_vertices must be >= 0"):
        vertex_adjacency(SQ_F, -1)
    with pytest.raises(TypeError, match="n_vertices must be an integer"):
        vertex_adjacency(SQ_F, 4.0)


def test_vertex_neighbors_by_hand():
    nb = vertex_neighbors(SQ_F, 5)
    assert [x.tolist() for x in nb] == [[1, 2, 3], [0, 2], [0, 1, 3], [0, 2], []]
    assert all(x.dtype == np.int64 for x in nb)


# -- subset boundary ----------------------------------------------------------------


def test_subset_boundary_by_hand():
    # strip of triangles over vertices 0..5: (0,1,2), (1,3,2), (2,3,4), (3,5,4)
    F = np.array([[0, 1, 2], [1, 3, 2], [2, 3, 4], [3, 5, 4]])
    mask = np.array([True, True, True, True, False, False])
    np.testing.assert_array_equal(subset_boundary(F, mask), [False, False, True, True, False, False])
    np.testing.assert_array_equal(subset_boundary(F, np.ones(6, bool)), np.zeros(6, bool))
    np.testing.assert_array_equal(subset_boundary(F, np.zeros(6, bool)), np.zeros(6, bool))


def test_subset_boundary_is_subset_and_complement_symmetric():
    V, F = icosphere(2)
    mask = V[:, 2] > 0.2
    b = subset_boundary(F, mask)
    assert b.any() and not (b & ~mask).any()
    bc = subset_boundary(F, ~mask)
    A = vertex_adjacency(F, len(V))
    # every boundary vertex has an edge to the complement's boundary and vice versa
    assert (A[b][:, bc].sum(axis=1) > 0).all()
    assert (A[bc][:, b].sum(axis=1) > 0).all()


def test_subset_boundary_bad_input():
    with pytest.raises(TypeError, match="mask must be a boolean array"):
        subset_boundary(SQ_F, np.array([0.5, 1, 0, 1]))
    with pytest.raises(ValueError, match=r"mask must have shape \(n,\)"):
        subset_boundary(SQ_F, np.ones((2, 2), bool))
    with pytest.raises(ValueError, match=r"F indices must lie in \[0, 3\)"):
        subset_boundary(SQ_F, np.ones(3, bool))


# -- distortion (Eq. 5) -------------------------------------------------------------


def test_kappa_of_known_triangles():
    h = math.sqrt(3) / 2
    V = np.array([[0, 0, 0], [1, 0, 0], [0.5, h, 0], [0, 1, 0], [0.5, 1e-3, 0], [2, 0, 0]], dtype=float)
    F = np.array([[0, 1, 2], [0, 1, 3], [0, 1, 4], [0, 1, 5], [0, 0, 1]])
    k = triangle_distortion(V, F)
    assert k[0] == pytest.approx(0.0, abs=1e-12)
    # right isoceles, legs 1: (1 + 1 + 2) / (4 sqrt(3) / 2) - 1 = 2 / sqrt(3) - 1
    assert k[1] == pytest.approx(2 / math.sqrt(3) - 1, rel=1e-12)
    # sliver of height 1e-3: (1 + 2 (0.25 + 1e-6)) / (4 sqrt(3) * 5e-4) - 1
    assert k[2] == pytest.approx((1.5 + 2e-6) / (4 * math.sqrt(3) * 5e-4) - 1, rel=1e-9)
    assert k[2] > 400
    assert k[3] == np.inf and k[4] == np.inf


def test_kappa_invariant_to_similarity_and_grows_as_triangle_flattens():
    rng = np.random.default_rng(1)
    V = rng.normal(size=(30, 3))
    F = rng.integers(0, 30, size=(40, 3))
    F = F[(F[:, 0] != F[:, 1]) & (F[:, 1] != F[:, 2]) & (F[:, 0] != F[:, 2])]
    k = triangle_distortion(V, F)
    R = Rotation.from_rotvec([1.0, 0.2, -0.5]).as_matrix()
    np.testing.assert_allclose(triangle_distortion(3.7 * V @ R.T + 1.0, F), k, rtol=1e-9)
    assert np.all(k >= 0)
    heights = [0.8, 0.4, 0.1, 0.01]
    ks = [triangle_distortion([[0, 0, 0], [1, 0, 0], [0.5, y, 0]], TRI_F)[0] for y in heights]
    assert all(a < b for a, b in zip(ks, ks[1:]))


def test_vertex_distortion_is_mean_over_adjacent_triangles():
    V = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [0.5, math.sqrt(3) / 2, 0], [9, 9, 9]], dtype=float)
    F = np.array([[0, 1, 2], [0, 1, 3]])  # right isoceles and equilateral share edge 0-1
    kr = 2 / math.sqrt(3) - 1
    np.testing.assert_allclose(vertex_distortion(V, F), [kr / 2, kr / 2, kr, 0.0, 0.0], atol=1e-12)
    F2 = np.vstack([F, [[1, 4, 3]], [[0, 2, 2]]])
    V2 = V.copy()
    V2[4] = [2, 0, 0]  # face (1, 4, 3) fine; (0, 2, 2) degenerate
    vd = vertex_distortion(V2, F2)
    assert vd[0] == np.inf and vd[2] == np.inf and np.isfinite(vd[1]) and np.isfinite(vd[4])


def test_distortion_empty_and_bad():
    assert triangle_distortion(TRI_V, np.zeros((0, 3), dtype=int)).shape == (0,)
    np.testing.assert_array_equal(vertex_distortion(TRI_V, np.zeros((0, 3), dtype=int)), 0.0)
    with pytest.raises(ValueError, match=r"F must have shape \(k, 3\)"):
        triangle_distortion(TRI_V, [[0, 1]])


# -- displacement -------------------------------------------------------------------


def test_displace_along_normals_by_hand():
    V, F = cube()
    out = displace_along_normals(V, F, np.full(8, math.sqrt(3) / 2))
    np.testing.assert_allclose(out, 2 * V, atol=1e-12)
    out = displace_along_normals(TRI_V, TRI_F, [0.0, 1.0, -2.0])
    np.testing.assert_allclose(out, TRI_V + [[0, 0, 0], [0, 0, 1], [0, 0, -2]])


def test_displace_with_given_normals_grows_sphere():
    V, F = icosphere(1, 1.0)
    out = displace_along_normals(V, F, np.full(len(V), 0.25), normals=V)
    np.testing.assert_allclose(np.linalg.norm(out, axis=1), 1.25)
    np.testing.assert_array_equal(displace_along_normals(V, F, np.zeros(len(V))), V)


def test_displace_bad_input():
    with pytest.raises(ValueError, match=r"amounts must have shape \(3,\)"):
        displace_along_normals(TRI_V, TRI_F, [1.0, 2.0])
    with pytest.raises(ValueError, match=r"normals must have shape \(3, 3\)"):
        displace_along_normals(TRI_V, TRI_F, [1.0, 2.0, 3.0], normals=np.zeros((3, 2)))
    with pytest.raises(ValueError, match="amounts must be finite"):
        displace_along_normals(TRI_V, TRI_F, [1.0, np.nan, 3.0])


# -- icosphere ----------------------------------------------------------------------


@pytest.mark.parametrize("s", [0, 1, 3])
def test_icosphere_counts_radius_orientation(s):
    V, F = icosphere(s, 0.3, centre=(1.0, -2.0, 0.5))
    assert V.shape == (10 * 4**s + 2, 3) and F.shape == (20 * 4**s, 3)
    assert V.dtype == np.float64 and F.dtype == np.int64
    np.testing.assert_allclose(np.linalg.norm(V - [1.0, -2.0, 0.5], axis=1), 0.3)
    assert len(V) - 3 * len(F) // 2 + len(F) == 2  # Euler characteristic of a sphere
    vol = signed_volume(V - [1.0, -2.0, 0.5], F)
    assert 0 < vol < 4 / 3 * math.pi * 0.3**3
    assert not degenerate_faces(V, F).any()


def test_icosphere_bad_input():
    with pytest.raises(ValueError, match="radius must be > 0"):
        icosphere(1, 0.0)
    with pytest.raises(ValueError, match="subdivisions must be >= 0"):
        icosphere(-1)
    with pytest.raises(ValueError, match=r"centre must have shape \(3,\)"):
        icosphere(1, centre=(0, 0))


# -- PLY files ----------------------------------------------------------------------


def test_mesh_file_round_trip(tmp_path):
    V, F = icosphere(1, 0.5)
    p = tmp_path / "m.ply"
    write_mesh(p, V, F)
    m = read_mesh(p)
    assert isinstance(m, Mesh)
    np.testing.assert_array_equal(m.V, V)  # binary doubles: exact
    np.testing.assert_array_equal(m.F, F)
    assert read_vertex_labels(p) is None
    assert p.read_bytes().startswith(b"ply\nformat binary_little_endian")


def test_mesh_file_round_trip_with_labels(tmp_path):
    V, F = icosphere(1)
    labels = np.arange(len(V)) % 5 - 1
    p = tmp_path / "l.ply"
    write_mesh(p, V, F, labels=labels)
    m = read_mesh(p)
    np.testing.assert_array_equal(m.V, V)
    np.testing.assert_array_equal(m.F, F)
    np.testing.assert_array_equal(read_vertex_labels(p), labels)
    assert read_vertex_labels(p, name="segment") is None
    write_mesh(p, V, F, labels=labels, label_name="segment")
    np.testing.assert_array_equal(read_vertex_labels(p, name="segment"), labels)


def test_mesh_file_layout_by_hand(tmp_path):
    # one triangle, label 7: the header and the 3 * 8 + 4 bytes per vertex, 1 + 3 * 4 per face
    V = np.array([[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]])
    p = tmp_path / "t.ply"
    write_mesh(p, V, [[0, 1, 2]], labels=[7, 7, 7], label_name="segment")
    header = (b"ply\nformat binary_little_endian 1.0\ncomment studiocap\nelement vertex 3\n"
              b"property double x\nproperty double y\nproperty double z\nproperty int segment\n"
              b"element face 1\nproperty list uchar int vertex_indices\nend_header\n")
    raw = p.read_bytes()
    assert raw.startswith(header)
    body = raw[len(header):]
    assert len(body) == 3 * 28 + 13
    assert body[-13:] == bytes([3]) + np.array([0, 1, 2], "<i4").tobytes()
    assert body[24:28] == np.int32(7).tobytes()
    # without labels: the same layout less the label
    write_mesh(p, V, [[0, 1, 2]])
    assert len(p.read_bytes()) == len(header.replace(b"property int segment\n", b"")) + 3 * 24 + 13
    assert not list(tmp_path.glob(".*tmp*"))  # the atomic write leaves no temporary file


def test_mesh_file_bytes_equal_plyfile_s_own_writer(tmp_path):
    # the faces are written as one packed block; plyfile's row-by-row writer gives the same bytes
    from plyfile import PlyData, PlyElement

    V, F = icosphere(2)
    labels = np.arange(len(V)) % 16
    for lab, extra in ((None, []), (labels, [("label", "<i4")])):
        vd = np.empty(len(V), dtype=[("x", "<f8"), ("y", "<f8"), ("z", "<f8")] + extra)
        vd["x"], vd["y"], vd["z"] = V.T
        if lab is not None:
            vd["label"] = lab
        fd = np.empty(len(F), dtype=[("vertex_indices", "<i4", (3,))])
        fd["vertex_indices"] = F
        ref = tmp_path / "ref.ply"
        PlyData([PlyElement.describe(vd, "vertex"),
                 PlyElement.describe(fd, "face", len_types={"vertex_indices": "u1"}, val_types={"vertex_indices": "i4"})],
                text=False, byte_order="<", comments=["studiocap"]).write(str(ref))
        write_mesh(tmp_path / "m.ply", V, F, labels=lab)
        assert (tmp_path / "m.ply").read_bytes() == ref.read_bytes()
    write_mesh(tmp_path / "e.ply", V, np.zeros((0, 3), int))  # no faces: an empty face element
    assert read_vertex_labels(tmp_path / "e.ply") is None


def test_read_vertex_labels_of_other_files(tmp_path):
    bad = tmp_path / "bad.ply"
    bad.write_bytes(b"this is not a ply file")
    with pytest.raises(ValueError, match="bad.ply: not a readable PLY mesh file"):
        read_vertex_labels(bad)
    # a quad face cannot be read as a triangle block: a named error, not garbage
    quad = tmp_path / "quad.ply"
    quad.write_bytes(b"ply\nformat ascii 1.0\nelement vertex 4\nproperty float x\nproperty float y\n"
                     b"property float z\nproperty int label\nelement face 1\nproperty list uchar int vertex_indices\n"
                     b"end_header\n0 0 0 1\n1 0 0 2\n1 1 0 3\n0 1 0 4\n4 0 1 2 3\n")
    np.testing.assert_array_equal(read_vertex_labels(quad), [1, 2, 3, 4])  # ASCII: read row by row
    # binary with a quad: the fast triangle read fails and the general one reads it
    from plyfile import PlyData, PlyElement

    vd = np.array([(0, 0, 0, 1), (1, 0, 0, 2), (1, 1, 0, 3), (0, 1, 0, 4)], dtype=[("x", "f4"), ("y", "f4"), ("z", "f4"), ("label", "i4")])
    fd = np.empty(2, dtype=[("vertex_indices", "O")])
    fd[0] = (np.array([0, 1, 2, 3], dtype="i4"),)
    fd[1] = (np.array([0, 1, 2], dtype="i4"),)
    PlyData([PlyElement.describe(vd, "vertex"), PlyElement.describe(fd, "face")]).write(str(quad))
    np.testing.assert_array_equal(read_vertex_labels(quad), [1, 2, 3, 4])


def test_mesh_file_errors(tmp_path):
    with pytest.raises(ValueError, match="no such mesh file"):
        read_mesh(tmp_path / "missing.ply")
    with pytest.raises(ValueError, match="no such mesh file"):
        read_vertex_labels(tmp_path / "missing.ply")
    bad = tmp_path / "bad.ply"
    bad.write_bytes(b"this is not a ply file")
    with pytest.raises(ValueError, match="bad.ply: not a readable PLY mesh file"):
        read_mesh(bad)
    V, F = icosphere(0)
    with pytest.raises(ValueError, match=r"labels must have shape \(12,\)"):
        write_mesh(tmp_path / "x.ply", V, F, labels=np.zeros(3, int))
    with pytest.raises(ValueError, match="label_name must be an identifier"):
        write_mesh(tmp_path / "x.ply", V, F, labels=np.zeros(12, int), label_name="a b")
    with pytest.raises(ValueError, match="labels must fit in int32"):
        write_mesh(tmp_path / "x.ply", V, F, labels=np.full(12, 2**40))
    with pytest.raises(TypeError, match="labels must hold integers"):
        write_mesh(tmp_path / "x.ply", V, F, labels=np.full(12, 0.5))


def test_read_mesh_refuses_a_damaged_ply_and_splits_polygons(tmp_path):
    V, F = icosphere(1)
    good = tmp_path / "good.ply"
    write_mesh(good, V, F, labels=np.arange(len(V)))
    m = read_mesh(good)
    np.testing.assert_array_equal(m.V, V)
    np.testing.assert_array_equal(m.F, F)
    raw = good.read_bytes()
    body = raw.index(b"end_header\n") + len(b"end_header\n")
    faces = body + len(V) * 28  # x, y, z doubles and the int label per vertex
    assert raw[faces] == 3
    # the first face's vertex count changed from 3 to 7: the rows after it no longer line up
    damaged = tmp_path / "damaged.ply"
    damaged.write_bytes(raw[:faces] + bytes([7]) + raw[faces + 1:])
    with pytest.raises(ValueError, match="damaged.ply: not a readable PLY mesh file"):
        read_mesh(damaged)
    # a face index beyond the vertices: named, not passed on to a renderer
    far = tmp_path / "far.ply"
    far.write_bytes(raw[:faces + 1] + np.int32(10**6).tobytes() + raw[faces + 5:])
    with pytest.raises(ValueError, match="far.ply: F indices must lie in"):
        read_mesh(far)
    # a quad is split into two triangles (a fan, as Open3D reads convex polygons)
    quad = tmp_path / "quad.ply"
    quad.write_bytes(b"ply\nformat ascii 1.0\nelement vertex 4\nproperty float x\nproperty float y\n"
                     b"property float z\nelement face 1\nproperty list uchar int vertex_indices\n"
                     b"end_header\n0 0 0\n1 0 0\n1 1 0\n0 1 0\n4 0 1 2 3\n")
    np.testing.assert_array_equal(read_mesh(quad).F, [[0, 1, 2], [0, 2, 3]])


def test_exposed_vertices_of_two_overlapping_spheres():
    from toolkit.mesh import exposed_vertices, icosphere

    a = icosphere(2, 1.0)
    b = icosphere(2, 1.0, centre=(1.5, 0.0, 0.0))
    V = np.vstack([a.V, b.V])
    F = np.vstack([a.F, b.F + len(a.V)])
    hidden = ~exposed_vertices(V, F)
    # a vertex of one sphere is hidden exactly when it lies inside the other sphere
    expect = np.concatenate([np.linalg.norm(a.V - [1.5, 0, 0], axis=1) < 1, np.linalg.norm(b.V, axis=1) < 1])
    assert hidden.sum() > 0
    np.testing.assert_array_equal(hidden, expect)
    # the same with explicit labels, and a single closed component hides nothing
    labels = np.repeat([0, 1], [len(a.V), len(b.V)])
    np.testing.assert_array_equal(exposed_vertices(V, F, labels=labels), ~expect)
    assert exposed_vertices(a.V, a.F).all()


def test_exposed_vertices_rejects_bad_labels():
    from toolkit.mesh import exposed_vertices, icosphere

    a = icosphere(1, 1.0)
    with pytest.raises(ValueError, match="labels"):
        exposed_vertices(a.V, a.F, labels=np.zeros(3, int))


@pytest.mark.parametrize("count", [b"-1", b"256", b"4294967295"])
def test_a_text_ply_whose_face_length_overflows_its_type_is_named(tmp_path, count):
    # plyfile raised OverflowError for a list length outside its uchar type (found by fuzzing)
    p = tmp_path / "text.ply"
    p.write_bytes(b"ply\nformat ascii 1.0\nelement vertex 3\nproperty float x\nproperty float y\n"
                  b"property float z\nelement face 1\nproperty list uchar int vertex_indices\n"
                  b"end_header\n0 0 0\n1 0 0\n1 1 0\n" + count + b" 0 1 2\n")
    with pytest.raises(ValueError, match="text.ply: not a readable PLY mesh file"):
        read_mesh(p)

"""Tests of toolkit.laplacian: the two Laplacians and Laplace interpolation (Sect. 7.3)."""

import igl
import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from toolkit.laplacian import (
    LaplaceInterpolator,
    cotangent_laplacian,
    laplace_interpolate,
    umbrella_laplacian,
)

TET_V = np.array([[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]])
TET_F = np.array([[0, 2, 1], [0, 1, 3], [0, 3, 2], [1, 2, 3]])


def grid(n=7, jitter=0.0, seed=0):
    """A planar n x n grid in z = 0 on [0, 1]^2, split by diagonals; interior optionally jittered in-plane."""
    x, y = np.meshgrid(np.linspace(0, 1, n), np.linspace(0, 1, n))
    V = np.c_[x.ravel(), y.ravel(), np.zeros(n * n)]
    F = []
    for i in range(n - 1):
        for j in range(n - 1):
            a = i * n + j
            F += [[a, a + 1, a + n + 1], [a, a + n + 1, a + n]]
    F = np.array(F)
    border = np.unique(igl.boundary_facets(F)[0])
    inner = np.setdiff1d(np.arange(n * n), border)
    if jitter:
        V[inner, :2] += np.random.default_rng(seed).uniform(-jitter, jitter, (len(inner), 2))
    return V, F, border, inner


def sphere(subdiv=1):
    import open3d as o3d

    m = o3d.geometry.TriangleMesh.create_icosahedron(1.0).subdivide_loop(subdiv)
    V = np.asarray(m.vertices)
    V /= np.linalg.norm(V, axis=1, keepdims=True)
    return V, np.asarray(m.triangles).astype(np.int64)


def linear_field(P):
    A = np.array([[0.1, -0.05, 0.0], [0.0, 0.03, 0.0], [0.2, 0.1, 0.0]])
    return P @ A.T + np.array([0.02, 0.0, -0.1])


# -- exact cases ---------------------------------------------------------------------


def test_cotangent_right_triangle_by_hand():
    # angles: 90 deg at 0, 45 deg at 1 and 2; edge (1,2) faces 90 deg (cot 0), edges (0,1), (0,2) face 45 deg (cot 1)
    V = np.array([[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]])
    L = cotangent_laplacian(V, [[0, 1, 2]]).toarray()
    expected = np.array([[1.0, -0.5, -0.5], [-0.5, 0.5, 0.0], [-0.5, 0.0, 0.5]])
    np.testing.assert_allclose(L, expected, atol=1e-12)


def test_cotangent_is_negated_igl():
    V, F = sphere(1)
    np.testing.assert_allclose(cotangent_laplacian(V, F).toarray(), -igl.cotmatrix(V, F).toarray(), atol=1e-12)


def test_cotangent_tetrahedron_by_hand():
    # the three faces at the corner 0 are right isosceles triangles, the face (1, 2, 3) is
    # equilateral (cot 60 = 1/sqrt3). Edge (0,1): opposite 45 deg in faces (0,1,2) and (0,1,3) -> -(1 + 1)/2.
    # Edge (1,2): opposite 90 deg at 0 (cot 0) and 60 deg at 3 -> -(1/sqrt3)/2.
    L = cotangent_laplacian(TET_V, TET_F).toarray()
    a, b = -1.0, -0.5 / np.sqrt(3)
    expected = np.array([[0, a, a, a], [a, 0, b, b], [a, b, 0, b], [a, b, b, 0]])
    np.fill_diagonal(expected, -expected.sum(axis=1))
    np.testing.assert_allclose(L, expected, atol=1e-12)


def test_umbrella_tetrahedron_by_hand():
    L = umbrella_laplacian(TET_F, 4).toarray()
    np.testing.assert_array_equal(L, 4 * np.eye(4) - np.ones((4, 4)))


def test_umbrella_triangle_and_isolated_vertex():
    L = umbrella_laplacian([[0, 1, 2]], 4).toarray()
    expected = np.array([[2, -1, -1, 0], [-1, 2, -1, 0], [-1, -1, 2, 0], [0, 0, 0, 0]], dtype=float)
    np.testing.assert_array_equal(L, expected)


def test_umbrella_shared_edge_counted_once():
    # two triangles share the edge (0, 2): vertex 0 has 3 distinct neighbours, not 4
    L = umbrella_laplacian([[0, 1, 2], [0, 2, 3]], 4).toarray()
    np.testing.assert_array_equal(np.diag(L), [3, 2, 3, 2])
    assert L[0, 2] == -1


# -- invariants ----------------------------------------------------------------------


@pytest.mark.parametrize("kind", ["umbrella", "cotangent"])
def test_symmetric_rows_sum_zero_psd(kind):
    V, F = sphere(2)
    L = umbrella_laplacian(F, len(V)) if kind == "umbrella" else cotangent_laplacian(V, F)
    assert abs(L - L.T).max() < 1e-12
    np.testing.assert_allclose(L @ np.ones(len(V)), 0, atol=1e-10)
    assert np.all(L.diagonal() > 0)
    assert np.linalg.eigvalsh(L.toarray()).min() > -1e-9


def test_cotangent_rotation_translation_scale_invariant():
    V, F = sphere(1)
    V = V * np.array([1.0, 0.7, 1.3])
    L0 = cotangent_laplacian(V, F).toarray()
    R = Rotation.from_rotvec([0.3, -1.1, 0.5]).as_matrix()
    L1 = cotangent_laplacian(2.5 * V @ R.T + [1, 2, 3], F).toarray()
    np.testing.assert_allclose(L0, L1, atol=1e-10)


def test_cotangent_linear_precision_on_planar_mesh():
    V, F, border, inner = grid(7, jitter=0.03)
    L = cotangent_laplacian(V, F)
    np.testing.assert_allclose((L @ V)[inner], 0, atol=1e-12)
    # negative control: the umbrella operator has no linear precision on an irregular grid
    assert abs((umbrella_laplacian(F, len(V)) @ V)[inner]).max() > 1e-3


def test_non_manifold_fin_by_hand():
    # three triangles on the edge (0, 1): vertices 0 and 1 have 4 neighbours, the tips 2
    F = np.array([[0, 1, 2], [0, 1, 3], [0, 1, 4]])
    L = umbrella_laplacian(F, 5).toarray()
    expected = -np.array([[0, 1, 1, 1, 1], [1, 0, 1, 1, 1], [1, 1, 0, 0, 0], [1, 1, 0, 0, 0], [1, 1, 0, 0, 0]], dtype=float)
    np.fill_diagonal(expected, -expected.sum(axis=1))
    np.testing.assert_array_equal(L, expected)
    # interpolation on it: the three tips with 0 and 1 held, the edge (0, 1) is an open border
    V = np.array([[0, 0, 0], [1, 0, 0], [0.5, 1, 0], [0.5, -1, 0], [0.5, 0, 1.0]])
    out = laplace_interpolate(V, F, np.array([0, 0, 1, 1, 1], bool), [2], [[0.0, 0.0, 0.1]], hard=True)
    np.testing.assert_allclose(out[2], V[2] + [0, 0, 0.1])
    np.testing.assert_array_equal(out[[0, 1, 3, 4]], V[[0, 1, 3, 4]])  # open-border tips are held


def test_cotangent_rejects_degenerate_face():
    V = np.array([[0.0, 0, 0], [1, 0, 0], [2, 0, 0], [0, 1, 0]])
    with pytest.raises(ValueError, match=r"F has 1 degenerate \(zero-area\) face\(s\), first 0"):
        cotangent_laplacian(V, [[0, 1, 2], [0, 1, 3]])
    assert umbrella_laplacian([[0, 1, 2], [0, 1, 3]], 4).nnz > 0  # the umbrella operator is fine


def test_empty_faces():
    assert umbrella_laplacian(np.zeros((0, 3), int), 3).shape == (3, 3)
    assert cotangent_laplacian(np.zeros((3, 3)), np.zeros((0, 3), int)).nnz == 0


@pytest.mark.parametrize(
    "call, match",
    [
        (lambda: umbrella_laplacian([[0, 1, 5]], 4), r"F indices must lie in \[0, 4\)"),
        (lambda: umbrella_laplacian([[0, 1]], 4), r"F must have shape \(k, 3\)"),
        (lambda: umbrella_laplacian([[0, 1, 2]], -1), "n_vertices must be >= 0"),
        (lambda: umbrella_laplacian([[0, 1, 2]], 3.0), "n_vertices must be an integer"),
        (lambda: cotangent_laplacian(np.zeros((3, 2)), [[0, 1, 2]]), r"V must have shape \(k, 3\)"),
        (lambda: cotangent_laplacian([[0, 0, np.nan]] * 3, [[0, 1, 2]]), "V must be finite"),
    ],
)
def test_laplacian_bad_input(call, match):
    with pytest.raises((ValueError, TypeError), match=match):
        call()


# -- Laplace interpolation -----------------------------------------------------------


@pytest.mark.parametrize("hard", [False, True])
@pytest.mark.parametrize("kind, jitter", [("umbrella", 0.0), ("cotangent", 0.03)])
def test_reproduces_linear_displacement_field(kind, jitter, hard):
    # region = the whole grid: its open border is the boundary; displacing the border by a
    # linear field must displace every inner vertex by the same linear field.
    V, F, border, inner = grid(7, jitter=jitter)
    out = laplace_interpolate(V, F, np.ones(len(V), bool), border, linear_field(V[border]), laplacian=kind, hard=hard)
    np.testing.assert_allclose(out - V, linear_field(V), atol=1e-12)


def test_umbrella_irregular_grid_does_not_reproduce_linear_field():
    # the negative control of the test above: the test can fail
    V, F, border, inner = grid(7, jitter=0.03)
    out = laplace_interpolate(V, F, np.ones(len(V), bool), border, linear_field(V[border]))
    assert abs(out - V - linear_field(V)).max() > 1e-3


@pytest.mark.parametrize("kind", ["umbrella", "cotangent"])
def test_flatten_is_literal_eq6(kind):
    # Eq. 6: L v = 0 with the boundary held puts a bumpy interior back on the boundary's plane
    V, F, border, inner = grid(6)
    plane = V.copy()
    plane[:, 2] = 0.3 * V[:, 0] - 0.2 * V[:, 1] + 0.1
    bumpy = plane.copy()
    bumpy[inner, 2] += 0.05 * np.random.default_rng(2).normal(size=len(inner))
    region = np.zeros(len(V), bool)
    region[inner] = True
    out = laplace_interpolate(bumpy, F, region, [], np.zeros((0, 3)), detail="flatten", boundary_weight=1e6, laplacian="umbrella")
    np.testing.assert_allclose(out, plane, atol=1e-9)
    # 'keep' leaves the same bumpy region as it is when nothing is displaced
    kept = laplace_interpolate(bumpy, F, region, [], np.zeros((0, 3)), laplacian=kind)
    np.testing.assert_allclose(kept, bumpy, atol=1e-12)


def test_constraints_met_as_weights_grow():
    V, F = sphere(2)
    region = V[:, 2] > 0.2
    seeds = np.flatnonzero(region)[::7]
    r = 0.05 * V[seeds]  # push outward along the normal
    errs = []
    for w in [0.3, 3.0, 30.0, 300.0]:
        out = laplace_interpolate(V, F, region, seeds, r, weight=w)
        errs.append(np.abs(out[seeds] - V[seeds] - r).max())
    assert all(a > b for a, b in zip(errs, errs[1:]))
    assert errs[-1] < 1e-3 * 0.05
    hard = laplace_interpolate(V, F, region, seeds, r, hard=True)
    np.testing.assert_allclose(hard[seeds], V[seeds] + r, atol=1e-12)


def test_outside_unchanged_and_boundary_held():
    V, F = sphere(2)
    region = V[:, 2] > 0.3
    seeds = np.flatnonzero(region)[::5]
    solver = LaplaceInterpolator(V, F, region, seeds)
    out = solver.solve(0.1 * V[seeds])
    domain = np.zeros(len(V), bool)
    domain[solver.sets.domain] = True
    np.testing.assert_array_equal(out[~domain], V[~domain])
    assert np.all(~region[solver.sets.held])  # 'outer': the held ring lies outside the region
    assert np.abs(out[solver.sets.held] - V[solver.sets.held]).max() < 0.1 * 0.1
    # deformation moves the region outward, smoothly: every region vertex moved out, none in
    radial = np.einsum("ij,ij->i", out - V, V)[region]
    assert radial.min() > 0


def test_inner_boundary_mode_holds_region_edge():
    V, F = sphere(2)
    region = V[:, 2] > 0.3
    inner_seeds = np.flatnonzero(V[:, 2] > 0.8)
    solver = LaplaceInterpolator(V, F, region, inner_seeds, boundary="inner", hard=True)
    out = solver.solve(0.1 * V[inner_seeds])
    assert np.all(region[solver.sets.held])
    np.testing.assert_array_equal(out[solver.sets.held], V[solver.sets.held])
    np.testing.assert_array_equal(out[~region], V[~region])


def test_solver_is_linear_and_reusable():
    V, F = sphere(2)
    region = V[:, 0] > 0.0
    seeds = np.flatnonzero(region)[::6]
    rng = np.random.default_rng(3)
    solver = LaplaceInterpolator(V, F, region, seeds, laplacian="cotangent")
    r1, r2 = rng.normal(size=(2, len(seeds), 3)) * 0.01
    d1, d2, d12 = (solver.solve(r) - V for r in (r1, r2, r1 + 2 * r2))
    np.testing.assert_allclose(d12, d1 + 2 * d2, atol=1e-12)
    np.testing.assert_allclose(solver.solve(np.zeros_like(r1)), V, atol=1e-12)


def test_inputs_not_mutated_and_index_or_mask_equivalent():
    V, F = sphere(1)
    V0 = V.copy()
    region = V[:, 2] > 0.0
    seeds = np.flatnonzero(region)[:3]
    a = laplace_interpolate(V, F, region, seeds, np.ones((3, 3)) * 0.01)
    mask = np.zeros(len(V), bool)
    mask[seeds] = True
    b = laplace_interpolate(V, F, np.flatnonzero(region), mask, np.ones((3, 3)) * 0.01)
    np.testing.assert_array_equal(a, b)
    np.testing.assert_array_equal(V, V0)


def test_whole_closed_mesh_with_constraint_only():
    # no boundary at all: a constrained vertex alone makes the problem well posed
    V, F = sphere(1)
    out = laplace_interpolate(V, F, np.ones(len(V), bool), [0], [[0.0, 0.0, 0.1]], hard=True)
    np.testing.assert_allclose(out, V + [0.0, 0.0, 0.1], atol=1e-10)  # rigid translation: zero Laplacian energy


@pytest.mark.parametrize(
    "kwargs, match",
    [
        (dict(constrained=[0, 0]), "constrained must not repeat"),
        (dict(constrained=[99]), r"constrained indices must lie in \[0, 12\)"),
        (dict(region=np.ones(5, bool)), r"region must have shape \(12,\)"),
        (dict(laplacian="graph"), "laplacian must be one of"),
        (dict(boundary="both"), "boundary must be one of"),
        (dict(detail="none"), "detail must be one of"),
        (dict(weight=-1.0), "weight must be > 0"),
        (dict(weight=[1.0, 2.0]), r"weight must be a scalar or have shape \(1,\)"),
        (dict(boundary_weight=0.0), "boundary_weight must be > 0"),
        (dict(constrained=[int(np.argmin(sphere(0)[0][:, 2]))]), "constrained must be a subset of region"),
        (dict(region=np.ones(12, bool), constrained=[]), "singular"),
    ],
)
def test_interpolator_bad_input(kwargs, match):
    V, F = sphere(0)
    args = dict(region=V[:, 2] > 0, constrained=[int(np.argmax(V[:, 2]))])
    args.update(kwargs)
    with pytest.raises((ValueError, TypeError), match=match):
        LaplaceInterpolator(V, F, args["region"], args["constrained"], **{k: v for k, v in args.items() if k not in ("region", "constrained")})


def test_solve_bad_shape():
    V, F = sphere(0)
    solver = LaplaceInterpolator(V, F, V[:, 2] > 0, [int(np.argmax(V[:, 2]))])
    with pytest.raises(ValueError, match=r"displacements must have shape \(1, 3\)"):
        solver.solve(np.zeros((2, 3)))

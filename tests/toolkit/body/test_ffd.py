"""Tests of toolkit/body/ffd.py: B-spline basis and the four scaling curves (Fig. 2)."""

from __future__ import annotations

import numpy as np
import pytest

from toolkit.body.ffd import FFDFactors, axis_coordinates, bspline_basis, bspline_knots, ffd_deform, ffd_displacement, ffd_factors

UP = dict(axis=(0.0, 0.0, 1.0), front=(0.0, 1.0, 0.0), left=(-1.0, 0.0, 0.0), t_range=(0.0, 1.0))


def points(n=200, seed=0):
    rng = np.random.default_rng(seed)
    return np.column_stack([rng.uniform(-0.2, 0.2, n), rng.uniform(-0.2, 0.2, n), rng.uniform(-0.2, 1.2, n)])


# -- basis -----------------------------------------------------------------------------------
def test_knots_clamped_uniform():
    k4, d4 = bspline_knots(4)
    np.testing.assert_array_equal(k4, [0, 0, 0, 0, 1, 1, 1, 1])
    assert d4 == 3
    k6, d6 = bspline_knots(6)
    np.testing.assert_allclose(k6, [0, 0, 0, 0, 1 / 3, 2 / 3, 1, 1, 1, 1])
    assert d6 == 3
    assert bspline_knots(2)[1] == 1  # fewer controls: lower degree


def test_basis_hand_worked_values():
    # Four controls on clamped knots = cubic Bernstein polynomials: at t = 1/2, (1, 3, 3, 1) / 8.
    B = bspline_basis([0.0, 0.5, 1.0, 0.25])
    np.testing.assert_allclose(B[0], [1, 0, 0, 0], atol=1e-15)
    np.testing.assert_allclose(B[1], [1 / 8, 3 / 8, 3 / 8, 1 / 8], atol=1e-15)
    np.testing.assert_allclose(B[2], [0, 0, 0, 1], atol=1e-15)
    np.testing.assert_allclose(B[3], [27 / 64, 27 / 64, 9 / 64, 1 / 64], atol=1e-15)


@pytest.mark.parametrize("n", [1, 2, 3, 4, 5, 8])
def test_basis_partition_of_unity(n):
    t = np.random.default_rng(n).uniform(0, 1, 500)
    B = bspline_basis(t, n_controls=n)
    assert B.shape == (500, n)
    np.testing.assert_allclose(B.sum(axis=1), 1.0, atol=1e-14)
    assert np.all(B >= -1e-15)


def test_basis_clamps_outside_and_empty():
    np.testing.assert_array_equal(bspline_basis([-3.0, 4.0]), bspline_basis([0.0, 1.0]))
    assert bspline_basis(np.zeros(0)).shape == (0, 4)
    with pytest.raises(ValueError, match="t must be finite"):
        bspline_basis([np.nan])
    with pytest.raises(ValueError, match=r"n_controls must be >= 1"):
        bspline_basis([0.5], n_controls=0)


# -- axis coordinates ---------------------------------------------------------------------------
def test_axis_coordinates_hand_worked():
    ac = axis_coordinates([[-0.1, 0.2, 0.5]], axis=(0, 0, 2.0), front=(0, 1, 0.3), left=(-1, 0.5, 0), t_range=(0.0, 1.0))
    assert ac.t[0] == pytest.approx(0.5)
    np.testing.assert_allclose(ac.foot[0], [0, 0, 0.5])
    assert ac.sagittal[0] == pytest.approx(0.2)  # front and left are made perpendicular to the axis
    assert ac.frontal[0] == pytest.approx(0.1)  # -X is the left


def test_axis_coordinates_t_range_and_clamp():
    ac = axis_coordinates([[0, 0, -1.0], [0, 0, 0.3], [0, 0, 9.0]], axis=(0, 0, 1), front=(0, 1, 0), left=(-1, 0, 0), t_range=(0.1, 0.5))
    np.testing.assert_allclose(ac.t, [0.0, 0.5, 1.0])


@pytest.mark.parametrize(
    "kw, match",
    [(dict(axis=(0, 0, 0)), "axis must be a non-zero"), (dict(front=(0, 0, 1)), "front must not be parallel"),
     (dict(left=(0, 1, 0)), "left must not lie in the plane"), (dict(t_range=(1.0, 0.0)), "t_range"),
     (dict(axis=(0, 1)), r"axis must have shape \(3,\)")],
)  # fmt: skip
def test_axis_coordinates_bad_input(kw, match):
    with pytest.raises(ValueError, match=match):
        axis_coordinates(points(3), **{**UP, **kw})


# -- deformation -------------------------------------------------------------------------------------
def test_all_ones_is_exactly_identity():
    X = points()
    np.testing.assert_array_equal(ffd_deform(X, np.ones((4, 4)), **UP), X)


def test_constant_front_curve_doubles_front_half_only():
    X = np.array([[0.05, 0.1, 0.4], [0.05, -0.1, 0.4], [-0.02, 0.3, 1.0]])
    C = np.ones((4, 4))
    C[0] = 2.0  # sagittal front = 2 everywhere (partition of unity)
    np.testing.assert_allclose(ffd_deform(X, C, **UP), [[0.05, 0.2, 0.4], [0.05, -0.1, 0.4], [-0.02, 0.6, 1.0]], atol=1e-15)


def test_linear_controls_give_linear_scaling():
    # Equally spaced control values reproduce a linear curve (linear precision): c(t) = 1 + t.
    X = np.array([[0.1, 0.0, 0.25], [-0.1, 0.0, 0.75]])  # both on the actor's right (frontal < 0)
    C = np.ones((4, 4))
    C[3] = [1, 4 / 3, 5 / 3, 2]
    np.testing.assert_allclose(ffd_deform(X, C, **UP), [[0.125, 0, 0.25], [-0.1, 0, 0.75]], atol=1e-15)
    C2 = np.ones((4, 4))
    C2[2] = [1, 4 / 3, 5 / 3, 2]  # the left curve now: only the second point (x < 0 is left)
    np.testing.assert_allclose(ffd_deform(X, C2, **UP), [[0.1, 0, 0.25], [-0.175, 0, 0.75]], atol=1e-15)


@pytest.mark.parametrize("curve, direction", [(0, (0, 1, 0)), (1, (0, 1, 0)), (2, (1, 0, 0)), (3, (1, 0, 0))])
def test_each_curve_moves_only_in_its_plane_and_side(curve, direction):
    X = points(400, seed=curve)
    C = np.ones((4, 4))
    C[curve] = np.random.default_rng(9).uniform(0.5, 1.8, 4)
    D = ffd_deform(X, C, **UP) - X
    d = np.array(direction, dtype=float)
    np.testing.assert_allclose(np.cross(D, d), 0.0, atol=1e-15)  # sagittal curves: along front only, etc.
    comp = X @ d * (1 if curve in (0, 3) else -1)  # front (+y), back (-y), left (-x), right (+x)
    side = comp > 0
    assert np.all(np.abs(D[~side]) == 0.0)
    assert np.abs(D[side]).max() > 1e-3


def test_sagittal_curve_in_tilted_segment_stays_in_sagittal_plane():
    # An arm-like axis at 45 degrees: displacements lie along the segment's own front axis.
    axis = np.array([np.sqrt(0.5), 0, -np.sqrt(0.5)])
    X = points(300)
    C = np.ones((4, 4))
    C[1] = [0.7, 1.3, 0.8, 1.5]
    D = ffd_deform(X, C, axis=axis, front=(0, 1, 0), left=(-1, 0, 0), t_range=(-0.2, 1.0)) - X
    np.testing.assert_allclose(D[:, [0, 2]], 0.0, atol=1e-15)
    assert np.abs(D[:, 1]).max() > 1e-3


def test_deformation_is_continuous_across_sides():
    # Points just in front of and just behind the axis move (nearly) alike: no tear.
    eps = 1e-9
    X = np.array([[0.1, eps, 0.5], [0.1, -eps, 0.5]])
    C = np.ones((4, 4))
    C[0], C[1] = 3.0, 0.2
    Y = ffd_deform(X, C, **UP)
    assert np.linalg.norm(Y[0] - Y[1]) < 1e-8


def test_factors_shapes_and_displacement():
    X = points(50)
    fa = ffd_factors(X, **UP)
    assert fa.basis.shape == (50, 4) and fa.parts.shape == (50, 4) and fa.directions.shape == (4, 3)
    # the parts add back up to the off-axis offset: front/back along y, left/right along -x
    np.testing.assert_allclose(fa.parts @ fa.directions, X * [1, 1, 0], atol=1e-15)
    C = np.random.default_rng(2).uniform(0.5, 1.5, (4, 4))
    np.testing.assert_allclose(X + ffd_displacement(fa, C), ffd_deform(X, C, **UP), atol=1e-15)
    np.testing.assert_array_equal(ffd_displacement(fa, np.ones((4, 4))), 0.0)
    assert ffd_factors(np.zeros((0, 3)), **UP).basis.shape == (0, 4)
    assert ffd_factors(X, n_controls=6, **UP).basis.shape == (50, 6)


def test_displacement_linear_map_is_applied_after():
    X = points(40)
    fa = ffd_factors(X, **UP)
    C = np.random.default_rng(3).uniform(0.5, 1.5, (4, 4))
    M = np.array([[0.0, -2.0, 0.0], [2.0, 0.0, 0.0], [0.0, 0.0, 2.0]])  # a rotation by 90 deg about z, scaled by 2
    np.testing.assert_allclose(ffd_displacement(fa, C, linear=M), ffd_displacement(fa, C) @ M.T, atol=1e-15)


def test_displacement_bad_input():
    fa = ffd_factors(points(5), **UP)
    with pytest.raises(TypeError, match="factors must be FFDFactors"):
        ffd_displacement((fa.basis, fa.parts), np.ones((4, 4)))
    with pytest.raises(ValueError, match=r"controls must have shape \(4, 4\)"):
        ffd_displacement(fa, np.ones((4, 5)))
    with pytest.raises(ValueError, match=r"linear must have shape \(3, 3\)"):
        ffd_displacement(fa, np.ones((4, 4)), linear=np.eye(2))
    assert isinstance(fa, FFDFactors)


def test_ffd_deform_bad_controls():
    with pytest.raises(ValueError, match=r"controls must have shape \(4, k\)"):
        ffd_deform(points(3), np.ones((3, 4)), **UP)
    with pytest.raises(ValueError, match="controls must be finite"):
        ffd_deform(points(3), np.full((4, 4), np.inf), **UP)
    with pytest.raises(ValueError, match=r"X must have shape \(k, 3\)"):
        ffd_deform(np.zeros((3, 2)), np.ones((4, 4)), **UP)

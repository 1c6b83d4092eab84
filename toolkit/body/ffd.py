"""B-spline free-form deformation of a body segment (de Aguiar et al. 2005, Sect. 5, Fig. 2).

Each segment carries four one-dimensional cubic B-spline *scaling curves* over the
bone-axis parameter ``t`` in [0, 1]: ``t`` is the vertex's coordinate along the bone axis
mapped linearly from the segment's extent along that axis (``t = 0`` at its end behind
the joint, ``t = 1`` at its far end; see ``Template.t_ranges``), clamped to [0, 1]. The curves are ordered
``(sagittal front, sagittal back, frontal left, frontal right)``; each has ``N`` control
values (N = 4 in the model), so a segment has ``controls`` of shape ``(4, N)``.

A vertex's offset from the bone axis is split into its *sagittal* component (along the
segment's front direction ``e_front``, in the plane of the bone axis and the front
direction) and its *frontal* component (along ``e_left``, in the plane of the bone axis
and the actor's left). The sagittal component is multiplied by the front curve where it
points to the front (> 0) and by the back curve where it points to the back (< 0); the
frontal component likewise by the left or the right curve:

``x' = a + c_front|back(t) * s * e_front + c_left|right(t) * f * e_left``

with ``a`` the vertex's foot point on the bone axis. Both sides agree where a component
is zero, so the deformation is continuous. All control values 1 is exactly the
identity.

The basis is a clamped uniform cubic B-spline (degree ``min(3, N - 1)``, knots clamped at
0 and 1, interior knots uniform), which is a partition of unity on [0, 1]. Since the
deformation is linear in the control values, :func:`ffd_factors` precomputes the fixed
part once per segment (basis, split offsets, directions) and :func:`ffd_displacement`
evaluates ``((basis @ (controls.T - 1)) * parts) @ directions``: three small products.
"""

from __future__ import annotations

from typing import Any, NamedTuple

import numpy as np
from scipy.interpolate import BSpline

from ..checks import check_array, check_int, check_points

__all__ = [
    "N_CURVES",
    "N_CONTROLS",
    "CURVE_NAMES",
    "bspline_knots",
    "bspline_basis",
    "AxisCoordinates",
    "axis_coordinates",
    "FFDFactors",
    "ffd_factors",
    "ffd_displacement",
    "ffd_deform",
]

N_CURVES = 4
N_CONTROLS = 4
CURVE_NAMES: tuple[str, ...] = ("sagittal_front", "sagittal_back", "frontal_left", "frontal_right")


def bspline_knots(n_controls: int = N_CONTROLS) -> tuple[np.ndarray, int]:
    """Clamped uniform knot vector on [0, 1] for ``n_controls`` control values.

    Returns
    -------
    knots : (n_controls + degree + 1,) float
    degree : int
        ``min(3, n_controls - 1)`` (cubic when there are at least 4 controls).
    """
    n = check_int(n_controls, name="n_controls", minimum=1)
    k = min(3, n - 1)
    interior = np.linspace(0.0, 1.0, n - k + 1)[1:-1]
    knots = np.concatenate([np.zeros(k + 1), interior, np.ones(k + 1)])
    return knots, k


def bspline_basis(t: Any, *, n_controls: int = N_CONTROLS) -> np.ndarray:
    """Values of the clamped uniform B-spline basis functions at ``t``.

    Parameters
    ----------
    t : (k,) float
        Curve parameters; values outside [0, 1] are clamped to it.
    n_controls : int, default 4
        Number of control values (basis functions).

    Returns
    -------
    (k, n_controls) float64
        ``B[i, j]`` = basis function j at ``t[i]``; every row sums to 1 (partition of
        unity) and is >= 0.
    """
    tt = check_array(t, name="t", shape=(None,))
    knots, k = bspline_knots(n_controls)
    if tt.size == 0:
        return np.zeros((0, int(n_controls)))
    tt = np.clip(tt, 0.0, 1.0)
    return BSpline.design_matrix(tt, knots, k, extrapolate=False).toarray()


class AxisCoordinates(NamedTuple):
    """A segment's vertices in bone-axis coordinates (see :func:`axis_coordinates`).

    Attributes
    ----------
    t : (n,) float
        Bone-axis parameter in [0, 1] (clamped).
    foot : (n, 3) float
        Foot point of each vertex on the bone axis, relative to the axis origin [m].
    sagittal : (n,) float
        Component of the off-axis offset along ``e_front`` [m] (> 0 in front).
    frontal : (n,) float
        Component of the off-axis offset along ``e_left`` [m] (> 0 on the left).
    """

    t: np.ndarray
    foot: np.ndarray
    sagittal: np.ndarray
    frontal: np.ndarray


def _frame(axis: Any, front: Any, left: Any) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    u = check_array(axis, name="axis", shape=(3,))
    f = check_array(front, name="front", shape=(3,))
    lv = check_array(left, name="left", shape=(3,))
    nu = np.linalg.norm(u)
    if nu == 0:
        raise ValueError("axis must be a non-zero vector")
    u = u / nu
    f = f - (f @ u) * u
    nf = np.linalg.norm(f)
    if nf < 1e-9:
        raise ValueError("front must not be parallel to axis")
    f = f / nf
    # Gram-Schmidt keeps e_left on the side the caller names, whichever way the axis points.
    lv = lv - (lv @ u) * u - (lv @ f) * f
    nl = np.linalg.norm(lv)
    if nl < 1e-9:
        raise ValueError("left must not lie in the plane of axis and front")
    return u, f, lv / nl


def axis_coordinates(X: Any, *, axis: Any, front: Any, left: Any, t_range: tuple[float, float]) -> AxisCoordinates:
    """Split offsets from a bone axis into axial, sagittal and frontal components.

    Parameters
    ----------
    X : (n, 3) float
        Vertex offsets from the axis origin (the segment's joint) [m].
    axis : (3,) float
        Bone axis direction (need not be unit).
    front : (3,) float
        The segment's front direction ``e_front``; only its part perpendicular to
        ``axis`` is used.
    left : (3,) float
        The segment's left direction ``e_left``; only its part perpendicular to ``axis``
        and ``e_front`` is used.
    t_range : (float, float)
        Axial distances [m] from the origin that map to ``t = 0`` and ``t = 1``.

    Returns
    -------
    AxisCoordinates
    """
    Xc = check_points(X, name="X")
    u, f, left = _frame(axis, front, left)
    h0, h1 = (float(v) for v in t_range)
    if not (np.isfinite(h0) and np.isfinite(h1)) or h1 <= h0:
        raise ValueError(f"t_range must be two finite values with t_range[1] > t_range[0], got {t_range!r}")
    h = Xc @ u
    foot = h[:, None] * u
    d = Xc - foot
    return AxisCoordinates(t=np.clip((h - h0) / (h1 - h0), 0.0, 1.0), foot=foot, sagittal=d @ f, frontal=d @ left)


class FFDFactors(NamedTuple):
    """The fixed part of one segment's free-form deformation (see :func:`ffd_factors`).

    Attributes
    ----------
    basis : (n, N) float
        B-spline basis at each vertex's ``t`` (rows sum to 1).
    parts : (n, 4) float
        The off-axis components each curve scales: ``(max(s, 0), min(s, 0), max(f, 0),
        min(f, 0))`` with ``s`` sagittal and ``f`` frontal [m].
    directions : (4, 3) float
        The direction each curve moves along: ``(e_front, e_front, e_left, e_left)``.
    """

    basis: np.ndarray
    parts: np.ndarray
    directions: np.ndarray


def ffd_factors(X: Any, *, axis: Any, front: Any, left: Any, t_range: tuple[float, float], n_controls: int = N_CONTROLS) -> FFDFactors:
    """Precompute what a segment's deformation needs besides the control values.

    Parameters
    ----------
    X : (n, 3) float
        Rest offsets of the segment's vertices from its joint [m].
    axis, front, left, t_range
        As in :func:`axis_coordinates`.
    n_controls : int, default 4
        Control values per curve.

    Returns
    -------
    FFDFactors
    """
    Xc = check_points(X, name="X")
    u, f, lv = _frame(axis, front, left)
    ac = axis_coordinates(Xc, axis=u, front=f, left=lv, t_range=t_range)
    s, fr = ac.sagittal, ac.frontal
    parts = np.column_stack([np.maximum(s, 0), np.minimum(s, 0), np.maximum(fr, 0), np.minimum(fr, 0)])
    return FFDFactors(basis=bspline_basis(ac.t, n_controls=n_controls), parts=parts, directions=np.stack([f, f, lv, lv]))


def ffd_displacement(factors: FFDFactors, controls: Any, *, linear: Any = None) -> np.ndarray:
    """Displacement of each vertex by the scaling curves, optionally mapped linearly.

    ``D = ((basis @ (controls.T - 1)) * parts) @ directions``: vertex i moves by
    ``(c_k(t_i) - 1)`` times the part of its offset that curve k scales, along that
    curve's direction. All-ones controls give exactly zero.

    Parameters
    ----------
    factors : FFDFactors
        From :func:`ffd_factors`.
    controls : (4, N) float
        Control values (curves: sagittal front, sagittal back, frontal left, frontal right).
    linear : (3, 3) float, optional
        A linear map ``M`` applied to the displacements (``D @ M.T``), folded into the
        small direction matrix: the body model passes its scaled rotation here.

    Returns
    -------
    (n, 3) float64
        Displacements [m].
    """
    if not isinstance(factors, FFDFactors):
        raise TypeError(f"factors must be FFDFactors, got {type(factors).__name__}")
    C = check_array(controls, name="controls", shape=(N_CURVES, factors.basis.shape[1]))
    M = np.eye(3) if linear is None else check_array(linear, name="linear", shape=(3, 3))
    return _displacement(factors, C, M)


def _displacement(factors: FFDFactors, C: np.ndarray, M: np.ndarray) -> np.ndarray:
    # The formula of ffd_displacement without its input checks, for the body model's
    # inner loop (which checks its shape once per evaluation).
    return ((factors.basis @ (C.T - 1.0)) * factors.parts) @ (factors.directions @ M.T)


def ffd_deform(
    X: Any, controls: Any, *, axis: Any, front: Any, left: Any, t_range: tuple[float, float]
) -> np.ndarray:
    """Deform a segment's rest offsets by its four scaling curves.

    Parameters
    ----------
    X : (n, 3) float
        Rest offsets of the vertices from the segment's joint [m].
    controls : (4, N) float
        Control values, curves ordered (sagittal front, sagittal back, frontal left,
        frontal right).
    axis, front, left, t_range
        As in :func:`axis_coordinates`.

    Returns
    -------
    (n, 3) float64
        Deformed offsets [m]. All-ones controls return ``X`` unchanged.
    """
    Xc = check_points(X, name="X")
    C = check_array(controls, name="controls", shape=(N_CURVES, None))
    if C.shape[1] < 1:
        raise ValueError("controls must have at least one control value per curve")
    factors = ffd_factors(Xc, axis=axis, front=front, left=left, t_range=t_range, n_controls=C.shape[1])
    return Xc + ffd_displacement(factors, C)

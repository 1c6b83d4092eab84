"""Triangle distortion kappa of Eq. 5 (Sect. 7.2, the term E_D of the seed energy).

``kappa = (a^2 + b^2 + c^2) / (4 sqrt(3) A) - 1`` per triangle (0 for an equilateral
one, ``inf`` for a degenerate one, see :func:`toolkit.mesh.degenerate_faces`) and its
mean over the triangles at each vertex. Data form as :mod:`toolkit.mesh.quantities`.
"""

from __future__ import annotations

from typing import Any

import numpy as np
import scipy.sparse as sp

from ..checks import check_mesh
from .quantities import _double_areas, degenerate_faces

__all__ = ["triangle_distortion", "vertex_distortion"]


def triangle_distortion(V: Any, F: Any) -> np.ndarray:
    """Triangle distortion kappa of Eq. 5: ``(a^2 + b^2 + c^2) / (4 sqrt(3) A) - 1``.

    ``a, b, c`` are the edge lengths and ``A`` the area. kappa is 0 for an equilateral
    triangle, positive otherwise, scale and rotation invariant, and grows without bound
    as the triangle degenerates; a triangle of zero area (collinear or repeated
    corners, see :func:`degenerate_faces`) gets ``inf``.

    Parameters
    ----------
    V : (n, 3) float
        Vertex positions [m].
    F : (m, 3) int
        Triangle indices.

    Returns
    -------
    (m,) float64
        kappa, dimensionless, in ``[0, inf]``.
    """
    V, F = check_mesh(V, F, allow_empty=True)
    if len(F) == 0:
        return np.zeros(0)
    e = V[F[:, [1, 2, 0]]] - V[F]
    sq = np.einsum("mij,mij->m", e, e)
    area = 0.5 * _double_areas(V, F)
    deg = degenerate_faces(V, F)
    with np.errstate(divide="ignore", invalid="ignore"):
        kappa = sq / (4.0 * np.sqrt(3.0) * area) - 1.0
    kappa[deg] = np.inf
    # rounding can leave an equilateral triangle a hair below 0
    return np.maximum(kappa, 0.0)


def vertex_distortion(V: Any, F: Any) -> np.ndarray:
    """Per-vertex distortion: the mean kappa (Eq. 5) over the triangles at each vertex.

    This is E_D of Sect. 7.2. A vertex that no triangle references gets 0 (nothing
    around it is distorted); a vertex on a degenerate triangle gets ``inf``.

    Parameters
    ----------
    V : (n, 3) float
        Vertex positions [m].
    F : (m, 3) int
        Triangle indices.

    Returns
    -------
    (n,) float64
        Mean kappa, dimensionless.
    """
    V, F = check_mesh(V, F, allow_empty=True)
    n = len(V)
    kappa = triangle_distortion(V, F)
    if len(F) == 0:
        return np.zeros(n)
    # A face counts once per distinct corner (a face repeating an index is degenerate
    # anyway and already makes its vertices inf).
    rows = F.ravel()
    cols = np.repeat(np.arange(len(F)), 3)
    inc = sp.coo_matrix((np.ones(rows.size), (rows, cols)), shape=(n, len(F))).tocsr()
    inc.data[:] = 1.0  # duplicates summed by tocsr
    count = np.asarray(inc.sum(axis=1)).ravel()
    finite = np.isfinite(kappa)
    total = inc @ np.where(finite, kappa, 0.0)
    has_inf = (inc @ (~finite).astype(np.float64)) > 0
    out = np.zeros(n)
    used = count > 0
    out[used] = total[used] / count[used]
    out[has_inf] = np.inf
    return out

"""Discrete Laplacians and the Laplace interpolation of Sect. 7.3 (Eqs. 6-11).

Meshes are ``(V, F)`` arrays: V ``(n, 3)`` float64 [m], F ``(m, 3)`` int64.

Sign convention: **every Laplacian returned here is positive semi-definite**, i.e.
positive on the diagonal and non-positive off it, as the umbrella operator of Eq. 7
(``valence(i)`` on the diagonal, ``-1`` per neighbour). libigl's ``igl.cotmatrix``
is negative semi-definite; :func:`cotangent_laplacian` returns its negation so that
the two operators are interchangeable. Both are symmetric and annihilate constants
(``L @ 1 = 0``).

Laplace interpolation deforms a vertex region so that chosen vertices reach
displaced positions ``v_i + r_i`` in the least-squares sense while the region
boundary stays where it is (Eq. 8): it minimizes
``|| L_P (x - x_ref) ||^2 + sum_i w_i^2 || x_i - d_i ||^2`` over the positions ``x``
of the region and its held boundary, with one Laplacian row per *inner* vertex
(set ``P``) and one constraint row per held boundary vertex and per displaced vertex
(Eqs. 9-10). The normal equations ``(L^T L + K^T K) x = L^T L x_ref + K^T d``
(Eq. 11) are factored once (``scipy.sparse.linalg.splu``) and solved for the three
coordinates and for any number of displacement sets.

``detail="keep"`` (default) uses ``x_ref`` = the undeformed positions, i.e. the
Laplacian of the *displacement* is minimized (Laplacian editing, the paper's
reference [10]): a curved region keeps its shape and only bends to meet the
constraints. ``detail="flatten"`` is the literal Eq. 6 ``L v = 0`` (``x_ref`` = 0):
the region becomes a membrane spanned by the boundary and the constraints, which
reproduces linear fields exactly but erases the region's own shape.
"""

from __future__ import annotations

from typing import Any, NamedTuple

import igl
import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as spla

from .checks import (
    check_array,
    check_choice,
    check_mesh,
    check_positive,
    check_vertex_mask,
)
from .mesh import degenerate_faces, subset_boundary, vertex_adjacency

__all__ = [
    "cotangent_laplacian",
    "umbrella_laplacian",
    "LaplaceInterpolator",
    "laplace_interpolate",
    "LAPLACIANS",
]

LAPLACIANS = ("umbrella", "cotangent")


def cotangent_laplacian(V: Any, F: Any) -> sp.csr_matrix:
    """The cotangent Laplacian, positive semi-definite.

    ``L[i, j] = -(cot a_ij + cot b_ij) / 2`` for every edge ``(i, j)`` (``a_ij``,
    ``b_ij`` the angles opposite the edge) and ``L[i, i] = -sum_j L[i, j]``. This is
    ``-igl.cotmatrix(V, F)``: libigl's matrix is negative semi-definite, ours has the
    sign of the umbrella operator of Eq. 7. No mass matrix is applied.

    Parameters
    ----------
    V : (n, 3) float
        Vertex positions [m].
    F : (m, 3) int
        Triangles.

    Returns
    -------
    (n, n) scipy.sparse.csr_matrix of float64
        Symmetric, rows summing to zero, dimensionless (invariant under scaling of V).

    Raises
    ------
    ValueError
        If a face is degenerate (zero area, :func:`toolkit.mesh.degenerate_faces`):
        its cotangents are infinite. The umbrella Laplacian has no such limit.
    """
    V, F = check_mesh(V, F, allow_empty=True)
    n = len(V)
    if len(F) == 0:
        return sp.csr_matrix((n, n))
    bad = degenerate_faces(V, F)
    if bad.any():
        raise ValueError(
            f"F has {int(bad.sum())} degenerate (zero-area) face(s), first {int(np.flatnonzero(bad)[0])}: "
            "their cotangent weights are infinite; remove them or use the umbrella Laplacian"
        )
    L = -igl.cotmatrix(V, F)
    return sp.csr_matrix(L)


def umbrella_laplacian(F: Any, n_vertices: int) -> sp.csr_matrix:
    """The umbrella (graph) Laplacian of Eq. 7, positive semi-definite.

    ``L[i, i] = valence(i)`` (number of distinct edge neighbours), ``L[i, j] = -1``
    for every neighbour ``j`` of ``i``, 0 otherwise. Vertices in no triangle get an
    all-zero row.

    Parameters
    ----------
    F : (m, 3) int
        Triangles.
    n_vertices : int
        Number of vertices ``n`` (vertices beyond ``F.max()`` are isolated).

    Returns
    -------
    (n, n) scipy.sparse.csr_matrix of float64
        Symmetric, integer-valued, rows summing to zero.
    """
    A = sp.csr_matrix(vertex_adjacency(F, n_vertices), dtype=np.float64)
    valence = np.asarray(A.sum(axis=1)).ravel()
    return sp.csr_matrix(sp.diags(valence) - A)


def _laplacian(V: np.ndarray, F: np.ndarray, kind: str) -> sp.csr_matrix:
    if kind == "umbrella":
        return umbrella_laplacian(F, len(V))
    return cotangent_laplacian(V, F)


def _index_set(x: Any, n: int, *, name: str) -> np.ndarray:
    """A vertex subset given as an ``(n,)`` bool mask or as integer indices, as a mask."""
    raw = np.asarray(x)
    if raw.dtype == bool:
        return check_vertex_mask(raw, n, name=name)
    idx = check_array(raw, name=name, shape=(None,), dtype=np.int64)
    if idx.size and (idx.min() < 0 or idx.max() >= n):
        raise ValueError(f"{name} indices must lie in [0, {n}), got range [{idx.min()}, {idx.max()}]")
    if len(np.unique(idx)) != len(idx):
        raise ValueError(f"{name} must not repeat vertex indices")
    mask = np.zeros(n, dtype=bool)
    mask[idx] = True
    return mask


class InterpolationSets(NamedTuple):
    """The vertex sets of one Laplace interpolation (indices into the mesh's vertices).

    Attributes
    ----------
    domain : (k,) int64
        Every vertex whose position is solved for (inner plus held), increasing.
    inner : (p,) int64
        Vertices that carry a Laplacian row (Eq. 7 "inner vertex").
    held : (b,) int64
        Boundary vertices held at their position by a constraint row (Eq. 9).
    constrained : (c,) int64
        Vertices with a displacement constraint, increasing: the row order of the
        ``displacements`` passed to :meth:`LaplaceInterpolator.solve`.
    """

    domain: np.ndarray
    inner: np.ndarray
    held: np.ndarray
    constrained: np.ndarray


class LaplaceInterpolator:
    """Laplace interpolation of a vertex region (Sect. 7.3), factored once.

    Parameters
    ----------
    V : (n, 3) float
        Vertex positions before deformation [m].
    F : (m, 3) int
        Triangles.
    region : (n,) bool or (k,) int
        The vertices allowed to move (a patch of :func:`toolkit.regions.grow_regions`).
    constrained : (n,) bool or (c,) int
        Vertices of ``region`` that get a displacement constraint (the seeds). Their
        displacements are passed to :meth:`solve` in increasing vertex order.
    weight : float or (c,) float, default 10.0
        Constraint weight ``w_i`` of the displacement constraints (Eq. 9). Dimensionless,
        relative to the Laplacian rows; larger values make the solution meet the
        displacements more closely.
    boundary_weight : float, default 100.0
        Constraint weight of the held boundary vertices.
    laplacian : {'umbrella', 'cotangent'}, default 'umbrella'
        The operator of Eq. 7, or the cotangent Laplacian of ``V``.
    boundary : {'outer', 'inner'}, default 'outer'
        Which vertices are held. ``'outer'``: the one-ring of vertices outside
        ``region`` adjacent to it, so every region vertex may move. ``'inner'``: the
        region vertices that have a neighbour outside the region (the paper's reading
        of Eqs. 7 and 9); they keep their position (up to the soft weight).
    detail : {'keep', 'flatten'}, default 'keep'
        ``'keep'`` minimizes the Laplacian of the displacement (the region keeps its
        shape); ``'flatten'`` solves the literal ``L v = 0`` of Eq. 6. See the module
        docstring.
    hard : bool, default False
        Meet the held boundary and the displacement constraints exactly, minimizing
        the Laplacian energy over the other vertices only (``igl.min_quad_with_fixed``);
        the weights are then unused.

    Raises
    ------
    ValueError
        If ``constrained`` is not a subset of ``region``, or the problem has no
        held or constrained vertex (the Laplacian alone is singular).

    Notes
    -----
    Region vertices on an open border of the mesh (and isolated vertices) have no
    complete one-ring: they count as boundary vertices (held) in either mode. A
    constrained vertex is never held: it is pulled to its displaced position instead.
    The sets actually used are in :attr:`sets`.
    """

    def __init__(
        self,
        V: Any,
        F: Any,
        region: Any,
        constrained: Any,
        *,
        weight: Any = 10.0,
        boundary_weight: float = 100.0,
        laplacian: str = "umbrella",
        boundary: str = "outer",
        detail: str = "keep",
        hard: bool = False,
    ) -> None:
        V, F = check_mesh(V, F)
        n = len(V)
        kind = check_choice(laplacian, LAPLACIANS, name="laplacian")
        boundary = check_choice(boundary, ("outer", "inner"), name="boundary")
        detail = check_choice(detail, ("keep", "flatten"), name="detail")
        region_m = _index_set(region, n, name="region")
        con_m = _index_set(constrained, n, name="constrained")
        if np.any(con_m & ~region_m):
            raise ValueError(f"constrained must be a subset of region, {int(np.count_nonzero(con_m & ~region_m))} vertex(es) lie outside it")
        bw = check_positive(boundary_weight, name="boundary_weight")
        n_con = int(np.count_nonzero(con_m))
        w = check_array(weight, name="weight")
        if w.ndim == 0:
            w = np.full(n_con, float(w))
        elif w.shape != (n_con,):
            raise ValueError(f"weight must be a scalar or have shape ({n_con},) (one per constrained vertex), got {w.shape}")
        if np.any(w <= 0):
            raise ValueError("weight must be > 0")

        Lfull = _laplacian(V, F, kind)
        # the graph, not L's pattern: a cotangent weight can vanish on a real edge
        adj = sp.csr_matrix(vertex_adjacency(F, n), dtype=np.float64)
        # Vertices on an open border of the mesh have an incomplete one-ring: they are
        # boundary vertices of any region that contains them (Eq. 9), never inner ones.
        border_m = np.zeros(n, dtype=bool)
        if len(F):
            border_m[igl.boundary_facets(F)[0].ravel()] = True
        border_m |= np.asarray(adj.sum(axis=1)).ravel() == 0  # isolated vertices: no Laplacian row either
        if boundary == "outer":
            edge_m = ((adj @ region_m.astype(np.float64)) > 0) & ~region_m
            inner_m = region_m & ~border_m
        else:
            edge_m = subset_boundary(F, region_m)
            inner_m = region_m & ~edge_m & ~border_m
        # A constrained vertex is pulled to its target rather than held.
        held_m = (edge_m | (region_m & border_m)) & ~con_m & ~inner_m
        domain_m = inner_m | held_m | con_m
        if not np.any(held_m) and n_con == 0:
            raise ValueError("the region has no held boundary vertex and no constrained vertex: the Laplace problem is singular")

        self._n = n
        self._V = V
        self._hard = bool(hard)
        self.sets = InterpolationSets(
            domain=np.flatnonzero(domain_m),
            inner=np.flatnonzero(inner_m),
            held=np.flatnonzero(held_m),
            constrained=np.flatnonzero(con_m),
        )
        dom = self.sets.domain
        local = np.full(n, -1, dtype=np.int64)
        local[dom] = np.arange(len(dom))
        # Laplacian rows of the inner vertices, restricted to the domain's columns; the
        # inner vertices' neighbours all lie in the domain by construction.
        Lp = sp.csr_matrix(Lfull[self.sets.inner][:, dom])
        Q = sp.csr_matrix(Lp.T @ Lp)
        x_ref = V[dom] if detail == "keep" else np.zeros((len(dom), 3))
        self._lap_rhs = Q @ x_ref
        self._held_local = local[self.sets.held]
        self._con_local = local[self.sets.constrained]
        if self._hard:
            self._Q = sp.csc_matrix(Q)
            self._known = np.concatenate([self._held_local, self._con_local])
            self._lu = None
        else:
            kdiag = np.zeros(len(dom))
            np.add.at(kdiag, self._held_local, bw**2)
            np.add.at(kdiag, self._con_local, w**2)
            self._kdiag = kdiag
            self._bw2 = bw**2
            self._w2 = w**2
            N = sp.csc_matrix(Q + sp.diags(kdiag))
            self._lu = spla.splu(N)

    @property
    def n_vertices(self) -> int:
        return self._n

    def solve(self, displacements: Any) -> np.ndarray:
        """New vertex positions for one set of constraint displacements.

        Parameters
        ----------
        displacements : (c, 3) float
            Displacement vectors ``r_i`` [m] of the constrained vertices, in increasing
            vertex order (``self.sets.constrained``).

        Returns
        -------
        (n, 3) float64
            All vertex positions [m]; vertices outside the domain are unchanged.
        """
        c = len(self.sets.constrained)
        r = check_array(displacements, name="displacements", shape=(c, 3))
        V = self._V
        dom = self.sets.domain
        targets = V[self.sets.constrained] + r
        out = V.copy()
        if self._hard:
            Y = np.concatenate([V[self.sets.held], targets])
            if len(self._known) == len(dom):
                x = np.empty((len(dom), 3))
                x[self._known] = Y
            else:
                x = igl.min_quad_with_fixed(self._Q, -self._lap_rhs, self._known, Y, pd=True)
        else:
            rhs = self._lap_rhs.copy()
            np.add.at(rhs, self._held_local, self._bw2 * V[self.sets.held])
            np.add.at(rhs, self._con_local, self._w2[:, None] * targets)
            if self._lu is None:  # pragma: no cover - set in __init__ whenever not hard
                raise RuntimeError("LaplaceInterpolator: no factorization")
            x = self._lu.solve(rhs)
        out[dom] = x
        return out


def laplace_interpolate(V: Any, F: Any, region: Any, constrained: Any, displacements: Any, **options: Any) -> np.ndarray:
    """One-shot Laplace interpolation; see :class:`LaplaceInterpolator` for the options.

    Parameters
    ----------
    V, F, region, constrained
        As :class:`LaplaceInterpolator`.
    displacements : (c, 3) float
        As :meth:`LaplaceInterpolator.solve`.

    Returns
    -------
    (n, 3) float64
        The deformed positions [m].
    """
    return LaplaceInterpolator(V, F, region, constrained, **options).solve(displacements)

"""Mesh quantities: areas, normals, adjacency, region boundaries, displacement, occupancy.

Data form: vertices ``V`` ``(n, 3)`` float64 [m], faces ``F`` ``(m, 3)`` int64 indices
into ``V``, counter-clockwise seen from outside (so the right-hand normal of a face
points out of the body). Every function returns new arrays and never modifies its
inputs.

Implements the mesh quantities the paper's Sect. 7 builds on: displacement of
vertices along their normals (Sect. 7.2), and the boundary of a vertex region
(Sect. 7.3, the vertices held fixed by the Laplace interpolation). The triangle
distortion of Eq. 5 is :mod:`toolkit.mesh.distortion`, mesh files
:mod:`toolkit.mesh.io`.

Degenerate input: a *degenerate face* has (numerically) zero area, which includes a
face that repeats a vertex index. :func:`degenerate_faces` finds them;
:func:`per_vertex_normals` raises where a vertex has no face with a defined normal
(unless told to return zeros there).
"""

from __future__ import annotations

from typing import Any, NamedTuple

import igl
import numpy as np
import scipy.sparse as sp

from ..checks import check_array, check_choice, check_faces, check_int, check_mesh, check_positive, check_vertex_mask, check_vertex_values

__all__ = [
    "DEGENERATE_TOL",
    "exposed_vertices",
    "Mesh",
    "per_vertex_normals",
    "face_normals",
    "face_areas",
    "degenerate_faces",
    "vertex_adjacency",
    "vertex_neighbors",
    "subset_boundary",
    "displace_along_normals",
    "icosphere",
]

#: Faces with ``2 * area <= DEGENERATE_TOL * (longest edge)^2`` count as degenerate.
DEGENERATE_TOL = 1e-12


class Mesh(NamedTuple):
    """A triangle mesh as arrays.

    Attributes
    ----------
    V : (n, 3) float64
        Vertex positions [m].
    F : (m, 3) int64
        Triangle indices, counter-clockwise seen from outside.
    """

    V: np.ndarray
    F: np.ndarray


def _cross(V: np.ndarray, F: np.ndarray) -> np.ndarray:
    """Unnormalized face normals ``(m, 3)``: ``(v1 - v0) x (v2 - v0)`` (= 2 A n)."""
    return np.cross(V[F[:, 1]] - V[F[:, 0]], V[F[:, 2]] - V[F[:, 0]])


def _double_areas(V: np.ndarray, F: np.ndarray) -> np.ndarray:
    """Twice the area of each face ``(m,)`` (checked input)."""
    return np.linalg.norm(_cross(V, F), axis=1)


def face_normals(V: Any, F: Any) -> np.ndarray:
    """Unit outward normal of each triangle (the right-hand normal of its winding).

    Parameters
    ----------
    V : (n, 3) float
        Vertex positions [m].
    F : (m, 3) int
        Triangle indices, counter-clockwise seen from outside.

    Returns
    -------
    (m, 3) float64
        Unit normals; zero for a degenerate face (zero area).
    """
    V, F = check_mesh(V, F, allow_empty=True)
    n = _cross(V, F)
    ln = np.linalg.norm(n, axis=1, keepdims=True)
    return np.divide(n, ln, out=np.zeros_like(n), where=ln > 0)


def face_areas(V: Any, F: Any) -> np.ndarray:
    """Area of each triangle.

    Parameters
    ----------
    V : (n, 3) float
        Vertex positions [m].
    F : (m, 3) int
        Triangle indices.

    Returns
    -------
    (m,) float64
        Areas [m^2].
    """
    V, F = check_mesh(V, F, allow_empty=True)
    return 0.5 * _double_areas(V, F)


def degenerate_faces(V: Any, F: Any, *, tol: float = DEGENERATE_TOL) -> np.ndarray:
    """Which triangles are degenerate (zero area, collinear or repeated corners).

    A face is degenerate when ``2 A <= tol * L^2`` with ``L`` its longest edge, a
    scale-free test (``tol`` is the relative size of its smallest height), or when it
    repeats a vertex index.

    Parameters
    ----------
    V : (n, 3) float
        Vertex positions [m].
    F : (m, 3) int
        Triangle indices.
    tol : float, default 1e-12
        Relative tolerance, >= 0.

    Returns
    -------
    (m,) bool
    """
    V, F = check_mesh(V, F, allow_empty=True)
    tol = float(check_array(tol, name="tol", shape=()))
    if tol < 0:
        raise ValueError(f"tol must be >= 0, got {tol!r}")
    if len(F) == 0:
        return np.zeros(0, dtype=bool)
    double_area = _double_areas(V, F)
    e = V[F[:, [1, 2, 0]]] - V[F]
    longest2 = np.max(np.einsum("mij,mij->mi", e, e), axis=1)
    repeated = (F[:, 0] == F[:, 1]) | (F[:, 1] == F[:, 2]) | (F[:, 2] == F[:, 0])
    return repeated | (double_area <= tol * longest2)


def per_vertex_normals(V: Any, F: Any, *, isolated: str = "zero", degenerate: str = "raise") -> np.ndarray:
    """Angle-weighted unit vertex normals (libigl ``per_vertex_normals``, angle weighting).

    Each vertex normal is the sum of the unit normals of its faces weighted by the
    face's interior angle at the vertex, normalized. Face normals follow the winding
    (right-hand rule), so with counter-clockwise faces seen from outside the normals
    point outwards.

    Parameters
    ----------
    V : (n, 3) float
        Vertex positions [m].
    F : (m, 3) int
        Triangle indices.
    isolated : {'zero', 'raise'}, default 'zero'
        What a vertex that no face references gets: a zero vector, or a ValueError.
    degenerate : {'raise', 'zero'}, default 'raise'
        What a referenced vertex gets whose normal is undefined (all its faces are
        degenerate, or their normals cancel): a ValueError naming the vertices, or a
        zero vector.

    Returns
    -------
    (n, 3) float64
        Unit normals (zero rows only where allowed above).
    """
    V, F = check_mesh(V, F, allow_empty=True)
    check_choice(isolated, ("zero", "raise"), name="isolated")
    check_choice(degenerate, ("raise", "zero"), name="degenerate")
    n = len(V)
    referenced = np.zeros(n, dtype=bool)
    referenced[F.ravel()] = True
    if not referenced.all() and isolated == "raise":
        idx = np.flatnonzero(~referenced)
        raise ValueError(f"V has {idx.size} vertex(es) that no face of F references (first: {idx[:5].tolist()})")
    if len(F) == 0:
        return np.zeros((n, 3))
    N = igl.per_vertex_normals(V, F, igl.PerVertexNormalsWeightingType.PER_VERTEX_NORMALS_WEIGHTING_TYPE_ANGLE)
    N = np.array(N, dtype=np.float64, copy=True)
    bad = ~np.all(np.isfinite(N), axis=1) | (np.linalg.norm(N, axis=1) < 0.5)
    undefined = bad & referenced
    if undefined.any() and degenerate == "raise":
        idx = np.flatnonzero(undefined)
        raise ValueError(
            f"F: the normal of {idx.size} vertex(es) is undefined (their faces are degenerate, zero area, "
            f"or cancel), first: {idx[:5].tolist()}; see degenerate_faces"
        )
    N[bad] = 0.0
    return N


def vertex_adjacency(F: Any, n_vertices: int) -> sp.csr_matrix:
    """Vertex adjacency of a triangle mesh (libigl ``adjacency_matrix``).

    Parameters
    ----------
    F : (m, 3) int
        Triangle indices.
    n_vertices : int
        Number of vertices ``n`` (vertices no face references have no neighbours).

    Returns
    -------
    (n, n) scipy.sparse.csr_matrix of bool
        Symmetric; ``A[i, j]`` is True iff an edge joins ``i`` and ``j`` (``i != j``).
    """
    n = check_int(n_vertices, name="n_vertices", minimum=0)
    F = check_faces(F, n)
    if len(F) == 0:
        return sp.csr_matrix((n, n), dtype=bool)
    A = igl.adjacency_matrix(F).tocoo()
    keep = A.row != A.col  # a face repeating an index would add a self-loop
    A = sp.coo_matrix((np.ones(int(keep.sum()), dtype=bool), (A.row[keep], A.col[keep])), shape=(n, n))
    return A.tocsr()


def vertex_neighbors(F: Any, n_vertices: int) -> list[np.ndarray]:
    """The one-ring of every vertex.

    Parameters
    ----------
    F : (m, 3) int
        Triangle indices.
    n_vertices : int
        Number of vertices ``n``.

    Returns
    -------
    list of n (k_i,) int64 arrays
        Sorted neighbour indices of each vertex (empty for an isolated vertex).
    """
    A = vertex_adjacency(F, n_vertices)
    A.sort_indices()
    idx = A.indices.astype(np.int64)
    return [idx[A.indptr[i] : A.indptr[i + 1]] for i in range(A.shape[0])]


def subset_boundary(F: Any, mask: Any) -> np.ndarray:
    """Vertices of a subset that have a neighbour outside it.

    Parameters
    ----------
    F : (m, 3) int
        Triangle indices.
    mask : (n,) bool
        The subset; its length fixes the number of vertices ``n``.

    Returns
    -------
    (n,) bool
        True for vertices in ``mask`` with at least one edge to a vertex not in
        ``mask`` (the ring held fixed in the Laplace interpolation of Sect. 7.3).
    """
    raw = np.asarray(mask)
    if raw.ndim != 1:
        raise ValueError(f"mask must have shape (n,), got {raw.shape}")
    m = check_vertex_mask(raw, raw.shape[0], name="mask")
    A = vertex_adjacency(F, m.size)
    outside_neighbours = A @ (~m).astype(np.int64)
    return m & (outside_neighbours > 0)


def displace_along_normals(V: Any, F: Any, amounts: Any, *, normals: Any = None) -> np.ndarray:
    """Move every vertex along its normal: ``V + amounts[:, None] * N``.

    Parameters
    ----------
    V : (n, 3) float
        Vertex positions [m].
    F : (m, 3) int
        Triangle indices (used for the normals when ``normals`` is None).
    amounts : (n,) float
        Signed displacement of each vertex [m]; positive is outwards (along the normal).
    normals : (n, 3) float, optional
        Unit normals to use; default :func:`per_vertex_normals` of ``(V, F)``.

    Returns
    -------
    (n, 3) float64
        The displaced vertices.
    """
    V, F = check_mesh(V, F, allow_empty=True)
    d = check_vertex_values(amounts, len(V), name="amounts")
    if normals is None:
        N = per_vertex_normals(V, F)
    else:
        N = check_vertex_values(normals, len(V), name="normals", columns=3)
    return V + d[:, None] * N


def exposed_vertices(V: Any, F: Any, *, labels: Any = None) -> np.ndarray:
    """Vertices of a segmented mesh that lie outside every *other* component.

    The body model's segments are closed meshes that overlap at the joints; a vertex
    of one segment inside another segment's shell is not on the body's outer surface,
    and no camera can see it. Occupancy is Open3D's ``RaycastingScene.compute_occupancy``
    (ray parity), so every component other than the vertex's own must be closed.

    Parameters
    ----------
    V : (n, 3) float
        Vertex positions [m].
    F : (m, 3) int
        Triangles of all components.
    labels : (n,) int, optional
        Component of each vertex (e.g. the body model's ``vertex_segment``); default the
        connected components of ``F`` (``igl.vertex_components``).

    Returns
    -------
    (n,) bool
        True where the vertex is not inside any other component.
    """
    import open3d as o3d

    from ..render.raycast import raycasting_scene

    V, F = check_mesh(V, F)
    if labels is None:
        lab = np.asarray(igl.vertex_components(F), dtype=np.int64)
        if len(lab) < len(V):  # isolated trailing vertices have no face
            lab = np.concatenate([lab, np.arange(len(lab), len(V)) + lab.max(initial=-1) + 1])
    else:
        lab = check_array(labels, name="labels", shape=(len(V),), dtype=np.int64)
    face_lab = lab[F[:, 0]]
    out = np.ones(len(V), dtype=bool)
    groups = np.unique(lab)
    if len(groups) < 2:
        return out
    for g in groups:
        others = F[face_lab != g]
        if len(others) == 0:
            continue
        scene = raycasting_scene(V, others)
        idx = np.flatnonzero(lab == g)
        occ = scene.compute_occupancy(o3d.core.Tensor(V[idx].astype(np.float32))).numpy()
        out[idx] = occ < 0.5
    return out


def icosphere(subdivisions: int = 2, radius: float = 1.0, *, centre: Any = (0.0, 0.0, 0.0)) -> Mesh:
    """A geodesic sphere: Open3D's icosahedron, midpoint-subdivided, pushed onto the sphere.

    Parameters
    ----------
    subdivisions : int, default 2
        Midpoint subdivisions, >= 0; the mesh has ``20 * 4**subdivisions`` triangles
        and ``10 * 4**subdivisions + 2`` vertices.
    radius : float, default 1.0
        Sphere radius [m], > 0.
    centre : (3,) float
        Sphere centre [m].

    Returns
    -------
    Mesh
        ``V`` on the sphere, ``F`` counter-clockwise seen from outside.
    """
    import open3d as o3d

    s = check_int(subdivisions, name="subdivisions", minimum=0, maximum=8)
    r = check_positive(radius, name="radius")
    c = check_array(centre, name="centre", shape=(3,))
    m = o3d.geometry.TriangleMesh.create_icosahedron(radius=1.0)
    if s:
        m = m.subdivide_midpoint(number_of_iterations=s)
    V = np.asarray(m.vertices, dtype=np.float64)
    V = V / np.linalg.norm(V, axis=1, keepdims=True) * r + c
    F = np.asarray(m.triangles, dtype=np.int64).copy()
    return Mesh(V, F)

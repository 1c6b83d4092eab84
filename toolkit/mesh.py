"""Triangle-mesh basics: normals, adjacency, distortion, displacement and PLY files.

Data form: vertices ``V`` ``(n, 3)`` float64 [m], faces ``F`` ``(m, 3)`` int64 indices
into ``V``, counter-clockwise seen from outside (so the right-hand normal of a face
points out of the body). Every function returns new arrays and never modifies its
inputs.

Implements the mesh quantities the paper's Sect. 7 builds on: the triangle distortion
kappa of Eq. 5 (Sect. 7.2, term E_D) and its per-vertex average, displacement of
vertices along their normals (Sect. 7.2), and the boundary of a vertex region
(Sect. 7.3, the vertices held fixed by the Laplace interpolation).

Degenerate input: a *degenerate face* has (numerically) zero area, which includes a
face that repeats a vertex index. :func:`degenerate_faces` finds them;
:func:`triangle_distortion` gives them ``inf`` (Eq. 5's limit);
:func:`per_vertex_normals` raises where a vertex has no face with a defined normal
(unless told to return zeros there).
"""

from __future__ import annotations

import os
from typing import Any, NamedTuple

import igl
import numpy as np
import scipy.sparse as sp

from .checks import check_array, check_choice, check_faces, check_int, check_mesh, check_positive, check_vertex_mask, check_vertex_values

__all__ = [
    "exposed_vertices",
    "Mesh",
    "per_vertex_normals",
    "face_areas",
    "degenerate_faces",
    "vertex_adjacency",
    "vertex_neighbors",
    "subset_boundary",
    "triangle_distortion",
    "vertex_distortion",
    "displace_along_normals",
    "icosphere",
    "read_mesh",
    "read_vertex_labels",
    "write_mesh",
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
    return 0.5 * np.linalg.norm(_cross(V, F), axis=1)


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
    double_area = np.linalg.norm(_cross(V, F), axis=1)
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
    area = 0.5 * np.linalg.norm(_cross(V, F), axis=1)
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

    from .render.raycast import raycasting_scene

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


# -- PLY files -------------------------------------------------------------------------


def read_mesh(path: str | os.PathLike) -> Mesh:
    """Read a triangle mesh from a PLY (or any format Open3D reads) file.

    Parameters
    ----------
    path : str or path-like

    Returns
    -------
    Mesh
        ``V`` ``(n, 3)`` float64 [m], ``F`` ``(m, 3)`` int64 (polygons triangulated by
        Open3D).

    Raises
    ------
    ValueError
        Naming the file: missing, unreadable or without vertices.
    """
    import open3d as o3d

    p = os.fspath(path)
    if not os.path.isfile(p):
        raise ValueError(f"{p}: no such mesh file")
    m = o3d.io.read_triangle_mesh(p)
    V = np.asarray(m.vertices, dtype=np.float64).copy()
    F = np.asarray(m.triangles, dtype=np.int64).reshape(-1, 3).copy()
    if len(V) == 0:
        raise ValueError(f"{p}: not a readable mesh file (Open3D found no vertices)")
    return Mesh(*check_mesh(V, F, allow_empty=True))


def read_vertex_labels(path: str | os.PathLike, *, name: str = "label") -> np.ndarray | None:
    """Read a per-vertex integer property of a PLY file (as :func:`write_mesh` writes).

    Parameters
    ----------
    path : str or path-like
    name : str, default 'label'
        The PLY vertex property.

    Returns
    -------
    (n,) int64 or None
        None if the file has no such property.
    """
    import open3d as o3d

    p = os.fspath(path)
    if not os.path.isfile(p):
        raise ValueError(f"{p}: no such mesh file")
    # Open3D's triangle-mesh readers drop custom vertex properties; its point-cloud
    # reader keeps them (and ignores the faces).
    pc = o3d.t.io.read_point_cloud(p)
    if name not in pc.point:
        return None
    return pc.point[name].numpy().reshape(-1).astype(np.int64)


def write_mesh(path: str | os.PathLike, V: Any, F: Any, *, labels: Any = None, label_name: str = "label") -> None:
    """Write a triangle mesh as binary little-endian PLY.

    Parameters
    ----------
    path : str or path-like
        Target file (``.ply``).
    V : (n, 3) float
        Vertex positions [m], written as double.
    F : (m, 3) int
        Triangle indices.
    labels : (n,) int, optional
        A per-vertex integer (e.g. the body segment), written as the PLY vertex
        property ``label_name`` (int32).
    label_name : str, default 'label'

    Raises
    ------
    ValueError
        Bad arrays (named), or a file Open3D could not write.
    """
    V, F = check_mesh(V, F, allow_empty=True)
    p = os.fspath(path)
    if labels is None:
        import open3d as o3d

        m = o3d.geometry.TriangleMesh(o3d.utility.Vector3dVector(V), o3d.utility.Vector3iVector(F.astype(np.int32)))
        if not o3d.io.write_triangle_mesh(p, m, write_ascii=False, compressed=False, write_vertex_normals=False, write_vertex_colors=False):
            raise ValueError(f"{p}: Open3D could not write the mesh")
        return
    lab = check_array(labels, name="labels", shape=(len(V),), dtype=np.int64)
    if lab.size and (lab.min() < np.iinfo(np.int32).min or lab.max() > np.iinfo(np.int32).max):
        raise ValueError("labels must fit in int32")
    if not isinstance(label_name, str) or not label_name.isidentifier():
        raise ValueError(f"label_name must be an identifier, got {label_name!r}")
    _write_labelled_ply(p, V, F, lab, label_name)


def _write_labelled_ply(path: str, V: np.ndarray, F: np.ndarray, labels: np.ndarray, label_name: str) -> None:
    # Hand-written because Open3D 0.20's triangle-mesh writers (legacy and tensor) drop
    # custom vertex attributes, and its point-cloud writer, which keeps them, drops faces.
    header = (
        "ply\nformat binary_little_endian 1.0\ncomment studiocap\n"
        f"element vertex {len(V)}\nproperty double x\nproperty double y\nproperty double z\n"
        f"property int {label_name}\n"
        f"element face {len(F)}\nproperty list uchar int vertex_indices\nend_header\n"
    ).encode("ascii")
    vd = np.empty(len(V), dtype=[("p", "<f8", (3,)), ("l", "<i4")])
    vd["p"] = V
    vd["l"] = labels
    fd = np.empty(len(F), dtype=[("n", "u1"), ("f", "<i4", (3,))])
    fd["n"] = 3
    fd["f"] = F
    tmp = f"{path}.tmp{os.getpid()}"
    with open(tmp, "wb") as fh:
        fh.write(header)
        fh.write(vd.tobytes())
        fh.write(fd.tobytes())
    os.replace(tmp, path)

"""Mesh files: PLY meshes with an optional per-vertex integer label (the body segment).

Written as binary little-endian PLY through ``plyfile`` (Open3D's triangle-mesh writers
drop custom vertex attributes, and its point-cloud writer, which keeps them, drops
faces): vertices as ``double x, y, z`` [m], the label as ``int <label_name>``, faces as
``list uchar int vertex_indices``, counter-clockwise seen from outside. Files are
replaced atomically (:func:`toolkit.fileio.atomic_write`). PLY files are read by
``plyfile`` too (:func:`read_ply`: a damaged file is refused, not misread); the other
common formats (OBJ, STL, OFF, glTF) by Open3D.
"""

from __future__ import annotations

import os
from typing import Any

import numpy as np

from ..checks import check_array, check_mesh
from ..fileio import atomic_write, check_ply_header
from .quantities import Mesh

__all__ = ["read_mesh", "read_ply", "ply_vertices", "read_vertex_labels", "write_mesh"]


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
    p = os.fspath(path)
    if p.lower().endswith(".ply"):
        ply = read_ply(p)
        V = ply_vertices(ply, p)
        F = _ply_triangles(ply, p)
    else:
        import open3d as o3d

        if not os.path.isfile(p):
            raise ValueError(f"{p}: no such mesh file")
        m = o3d.io.read_triangle_mesh(p)
        V = np.asarray(m.vertices, dtype=np.float64).copy()
        F = np.asarray(m.triangles, dtype=np.int64).reshape(-1, 3).copy()
    if len(V) == 0:
        raise ValueError(f"{p}: not a readable mesh file (no vertices)")
    try:
        return Mesh(*check_mesh(V, F, allow_empty=True))
    except (TypeError, ValueError) as exc:  # non-finite vertices, face indices out of range
        raise ValueError(f"{p}: {exc}") from None


def read_ply(path: str | os.PathLike) -> Any:
    """Read a PLY file with ``plyfile``; the ``PlyData``, with a ``vertex`` element.

    The header is checked first (:func:`toolkit.fileio.check_ply_header`: a regular
    file whose element counts fit its size). Triangle faces are read as one fixed-size
    block (fast); a file with other polygons is read row by row. A damaged file (a face
    whose vertex count disagrees with the data, a truncated body) is refused rather
    than misread.

    Raises
    ------
    ValueError
        Naming the file: missing, not PLY, damaged, or without a vertex element.
    """
    from plyfile import PlyData, PlyElementParseError, PlyHeaderParseError

    p = os.fspath(path)
    check_ply_header(p, what="not a readable PLY mesh file")
    try:
        try:
            ply = PlyData.read(p, known_list_len={"face": {"vertex_indices": 3}})
        except PlyElementParseError:
            ply = PlyData.read(p)  # other polygons: row by row
        ply["vertex"]
    except (PlyHeaderParseError, PlyElementParseError, KeyError, ValueError, EOFError, OverflowError) as exc:
        # OverflowError: a text PLY whose list length does not fit its type (-1 for a uchar)
        raise ValueError(f"{p}: not a readable PLY mesh file ({exc})") from None
    return ply


def ply_vertices(ply: Any, path: str | os.PathLike) -> np.ndarray:
    """The ``(n, 3)`` float64 vertex positions of a :func:`read_ply` result (``path`` names
    the file in errors)."""
    v = ply["vertex"].data
    if not {"x", "y", "z"} <= set(v.dtype.names or ()):
        raise ValueError(f"{os.fspath(path)}: the PLY vertices have no x, y, z properties")
    return np.column_stack([v["x"], v["y"], v["z"]]).astype(np.float64)


def _ply_triangles(ply: Any, path: str) -> np.ndarray:
    """The faces of a :func:`read_ply` result as ``(m, 3)`` int64 triangles (polygons
    split into fans, as Open3D's reader does for convex faces)."""
    if "face" not in ply:
        return np.zeros((0, 3), np.int64)
    data = ply["face"].data
    key = next((k for k in ("vertex_indices", "vertex_index") if k in (data.dtype.names or ())), None)
    if key is None:
        raise ValueError(f"{path}: the PLY faces have no vertex_indices property")
    idx = data[key]
    if idx.dtype != object:
        return np.asarray(idx, dtype=np.int64).reshape(-1, 3)
    tris: list[tuple[int, int, int]] = []
    for face in idx:
        f = np.asarray(face, dtype=np.int64).ravel()
        if len(f) < 3:
            raise ValueError(f"{path}: not a readable PLY mesh file (a face with {len(f)} vertices: a damaged file?)")
        tris.extend((int(f[0]), int(f[i]), int(f[i + 1])) for i in range(1, len(f) - 1))
    return np.array(tris, dtype=np.int64).reshape(-1, 3)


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

    Raises
    ------
    ValueError
        Naming the file: missing, or not a PLY file with a vertex element.
    """
    vertex = read_ply(path)["vertex"]
    if name not in vertex.data.dtype.names:
        return None
    return np.asarray(vertex[name]).reshape(-1).astype(np.int64)


def write_mesh(path: str | os.PathLike, V: Any, F: Any, *, labels: Any = None, label_name: str = "label") -> None:
    """Write a triangle mesh as binary little-endian PLY (replacing the file atomically).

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
        Bad arrays (named), or a file that could not be written (named).
    """
    from plyfile import PlyData, PlyElement

    V, F = check_mesh(V, F, allow_empty=True)
    p = os.fspath(path)
    fields = [("x", "<f8"), ("y", "<f8"), ("z", "<f8")]
    lab = None
    if labels is not None:
        lab = check_array(labels, name="labels", shape=(len(V),), dtype=np.int64)
        if lab.size and (lab.min() < np.iinfo(np.int32).min or lab.max() > np.iinfo(np.int32).max):
            raise ValueError("labels must fit in int32")
        if not isinstance(label_name, str) or not label_name.isidentifier():
            raise ValueError(f"label_name must be an identifier, got {label_name!r}")
        fields.append((label_name, "<i4"))
    vd = np.empty(len(V), dtype=fields)
    vd["x"], vd["y"], vd["z"] = V[:, 0], V[:, 1], V[:, 2]
    if lab is not None:
        vd[label_name] = lab
    fd = np.empty(len(F), dtype=[("vertex_indices", "<i4", (3,))])  # for the header: its length and type only
    elements = [
        PlyElement.describe(vd, "vertex"),
        PlyElement.describe(fd, "face", len_types={"vertex_indices": "u1"}, val_types={"vertex_indices": "i4"}),
    ]
    header = PlyData(elements, text=False, byte_order="<", comments=["studiocap"]).header
    # plyfile writes a list property row by row in Python (0.6 s of CPU for the 57,730-vertex
    # simulated actor); every face here is a triangle, so the faces go out as one packed block of
    # (uchar 3, int32 x 3) records, byte for byte what plyfile's own writer gives (tested)
    packed = np.empty(len(F), dtype=np.dtype([("n", "u1"), ("v", "<i4", (3,))], align=False))
    packed["n"], packed["v"] = 3, F
    try:
        atomic_write(p, b"".join([header.encode("ascii"), b"\n", vd.tobytes(), packed.tobytes()]))
    except OSError as exc:
        raise ValueError(f"{p}: cannot write the mesh ({exc.strerror or exc})") from None

"""Mesh files: PLY meshes with an optional per-vertex integer label (the body segment).

Written as binary little-endian PLY through ``plyfile`` (Open3D's triangle-mesh writers
drop custom vertex attributes, and its point-cloud writer, which keeps them, drops
faces): vertices as ``double x, y, z`` [m], the label as ``int <label_name>``, faces as
``list uchar int vertex_indices``, counter-clockwise seen from outside. Files are
replaced atomically (:func:`toolkit.fileio.atomic_write`). Meshes are read by Open3D,
which also reads the other common formats (OBJ, STL, OFF, glTF).
"""

from __future__ import annotations

import os
from typing import Any

import numpy as np

from ..checks import check_array, check_mesh
from ..fileio import atomic_write, check_ply_header
from .quantities import Mesh

__all__ = ["read_mesh", "read_vertex_labels", "write_mesh"]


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
    if p.lower().endswith(".ply"):
        check_ply_header(p)  # a regular file whose element counts fit its size, before Open3D allocates
    elif not os.path.isfile(p):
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

    Raises
    ------
    ValueError
        Naming the file: missing, or not a PLY file with a vertex element.
    """
    from plyfile import PlyData, PlyElementParseError, PlyHeaderParseError

    p = os.fspath(path)
    if not os.path.isfile(p):
        raise ValueError(f"{p}: no such mesh file")
    try:
        try:
            # triangles: the faces are read as one fixed-size block (memory-mapped, fast)
            ply = PlyData.read(p, known_list_len={"face": {"vertex_indices": 3}})
        except PlyElementParseError:
            ply = PlyData.read(p)  # other polygons: row by row
        vertex = ply["vertex"]
    except (PlyHeaderParseError, PlyElementParseError, KeyError, ValueError) as exc:
        raise ValueError(f"{p}: not a readable PLY mesh file ({exc})") from None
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

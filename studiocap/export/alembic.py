"""Alembic (``.abc``) mesh cache of a performance, through ``alembic3d`` (the optional extra ``alembic``).

One ``PolyMesh`` ``/body`` under the archive's top, with the refined surface of
``meshes/`` (Sect. 7) as one sample per frame on a uniform time sampling of ``1 / fps``
seconds starting at ``frames[0] / fps``; the topology is written once per sample (Alembic
stores repeated arrays only once). Axes: +Y up as Maya, Houdini and Blender's Alembic
importer expect (:data:`~.performance.Z_UP_TO_Y_UP`, studio ``(x, y, z)`` is
``(x, z, -y)``), metres. Faces are written clockwise seen from outside, Alembic's
winding convention (the reverse of the PLY files' counter-clockwise order), so that the
importers' normals point outwards.

The PyPI package ``alembic`` is an unrelated database migration tool; the bindings are
``alembic3d`` (import name ``alembic3d``), imported at the point of use.
"""

from __future__ import annotations

import os

import numpy as np

from .performance import Z_UP_TO_Y_UP, Performance

__all__ = ["write_abc", "read_abc", "have_alembic"]

_C = Z_UP_TO_Y_UP
_HINT = "Alembic export needs alembic3d: pip install 'studiocap[alembic]'"


def have_alembic() -> bool:
    """True where ``alembic3d`` imports."""
    try:
        import alembic3d  # noqa: F401
    except ImportError:
        return False
    return True


def _modules():
    try:
        import imath
        from alembic3d import Abc, AbcCoreAbstract, AbcGeom
    except ImportError as exc:
        raise OSError(f"{_HINT} ({exc})") from None
    return imath, Abc, AbcCoreAbstract, AbcGeom


def write_abc(perf: Performance, path: str | os.PathLike) -> None:
    """Write the surface of a performance as an Alembic mesh cache (module docstring)."""
    imath, Abc, AbcCoreAbstract, AbcGeom = _modules()
    if not isinstance(perf, Performance):
        raise TypeError(f"perf must be a Performance, got {type(perf).__name__}")
    p = os.fspath(path)
    archive = Abc.OArchive(p)
    ts = AbcCoreAbstract.TimeSampling(1.0 / perf.fps, float(perf.frames[0]) / perf.fps)
    ts_index = archive.addTimeSampling(ts)
    mesh = AbcGeom.OPolyMesh(archive.getTop(), "body", ts_index)
    schema = mesh.getSchema()
    F = imath.IntArrayFromBuffer(np.ascontiguousarray(perf.faces[:, ::-1].reshape(-1), dtype=np.int32))
    counts = imath.IntArrayFromBuffer(np.full(len(perf.faces), 3, dtype=np.int32))
    # Alembic's uniform time sampling assumes consecutive frames; a gap is written as
    # the last frame held, so that sample i is always frame frames[0] + i.
    for i in perf.consecutive_index:
        P = imath.V3fArrayFromBuffer(np.ascontiguousarray(perf.vertices[i] @ _C.T, dtype=np.float32))
        schema.set(AbcGeom.OPolyMeshSchemaSample(P, F, counts))
    del schema, mesh, archive  # the archive is written out when its last reference goes


def read_abc(path: str | os.PathLike) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Read a cache of :func:`write_abc` back into the studio frame.

    Returns
    -------
    times : (k,) float
        Sample times [s].
    vertices : (k, n, 3) float
        [m], studio frame (+Z up).
    faces : (m, 3) int64
        Counter-clockwise seen from outside (the PLY files' order).
    """
    _, Abc, _, AbcGeom = _modules()
    p = os.fspath(path)
    if not os.path.isfile(p):
        raise ValueError(f"{p}: no such Alembic file")
    archive = Abc.IArchive(p)
    top = archive.getTop()
    if top.getNumChildren() < 1:
        raise ValueError(f"{p}: the archive holds no objects")
    mesh = AbcGeom.IPolyMesh(top.getChild("body"), Abc.WrapExistingFlag.kWrapExisting)
    schema = mesh.getSchema()
    ts = schema.getTimeSampling()
    n = schema.getNumSamples()
    times = np.array([ts.getSampleTime(i) for i in range(n)])
    if n < 1:
        raise ValueError(f"{p}: the mesh /body has no samples")
    V = []
    for i in range(n):
        # By time: the bindings resolve ISampleSelector(int) to the time overload.
        s = schema.getValue(Abc.ISampleSelector(float(times[i])))
        V.append(np.array(s.getPositions(), dtype=np.float64) @ _C)
    F = np.array(s.getFaceIndices(), dtype=np.int64).reshape(-1, 3)[:, ::-1].copy()
    return times, np.stack(V), F

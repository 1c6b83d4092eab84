"""A reconstruction output folder as one in-memory performance, the input of every exporter.

:func:`read_performance` reads ``body.json``, ``poses.json`` and ``meshes/<frame>.ply``
(FORMATS.md "Reconstruction output") and derives what the animation formats need from
the body model of Sect. 5 (:mod:`toolkit.body`):

* the *bind pose*: the fitted body (bone scales, FFD, displacements) in the rest pose
  standing on the floor at the origin (:meth:`toolkit.body.BodyModel.rest_pose`), and
  its joint positions;
* per frame the *model surface* (the fitted body posed by that frame's parameters) and
  the joints' rotations relative to their parents.

Every segment of the model moves rigidly with one joint, so the model surface is an
exact one-joint-per-vertex linear blend skin of the bind pose, and the refined surface
of ``meshes/`` differs from it by a per-frame offset that :attr:`Performance.bind_offsets`
carries back into the bind pose (rotated by the inverse of the vertex's joint rotation).
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from toolkit.body.model import BodyModel, BodyShape, read_body_json, read_poses_json
from toolkit.body.skeleton import JOINT_NAMES, JOINT_PARENTS, PARAM_NAMES, SEGMENT_JOINT, forward_kinematics
from toolkit.checks import check_fps
from toolkit.mesh.io import ply_vertices, read_ply

__all__ = ["Performance", "read_performance", "read_ply_vertices", "Z_UP_TO_Y_UP"]

Z_UP_TO_Y_UP = np.array([[1.0, 0.0, 0.0], [0.0, 0.0, 1.0], [0.0, -1.0, 0.0]])
"""(3, 3) rotation from the studio world (+Z up) to the +Y-up frame of glTF, Alembic and
BVH: ``(x, y, z) -> (x, z, -y)``, the conversion Blender's importers undo exactly."""


@dataclass(frozen=True, eq=False)
class Performance:
    """A reconstructed performance (see the module docstring).

    Attributes
    ----------
    model : BodyModel
    shape : BodyShape
    frames : (k,) int64
        Frame indices, ascending.
    fps : float
        Frames per second [1/s].
    poses : (k, 35) float64
        Pose parameters per frame (:data:`~toolkit.body.PARAM_NAMES`).
    joints : (k, 17, 3) float64
        World joint positions of ``poses.json`` [m].
    vertices : (k, n, 3) float64
        The refined surface of ``meshes/<frame>.ply`` [m], world.
    faces : (m, 3) int64
        The body model's triangles (counter-clockwise seen from outside).
    colors : (k, n, 3) float64 in [0, 1] or None
        Vertex colours of the meshes where their PLY files have them.
    bind_vertices : (n, 3) float64
        The fitted body in the bind pose [m].
    bind_joints : (17, 3) float64
        Joint positions in the bind pose [m].
    vertex_joint : (n,) int64
        The joint that carries each vertex (its segment's joint).
    local_rotations : (k, 17, 3, 3) float64
        Each joint's rotation relative to its parent per frame (world axes of the rest
        pose); the root's is its world rotation.
    world_rotations : (k, 17, 3, 3) float64
        Each joint's world rotation relative to the bind pose.
    model_vertices : (k, n, 3) float64
        The fitted body posed by each frame's parameters [m] (the skinned surface).
    """

    model: BodyModel
    shape: BodyShape
    frames: np.ndarray
    fps: float
    poses: np.ndarray
    joints: np.ndarray
    vertices: np.ndarray
    faces: np.ndarray
    colors: np.ndarray | None
    bind_vertices: np.ndarray
    bind_joints: np.ndarray
    vertex_joint: np.ndarray
    local_rotations: np.ndarray
    world_rotations: np.ndarray
    model_vertices: np.ndarray

    @property
    def offsets(self) -> np.ndarray:
        """(17, 3) float: each joint's bind offset from its parent [m] (the root's: its bind position)."""
        par = np.array(JOINT_PARENTS)
        out = self.bind_joints - np.where(par[:, None] >= 0, self.bind_joints[np.maximum(par, 0)], 0.0)
        return out

    @property
    def consecutive_index(self) -> np.ndarray:
        """(frames[-1] - frames[0] + 1,) int: for every frame index from the first to the
        last, the row of the last frame at or before it (so a gap holds the frame before),
        for formats with a uniform frame rate (BVH, Alembic)."""
        full = np.arange(self.frames[0], self.frames[-1] + 1)
        return np.searchsorted(self.frames, full, side="right") - 1

    @property
    def bind_offsets(self) -> np.ndarray:
        """(k, n, 3) float: the refined surface minus the model surface, in the bind pose [m].

        ``vertices[f] = model_vertices[f] + world_rotations[f, vertex_joint] @ bind_offsets[f]``.
        """
        d = self.vertices - self.model_vertices
        R = self.world_rotations[:, self.vertex_joint]  # (k, n, 3, 3)
        return np.einsum("knji,knj->kni", R, d)


def read_ply_vertices(path: str | os.PathLike) -> tuple[np.ndarray, np.ndarray | None]:
    """Vertex positions and colours of a PLY mesh (through plyfile: one pass, no Open3D import).

    Returns
    -------
    V : (n, 3) float64
        [m].
    colors : (n, 3) float64 in [0, 1] or None
        From the vertex properties ``red green blue`` (8-bit, or float in [0, 1]) where present.

    Raises
    ------
    ValueError
        Naming the file: missing, not PLY, or without x, y, z vertex properties.
    """
    p = os.fspath(path)
    ply = read_ply(p)
    V = ply_vertices(ply, p)
    v = ply["vertex"].data
    names = v.dtype.names or ()
    cols = None
    if {"red", "green", "blue"} <= set(names):
        cols = np.column_stack([v["red"], v["green"], v["blue"]]).astype(np.float64)
        if v["red"].dtype.kind in "ui":
            cols /= 255.0
    return V, cols


def read_performance(out: str | os.PathLike, *, fps: float = 25.0, surface: str = "meshes") -> Performance:
    """Read a reconstruction output folder.

    Parameters
    ----------
    out : path
        The folder (``body.json``, ``poses.json``, ``meshes/<frame>.ply``).
    fps : float, default 25
        Frame rate of the take [1/s], in [0.1, 1000] (the output folder does not record it).
    surface : {'meshes', 'meshes_stc'}
        Which surfaces to export: the refined ones or the silhouette fit's.

    Returns
    -------
    Performance

    Raises
    ------
    ValueError
        Naming the file: a missing or malformed file, a mesh whose vertex count is not
        the body model's, a frame of ``poses.json`` without its mesh.
    """
    root = Path(out)
    if not root.is_dir():
        raise ValueError(f"{root}: no such reconstruction output folder")
    if surface not in ("meshes", "meshes_stc"):
        raise ValueError(f"surface must be 'meshes' or 'meshes_stc', got {surface!r}")
    fps = check_fps(fps, name="fps")
    model, shape = read_body_json(root / "body.json")
    doc = read_poses_json(root / "poses.json")
    pj = root / "poses.json"
    if list(doc["params"]) != list(PARAM_NAMES) or list(doc["joints"]) != list(JOINT_NAMES):
        raise ValueError(f"{pj}: params or joints differ from this version's body model")
    rows = sorted(doc["frames"], key=lambda r: r["frame"])
    if not rows:
        raise ValueError(f"{pj}: no frames")
    try:
        frames = np.array([int(r["frame"]) for r in rows], dtype=np.int64)
        poses = np.array([r["values"] for r in rows], dtype=np.float64).reshape(len(rows), len(PARAM_NAMES))
        joints = np.array([r["positions"] for r in rows], dtype=np.float64).reshape(len(rows), len(JOINT_NAMES), 3)
    except (KeyError, TypeError, ValueError) as exc:
        raise ValueError(f"{pj}: malformed frame entry ({exc})") from None
    if len(np.unique(frames)) != len(frames):
        raise ValueError(f"{pj}: repeated frame indices")
    n = model.n_vertices
    V = np.empty((len(frames), n, 3))
    colors: list[np.ndarray | None] = []
    for i, f in enumerate(frames):
        mp = root / surface / f"{f:06d}.ply"
        if not mp.is_file():
            raise ValueError(f"{mp}: no mesh for frame {f} of poses.json")
        Vf, cf = read_ply_vertices(mp)
        if len(Vf) != n:
            raise ValueError(f"{mp}: {len(Vf)} vertices, the body model of body.json has {n}")
        V[i] = Vf
        colors.append(cf)
    have = [c for c in colors if c is not None and len(c) == n]
    cols = np.stack(have) if len(have) == len(colors) else None

    rest = model.rest_pose(shape)
    bind = model.evaluate(shape, rest)
    vj = np.array(SEGMENT_JOINT)[model.vertex_segment]
    k = len(frames)
    Ql = np.empty((k, len(JOINT_NAMES), 3, 3))
    Qw = np.empty_like(Ql)
    MV = np.empty_like(V)
    par = np.array(JOINT_PARENTS)
    for i in range(k):
        posed = model.evaluate(shape, poses[i])
        MV[i] = posed.V
        kin = forward_kinematics(model.skeleton, poses[i], bone_scales=shape.bone_scales)
        Qw[i] = kin.rotations
        Ql[i, 0] = kin.rotations[0]
        Ql[i, 1:] = np.einsum("jba,jbc->jac", kin.rotations[par[1:]], kin.rotations[1:])
    return Performance(
        model=model, shape=shape, frames=frames, fps=fps, poses=poses, joints=joints, vertices=V,
        faces=np.asarray(model.faces, dtype=np.int64), colors=cols, bind_vertices=bind.V.copy(),
        bind_joints=bind.joints.copy(), vertex_joint=vj.astype(np.int64), local_rotations=Ql,
        world_rotations=Qw, model_vertices=MV,
    )

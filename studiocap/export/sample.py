"""A small synthetic reconstruction output folder, for the exporters' tests, example and benchmark.

Running the whole fit to get something to export costs minutes; this writes the files of
FORMATS.md "Reconstruction output" straight from the body model (Sect. 5): a shaped body
(bone scales and FFD away from one), a smooth motion of every degree of freedom, the
model surface per frame in ``meshes_stc/`` and, in ``meshes/``, that surface plus a small
smooth per-vertex offset standing in for the dynamic refinement (Sect. 7).
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np

from toolkit.body.model import BodyModel, BodyShape, write_body_json, write_poses_json, write_posed_ply
from toolkit.body.skeleton import PARAM_BOUNDS, clip_to_limits
from toolkit.checks import check_int, check_rng
from toolkit.mesh import write_mesh

__all__ = ["write_sample_output"]


def write_sample_output(
    out: str | os.PathLike,
    *,
    frames: int = 4,
    resolution: int = 12,
    detail_m: float = 0.004,
    rng: np.random.Generator | int | None = 0,
) -> Path:
    """Write a synthetic reconstruction output folder.

    Parameters
    ----------
    out : path
        Folder to write (created): ``body.json``, ``poses.json``, ``meshes/``, ``meshes_stc/``.
    frames : int, default 4
        Number of frames (indices ``0 .. frames-1``).
    resolution : int, default 12
        Body model resolution (12: 598 vertices; the demo's 24; the fit's default 32).
    detail_m : float, default 0.004
        Amplitude of the stand-in refinement offset [m] (0: ``meshes/`` equals ``meshes_stc/``).
    rng : numpy Generator, int or None
        Randomness of the shape and the motion.

    Returns
    -------
    Path
        ``out``.
    """
    n = check_int(frames, name="frames", minimum=1)
    g = check_rng(rng)
    root = Path(out)
    (root / "meshes").mkdir(parents=True, exist_ok=True)
    (root / "meshes_stc").mkdir(exist_ok=True)
    model = BodyModel(resolution)
    ident = BodyShape.identity()
    shape = BodyShape(
        bone_scales=g.uniform(0.92, 1.08, ident.bone_scales.shape),
        ffd=g.uniform(0.9, 1.1, ident.ffd.shape),
        displacements=g.uniform(-0.002, 0.002, model.n_vertices),
    )
    rest = model.rest_pose(shape)
    t = np.arange(n) / 25.0
    lo, hi = PARAM_BOUNDS[:, 0], PARAM_BOUNDS[:, 1]
    amp = 0.25 * np.minimum(hi - lo, np.pi)
    amp[:3] = 0.0
    amp[3:5] = 0.1  # the root stays about upright
    phase = g.uniform(0, 2 * np.pi, len(rest))
    omega = g.uniform(2.0, 6.0, len(rest))
    poses = rest + amp * np.sin(omega * t[:, None] + phase)
    poses[:, 0] += 0.4 * t
    poses[:, 5] += 1.5 * t  # a turn of the heading
    poses = clip_to_limits(poses)
    joints = np.empty((n, 17, 3))
    for i in range(n):
        posed = model.evaluate(shape, poses[i])
        joints[i] = posed.joints
        write_posed_ply(root / "meshes_stc" / f"{i:06d}.ply", posed, model)
        wave = np.sin(7.0 * posed.V[:, 2] + 3.0 * t[i]) * np.cos(5.0 * posed.V[:, 0])
        V = posed.V + detail_m * wave[:, None] * model.rest_normals
        write_mesh(root / "meshes" / f"{i:06d}.ply", V, posed.F, labels=model.vertex_segment, label_name="segment")
    write_body_json(root / "body.json", model, shape)
    write_poses_json(root / "poses.json", poses, joints)
    return root

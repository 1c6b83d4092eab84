"""Parameter blocks of the pose fit (Sect. 6): which parameters move together, what they move.

The pose fit (:mod:`.pose`) optimizes the 35 pose parameters block by block in the
skeleton's hierarchy (:data:`POSE_BLOCKS`). This module holds what a block needs
besides the energy: its parameter indices (:func:`param_indices`), the segments it
moves (:func:`moved_segments`), the template split into those segments and the fixed
rest (:class:`SegmentSplit`, so only the moving part is evaluated and rasterized),
and its bounds and one-pixel steps (:func:`block_bounds`, :func:`block_steps`).
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np

from ..body.model import BodyModel, BodyShape
from ..body.skeleton import JOINT_NAMES, JOINT_PARENTS, PARAM_BOUNDS, PARAM_NAMES, SEGMENT_JOINT

__all__ = [
    "POSE_BLOCKS",
    "ROOT_RANGE_M",
    "SegmentSplit",
    "block_bounds",
    "block_steps",
    "evaluate_segments",
    "moved_segments",
    "param_indices",
]

#: Blocks of joints whose parameters are optimized together, in hierarchy order.
POSE_BLOCKS: tuple[tuple[str, ...], ...] = (
    ("root",),
    ("spine", "chest"),
    ("neck",),
    ("shoulder_l", "elbow_l"),
    ("shoulder_r", "elbow_r"),
    ("hip_l", "knee_l"),
    ("hip_r", "knee_r"),
    ("wrist_l",),
    ("wrist_r",),
    ("ankle_l",),
    ("ankle_r",),
)
"""Root, torso, head, then each arm (upper arm with forearm: the elbow's hinge and the
shoulder's twist are only observable together), each leg (thigh with shank), then the
hands and feet. Measured on a synthetic frame, pairing a limb's two joints lowered the
XOR left after the fit by about 20 % against one block per joint."""

#: The root translation is not limited by anatomy: a fit may move it this far [m]
#: from its start (the actor cannot jump further between frames).
ROOT_RANGE_M = 0.5


def param_indices(joints: Sequence[str]) -> np.ndarray:
    """Indices in :data:`PARAM_NAMES` of the degrees of freedom of ``joints``.

    ``'root'`` gives its translation and rotation (6 parameters).
    """
    out = []
    for j in joints:
        if j not in JOINT_NAMES:
            raise ValueError(f"joints: unknown joint {j!r} (expected one of {JOINT_NAMES})")
        out += [i for i, n in enumerate(PARAM_NAMES) if n.rsplit("_", 1)[0] == j]
    return np.asarray(out, dtype=np.int64)


def _descendants(joint: int) -> set[int]:
    out = {joint}
    for j in range(len(JOINT_NAMES)):
        p = j
        while p >= 0:
            if p == joint:
                out.add(j)
                break
            p = JOINT_PARENTS[p]
    return out


def moved_segments(joints: Sequence[str]) -> np.ndarray:
    """Segments (indices into :data:`SEGMENT_NAMES`) that the joints' parameters move."""
    js: set[int] = set()
    for j in joints:
        if j not in JOINT_NAMES:
            raise ValueError(f"joints: unknown joint {j!r}")
        js |= _descendants(JOINT_NAMES.index(j))
    return np.asarray([s for s, j in enumerate(SEGMENT_JOINT) if j in js], dtype=np.int64)


class SegmentSplit:
    """The template split into moving segments and the fixed rest.

    Parameters
    ----------
    faces : (m, 3) int
        The body's triangles.
    vertex_segment : (n,) int
        Segment index of every vertex.
    segments : sequence of int
        The moving segments.

    Attributes
    ----------
    vertices : (k,) int64
        Indices of the moving segments' vertices.
    faces_moving : (m1, 3) int64
        Their triangles, indexing ``V[vertices]``.
    faces_fixed : (m2, 3) int64
        The other triangles, indexing the full ``V``.
    """

    def __init__(self, faces: Any, vertex_segment: Any, segments: Sequence[int] | np.ndarray) -> None:
        F = np.asarray(faces, dtype=np.int64)
        seg = np.asarray(vertex_segment, dtype=np.int64)
        moving_v = np.isin(seg, np.asarray(segments, dtype=np.int64))
        moving_f = moving_v[F].all(axis=1)
        self.segments = np.asarray(segments, dtype=np.int64)
        self.vertices = np.flatnonzero(moving_v)
        remap = np.full(len(seg), -1, dtype=np.int64)
        remap[self.vertices] = np.arange(len(self.vertices))
        self.faces_moving = remap[F[moving_f]]
        self.faces_fixed = F[~moving_f]


def evaluate_segments(model: BodyModel, shape: BodyShape, pose: np.ndarray,
                      segments: np.ndarray | None) -> tuple[np.ndarray, np.ndarray]:
    """Posed ``(V, F)`` of ``segments`` only (the body model's partial evaluation); all if None."""
    body = model.evaluate(shape, pose) if segments is None else model.evaluate(shape, pose, segments=segments)
    return np.asarray(body.V), np.asarray(body.F)


def block_bounds(idx: np.ndarray, start: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Bounds of the parameters ``idx`` starting at ``start``: the joint limits, the
    root translation within :data:`ROOT_RANGE_M` of its start."""
    lo = PARAM_BOUNDS[idx, 0].copy()
    hi = PARAM_BOUNDS[idx, 1].copy()
    for k, i in enumerate(idx):
        if i < 3:
            lo[k] = max(lo[k], start[k] - ROOT_RANGE_M)
            hi[k] = min(hi[k], start[k] + ROOT_RANGE_M)
    return lo, hi


def block_steps(idx: np.ndarray, V: np.ndarray, J: np.ndarray, split: SegmentSplit, px_m: float) -> np.ndarray:
    """One pixel of image motion per parameter: [m] for translations, [rad] for angles
    (a pixel ``px_m`` at the lever arm of the moved vertices ``V[split.vertices]``
    about the parameter's joint ``J``)."""
    Vm = V[split.vertices]
    steps = np.empty(len(idx))
    for k, i in enumerate(idx):
        if i < 3:
            steps[k] = px_m
            continue
        joint = PARAM_NAMES[i].rsplit("_", 1)[0]
        centre = J[JOINT_NAMES.index(joint)]
        lever = float(np.max(np.linalg.norm(Vm - centre, axis=1))) if len(Vm) else 0.3
        steps[k] = px_m / max(lever, 0.05)
    return steps

"""BVH (Biovision hierarchy) export of the skeleton motion of a performance.

The hierarchy is the body model's 17 joints (Sect. 5, :data:`~toolkit.body.JOINT_NAMES`,
the root ``root`` at the pelvis), each ``OFFSET`` the joint's fitted bind offset from its
parent (the rest skeleton with the fitted bone scales), in metres, in the +Y-up frame
(:data:`~.performance.Z_UP_TO_Y_UP`: studio ``(x, y, z)`` is BVH ``(x, z, -y)``, which
Blender's BVH importer turns back into the studio frame). The free ends get an
``End Site``: the finger tips and toes (the hand and foot bone ends), and the top of the
head.

Channels: the root ``Xposition Yposition Zposition Zrotation Xrotation Yrotation``, every
other joint ``Zrotation Xrotation Yrotation``, angles in degrees. A joint's local matrix
is ``R = Rz(z) @ Rx(x) @ Ry(y)`` (the channels' order, applied from the parent's side),
its world transform ``W = W_parent @ T(OFFSET) @ R`` (the root's ``T`` is its position
channels). One motion line per frame index from the first to the last (a frame missing
from ``poses.json`` repeats the one before it). Z-X-Y is the order of the CMU motion-capture BVH files that most tools read.
"""

from __future__ import annotations

import os

import numpy as np
from scipy.spatial.transform import Rotation

from toolkit.body.skeleton import JOINT_NAMES, JOINT_PARENTS, SEGMENT_END, SEGMENT_JOINT, SEGMENT_NAMES
from toolkit.fileio import atomic_write

from .performance import Z_UP_TO_Y_UP, Performance

__all__ = ["bvh_text", "write_bvh", "BVH_ROTATION_ORDER"]

BVH_ROTATION_ORDER = "ZXY"
"""The rotation channels' order: ``R = Rz @ Rx @ Ry``."""

_C = Z_UP_TO_Y_UP


def _end_sites(perf: Performance) -> dict[int, np.ndarray]:
    """Bind offset of each free end from its joint (studio frame) [m]."""
    ends: dict[int, np.ndarray] = {}
    sk = perf.model.skeleton
    for s, e in enumerate(SEGMENT_END):
        if e < 0:  # hands and feet: the bone's free end, scaled like the bone
            ends[SEGMENT_JOINT[s]] = sk.bone_vectors[s] * perf.shape.bone_scales[s]
    head = JOINT_NAMES.index("head")
    hv = perf.bind_vertices[perf.model.vertex_segment == SEGMENT_NAMES.index("head")]
    ends[head] = np.array([0.0, 0.0, float(hv[:, 2].max() - perf.bind_joints[head, 2])])
    return ends


def bvh_text(perf: Performance) -> str:
    """The BVH file of a performance as text (see the module docstring)."""
    if not isinstance(perf, Performance):
        raise TypeError(f"perf must be a Performance, got {type(perf).__name__}")
    children: dict[int, list[int]] = {j: [] for j in range(len(JOINT_NAMES))}
    for j, p in enumerate(JOINT_PARENTS):
        if p >= 0:
            children[p].append(j)
    offs = perf.offsets @ _C.T
    ends = {j: v @ _C.T for j, v in _end_sites(perf).items()}
    order: list[int] = []
    lines = ["HIERARCHY"]

    def fmt(v: np.ndarray) -> str:
        return " ".join(f"{x:.6f}" for x in v)

    def emit(j: int, depth: int) -> None:
        ind = "  " * depth
        order.append(j)
        if j == 0:
            lines.append(f"ROOT {JOINT_NAMES[j]}")
            lines.append("{")
            lines.append(f"{ind}  OFFSET {fmt(np.zeros(3))}")
            lines.append(f"{ind}  CHANNELS 6 Xposition Yposition Zposition Zrotation Xrotation Yrotation")
        else:
            lines.append(f"{ind}JOINT {JOINT_NAMES[j]}")
            lines.append(f"{ind}{{")
            lines.append(f"{ind}  OFFSET {fmt(offs[j])}")
            lines.append(f"{ind}  CHANNELS 3 Zrotation Xrotation Yrotation")
        for c in children[j]:
            emit(c, depth + 1)
        if not children[j]:
            e = ends.get(j, np.zeros(3))
            lines.extend([f"{ind}  End Site", f"{ind}  {{", f"{ind}    OFFSET {fmt(e)}", f"{ind}  }}"])
        lines.append(f"{ind}}}")

    emit(0, 0)
    # BVH has one frame time: a gap in the frames holds the frame before it.
    rows = perf.consecutive_index
    k = len(rows)
    R = _C @ perf.local_rotations[rows][:, order] @ _C.T
    eul = Rotation.from_matrix(R.reshape(-1, 3, 3)).as_euler(BVH_ROTATION_ORDER, degrees=True).reshape(k, len(order), 3)
    root = perf.poses[rows, :3] @ _C.T
    lines += ["MOTION", f"Frames: {k}", f"Frame Time: {1.0 / perf.fps:.8f}"]
    motion = np.concatenate([root, eul.reshape(k, -1)], axis=1)
    lines += [" ".join(f"{x:.6f}" for x in row) for row in motion]
    return "\n".join(lines) + "\n"


def write_bvh(perf: Performance, path: str | os.PathLike) -> None:
    """Write the skeleton motion of a performance as a BVH file (module docstring)."""
    atomic_write(path, bvh_text(perf))  # ASCII text: whole or not at all

"""Pose2Sim/OpenSim ``.trc`` marker export of the 13 anatomical joints of a performance.

The 13 joints of FORMATS.md (``poses.json`` positions, the joint centres of the body
model of Sect. 5), tab separated, metres, in OpenSim's +Y-up frame the way Pose2Sim
converts a Z-up world (``zup2yup``): studio ``(x, y, z)`` is TRC ``(y, z, x)``, so an
actor facing the studio's +Y faces OpenSim's +X with the right side towards +Z. Marker
names are Pose2Sim's (``Head``, ``RShoulder``, ...); ``Frame#`` is the frame index + 1,
``Time`` is ``frame / fps`` [s], the take's clock, as the other formats place a frame
(a reconstruction of frames 3:6 starts at ``3 / fps``).
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np

from toolkit.body.skeleton import JOINT_NAMES
from toolkit.fileio import atomic_write

from .performance import Performance

__all__ = ["MARKER_JOINTS", "TRC_NAMES", "trc_text", "write_trc", "read_trc"]

MARKER_JOINTS: tuple[str, ...] = (
    "head", "shoulder_l", "shoulder_r", "elbow_l", "elbow_r", "wrist_l", "wrist_r",
    "hip_l", "hip_r", "knee_l", "knee_r", "ankle_l", "ankle_r",
)  # fmt: skip
"""The 13 joints of FORMATS.md, in the order the markers are written."""
TRC_NAMES: tuple[str, ...] = (
    "Head", "LShoulder", "RShoulder", "LElbow", "RElbow", "LWrist", "RWrist",
    "LHip", "RHip", "LKnee", "RKnee", "LAnkle", "RAnkle",
)  # fmt: skip
"""Pose2Sim's marker names of :data:`MARKER_JOINTS`."""

_ZUP_TO_OPENSIM = np.array([[0.0, 1.0, 0.0], [0.0, 0.0, 1.0], [1.0, 0.0, 0.0]])


def _markers(perf: Performance) -> np.ndarray:
    return perf.joints[:, [JOINT_NAMES.index(j) for j in MARKER_JOINTS]]


def trc_text(perf: Performance, *, file_name: str = "performance.trc") -> str:
    """The ``.trc`` file of a performance's 13 joints as text."""
    if not isinstance(perf, Performance):
        raise TypeError(f"perf must be a Performance, got {type(perf).__name__}")
    M = _markers(perf) @ _ZUP_TO_OPENSIM.T
    k, m = M.shape[:2]
    rate = f"{perf.fps:g}"
    lines = [
        f"PathFileType\t4\t(X/Y/Z)\t{file_name}",
        "DataRate\tCameraRate\tNumFrames\tNumMarkers\tUnits\tOrigDataRate\tOrigDataStartFrame\tOrigNumFrames",
        f"{rate}\t{rate}\t{k}\t{m}\tm\t{rate}\t{int(perf.frames[0]) + 1}\t{k}",
        "Frame#\tTime\t" + "\t\t\t".join(TRC_NAMES) + "\t\t\t",
        "\t\t" + "\t".join(f"X{i + 1}\tY{i + 1}\tZ{i + 1}" for i in range(m)),
        "",
    ]
    times = perf.frames / perf.fps  # the take's clock: frame f at f / fps, in every format
    for i in range(k):
        vals = "\t".join(f"{x:.7f}" for x in M[i].reshape(-1))
        lines.append(f"{int(perf.frames[i]) + 1}\t{times[i]:.6f}\t{vals}")
    return "\n".join(lines) + "\n"


def write_trc(perf: Performance, path: str | os.PathLike) -> None:
    """Write the 13 joints of a performance as a Pose2Sim/OpenSim ``.trc`` file."""
    p = Path(path)
    atomic_write(p, trc_text(perf, file_name=p.name))  # ASCII text: whole or not at all


def read_trc(path: str | os.PathLike) -> tuple[tuple[str, ...], np.ndarray, np.ndarray]:
    """Read a ``.trc`` file back into the studio frame.

    Returns
    -------
    names : tuple of str
        Marker names.
    times : (k,) float
        [s].
    markers : (k, m, 3) float
        Positions [m], studio frame (+Z up), the inverse of :func:`write_trc`'s axes.
    """
    p = os.fspath(path)
    with open(p, encoding="ascii") as fh:
        head = [fh.readline() for _ in range(5)]
    if not head[0].startswith("PathFileType"):
        raise ValueError(f"{p}: not a .trc file (no PathFileType line)")
    names = tuple(n for n in head[3].rstrip("\n").split("\t")[2:] if n)
    units = head[2].split("\t")[4].strip()
    data = np.loadtxt(p, skiprows=5, ndmin=2)
    scale = {"m": 1.0, "mm": 1e-3, "cm": 1e-2}.get(units)
    if scale is None:
        raise ValueError(f"{p}: unknown units {units!r}")
    M = data[:, 2:].reshape(len(data), len(names), 3) * scale
    return names, data[:, 1], M @ _ZUP_TO_OPENSIM

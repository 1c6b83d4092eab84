"""EasyMocap-style ``keypoints3d`` export of the joints of a performance.

A folder with one ``<frame>.json`` (``%06d``) per frame in EasyMocap's layout
``[{"id": 0, "keypoints3d": [[x, y, z, confidence] x 25]}]``, OpenPose BODY_25 order
(:data:`ingest.keypoints.protocol.BODY25_NAMES`), studio frame (+Z up), metres. The 12
limb joints of FORMATS.md (the body model's joint centres, Sect. 5) get confidence 1;
``mid_hip`` and ``neck`` are the midpoints of the hips and of the shoulders (confidence
1); the face, toe and heel points, and the head centre, which BODY_25 lacks, do not
exist there: zeros with confidence 0, EasyMocap's convention for a missing point.
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np

from ingest.keypoints.protocol import BODY25_NAMES
from toolkit.body.skeleton import JOINT_NAMES
from toolkit.fileio import read_json, write_json

from .performance import Performance
from .trc import MARKER_JOINTS

__all__ = ["BODY25_NAMES", "write_keypoints3d", "read_keypoints3d"]


def write_keypoints3d(perf: Performance, folder: str | os.PathLike) -> None:
    """Write EasyMocap-style ``keypoints3d``: ``folder/<frame>.json`` per frame."""
    if not isinstance(perf, Performance):
        raise TypeError(f"perf must be a Performance, got {type(perf).__name__}")
    out = Path(folder)
    out.mkdir(parents=True, exist_ok=True)
    J = {n: perf.joints[:, i] for i, n in enumerate(JOINT_NAMES)}
    # BODY_25's names are "left_knee" where the body model's are "knee_l".
    ours = {("left_" if j.endswith("_l") else "right_") + j[:-2]: j for j in MARKER_JOINTS if j[-2:] in ("_l", "_r")}
    for i, f in enumerate(perf.frames):
        pts = np.zeros((len(BODY25_NAMES), 4))
        for b, name in enumerate(BODY25_NAMES):
            if name in ours:
                pts[b, :3] = J[ours[name]][i]
            elif name == "mid_hip":
                pts[b, :3] = 0.5 * (J["hip_l"][i] + J["hip_r"][i])
            elif name == "neck":
                pts[b, :3] = 0.5 * (J["shoulder_l"][i] + J["shoulder_r"][i])
            else:
                continue
            pts[b, 3] = 1.0
        doc = [{"id": 0, "keypoints3d": [[round(float(x), 7) for x in row] for row in pts]}]
        write_json(out / f"{int(f):06d}.json", doc)  # strict JSON


def read_keypoints3d(folder: str | os.PathLike) -> tuple[np.ndarray, np.ndarray]:
    """Read a ``keypoints3d`` folder back: frames (k,) int and points (k, 25, 4) of person 0."""
    out = Path(folder)
    files = sorted(out.glob("*.json"))
    if not files:
        raise ValueError(f"{out}: no keypoints3d JSON files")
    frames, pts = [], []
    for fp in files:
        doc = read_json(fp, missing="no such keypoints3d file")  # strict: regular file, no NaN
        try:
            p = np.array(doc[0]["keypoints3d"], dtype=np.float64)
            frame = int(fp.stem)
        except (KeyError, IndexError, TypeError, ValueError) as exc:
            raise ValueError(f"{fp}: not an EasyMocap keypoints3d file ({exc})") from None
        if p.shape != (len(BODY25_NAMES), 4):
            raise ValueError(f"{fp}: not an EasyMocap keypoints3d file (points of shape {p.shape}, expected "
                             f"({len(BODY25_NAMES)}, 4))")
        pts.append(p)
        frames.append(frame)
    return np.array(frames), np.stack(pts)

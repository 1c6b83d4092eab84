"""The file ``OUT/keypoints3d.json`` (``studiocap-keypoints3d/1``, FORMATS.md): a take's 3D keypoints.

:func:`write_keypoints3d` / :func:`read_keypoints3d`: per frame, the triangulated points
(:class:`Keypoints3DFrame`), their confidences and the RMS reprojection error per camera.
"""

from __future__ import annotations

import os
from collections.abc import Sequence
from pathlib import Path
from typing import Any, NamedTuple

import numpy as np

from ..checks import check_array, check_finite_number
from ..fileio import read_json, write_json

__all__ = [
    "KEYPOINTS3D_FORMAT",
    "Keypoints3DFrame",
    "Keypoints3D",
    "write_keypoints3d",
    "read_keypoints3d",
]

KEYPOINTS3D_FORMAT = "studiocap-keypoints3d/1"
#: The largest keypoint coordinate a keypoints3d file may hold [m] (a studio spans metres).
MAX_KEYPOINT_M = 1e4


class Keypoints3DFrame(NamedTuple):
    """One frame of ``keypoints3d.json``.

    Attributes
    ----------
    frame : int
    points : (k, 3) float64
        World positions [m]; NaN rows for points that could not be triangulated.
    confidence : (k,) float64
    reprojection_px : dict of str to float
        RMS reprojection error per camera [px] (cameras without a value are absent).
    """

    frame: int
    points: np.ndarray
    confidence: np.ndarray
    reprojection_px: dict[str, float]


class Keypoints3D(NamedTuple):
    """Contents of ``keypoints3d.json``: the point names and the frames."""

    names: tuple[str, ...]
    frames: list[Keypoints3DFrame]


def write_keypoints3d(path: str | os.PathLike, names: Sequence[str], frames: Sequence[Keypoints3DFrame]) -> Path:
    """Write ``keypoints3d.json`` (``studiocap-keypoints3d/1``, FORMATS.md): strict JSON.

    Parameters
    ----------
    path : path
        The file; written to a temporary name and renamed into place.
    names : sequence of str, length k
    frames : sequence of Keypoints3DFrame
        Each with ``points (k, 3)``; NaN points are written ``null``.

    Returns
    -------
    Path
    """
    names = [str(n) for n in names]
    k = len(names)
    out = []
    for i, fr in enumerate(frames):
        P = check_array(fr.points, name=f"frames[{i}].points", shape=(k, 3), finite=False)
        c = check_array(fr.confidence, name=f"frames[{i}].confidence", shape=(k,), finite=False)
        pts: list[Any] = []
        for p, ci in zip(P, c):
            if np.all(np.isfinite(p)):
                pts.append([round(float(v), 6) for v in p] + [round(float(np.clip(np.nan_to_num(ci), 0, 1)), 4)])
            else:
                pts.append(None)
        rep = {str(cam): round(float(v), 3) for cam, v in dict(fr.reprojection_px).items() if np.isfinite(v)}
        out.append({"frame": int(fr.frame), "points": pts, "reprojection_px": rep})
    doc = {"format": KEYPOINTS3D_FORMAT, "names": names, "frames": out}
    p = Path(path)
    p.parent.mkdir(parents=True, exist_ok=True)
    return write_json(p, doc)


def read_keypoints3d(path: str | os.PathLike) -> Keypoints3D:
    """Read ``keypoints3d.json``.

    Raises
    ------
    ValueError
        Naming the file: not JSON, an unknown format tag, or a malformed frame.
    """
    p = Path(path)
    doc = read_json(p, missing="no such keypoints3d file")  # strict: regular file, UTF-8, no NaN
    fmt = doc.get("format") if isinstance(doc, dict) else None
    if not isinstance(fmt, str) or fmt.rsplit("/", 1)[0] != KEYPOINTS3D_FORMAT.rsplit("/", 1)[0]:
        raise ValueError(f"{p}: not a keypoints3d file (format {fmt!r}, expected {KEYPOINTS3D_FORMAT!r})")
    if fmt.rsplit("/", 1)[-1] != "1":
        raise ValueError(f"{p}: unknown version {fmt!r} (this version reads {KEYPOINTS3D_FORMAT!r})")
    names = doc.get("names")
    if not isinstance(names, list) or not all(isinstance(n, str) for n in names):
        raise ValueError(f"{p}: names must be a list of strings")
    rows = doc.get("frames", [])
    if not isinstance(rows, list):
        raise ValueError(f"{p}: frames must be a list")
    frames, seen = [], set()
    for i, fr in enumerate(rows):
        try:
            f = fr["frame"]
            if isinstance(f, bool) or not isinstance(f, int) or f < 0:
                raise ValueError(f"'frame' must be a whole number >= 0, got {f!r}")  # 1.5 was read as 1
            if f in seen:
                raise ValueError(f"frame {f} is listed twice")
            seen.add(f)
            pts = fr["points"]
            if len(pts) != len(names):
                raise ValueError(f"{len(pts)} points for {len(names)} names")
            P = np.full((len(names), 3), np.nan)
            c = np.zeros(len(names))
            for j, q in enumerate(pts):
                if q is not None:
                    if not isinstance(q, list) or len(q) not in (3, 4):
                        raise ValueError(f"point {j} must be [x, y, z] or [x, y, z, confidence] or null")
                    P[j] = [check_finite_number(v, name=f"point {j}", minimum=-MAX_KEYPOINT_M, maximum=MAX_KEYPOINT_M)
                            for v in q[:3]]
                    c[j] = check_finite_number(q[3], name=f"point {j} confidence", minimum=0.0,
                                               maximum=1.0) if len(q) > 3 else 1.0
            rep = {str(k): check_finite_number(v, name=f"reprojection_px of {k}", minimum=0.0)
                   for k, v in dict(fr.get("reprojection_px", {})).items()}
            frames.append(Keypoints3DFrame(f, P, c, rep))
        except (KeyError, TypeError, ValueError, IndexError) as exc:
            raise ValueError(f"{p}: frames[{i}] is malformed ({exc})") from None
    return Keypoints3D(tuple(names), frames)

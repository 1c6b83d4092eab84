"""anipose / aniposelib ``calibration.toml`` (also Pose2Sim's calibration files): read and write.

The layout is aniposelib's ``CameraGroup.dump``: one ``[cam_i]`` table per camera with
``name``, ``size = [width, height]``, ``matrix`` (3x3 [px]), ``distortions``,
``rotation`` (Rodrigues vector) and ``translation``, world -> camera in OpenCV's camera
frame (``X_cam = R X_world + t``), and a ``[metadata]`` table. That is studiocap's own
convention, so nothing is converted; studiocap's ``rig.toml`` is a superset of it.

Units are the calibration board's: metres when the board was given in metres (Pose2Sim),
but anipose users often give the square size in mm; the world is the board's or the first
camera's frame unless a floor was set, so +Z may not be up. Neither is recorded in the file:
:func:`calib.formats.check_rig_axes` checks them.

Distortion: 5 values ``k1 k2 p1 p2 k3``; fewer are padded with zeros. Fisheye cameras
(``fisheye = true``, OpenCV's 4-coefficient fisheye model) cannot be represented by studiocap's
pinhole model and are refused. aniposelib orders cameras by the section names sorted as
text (``cam_10`` before ``cam_2``); studiocap reads and writes them in numeric order.
The writer drops studiocap's colour transforms and ``error_px`` keeps as
``metadata.error``.
"""

from __future__ import annotations

import math
import os
from pathlib import Path
from typing import Any

import numpy as np

from toolkit.camera import Rig, read_rig
from toolkit.fileformat import read_toml

__all__ = ["read_anipose", "write_anipose"]


def read_anipose(path: str | os.PathLike) -> Rig:
    """Read an aniposelib ``calibration.toml`` into a Rig.

    Raises
    ------
    ValueError
        A missing or broken file, a fisheye camera, missing keys; the message names the file.
    """
    p = os.fspath(path)
    data = read_toml(p, missing="no such anipose calibration file")
    for key, sec in data.items():
        if key.startswith("cam_") and isinstance(sec, dict) and sec.get("fisheye"):
            raise ValueError(f"{p}: [{key}] is a fisheye camera, which studiocap's pinhole model "
                             "(k1 k2 p1 p2 k3) cannot represent")
    rig = read_rig(p)
    meta = dict(rig.metadata)
    err = meta.pop("error", None)
    error_px = rig.error_px
    if error_px is None and isinstance(err, (int, float)) and math.isfinite(err) and err > 0:
        error_px = float(err)
    return Rig(cameras=rig.cameras, error_px=error_px, metadata={k: v for k, v in meta.items() if k in ("adjusted",)})


def _floats(a: Any) -> Any:
    return np.asarray(a, dtype=float).tolist()


def write_anipose(rig: Rig, path: str | os.PathLike) -> Path:
    """Write ``rig`` as aniposelib's ``calibration.toml`` (loadable by ``CameraGroup.load``); returns the path."""
    import tomli_w

    if not isinstance(rig, Rig):
        raise TypeError(f"rig must be a Rig, got {type(rig).__name__}")
    doc: dict[str, Any] = {}
    for i, c in enumerate(rig):
        doc[f"cam_{i}"] = {"name": c.name, "size": [int(c.width), int(c.height)], "matrix": _floats(c.K),
                           "distortions": _floats(c.dist), "rotation": _floats(c.rvec),
                           "translation": _floats(c.t), "fisheye": False}
    err = rig.error_px if rig.error_px is not None and math.isfinite(rig.error_px) else 0.0
    doc["metadata"] = {"adjusted": False, "error": float(err)}
    out = Path(path)
    out.parent.mkdir(parents=True, exist_ok=True)
    with open(out, "wb") as f:
        tomli_w.dump(doc, f)
    return out

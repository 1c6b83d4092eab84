"""caliscope's ``camera_array.toml`` (also the camera tables of its ``config.toml``): read and write.

Layout: one table per camera, ``[cameras.<id>]`` (older versions: ``[cam_<port>]``) with
``cam_id`` (or ``port``), ``size = [width, height]``, ``matrix`` (3x3 [px]),
``distortions`` (OpenCV ``k1 k2 p1 p2 k3``), ``rotation`` (3x3 matrix; a Rodrigues vector is
accepted too) and ``translation``, world -> camera in OpenCV's camera frame
(``X_cam = R X_world + t``: caliscope chains ``cv2.stereoCalibrate`` results from an anchor
camera placed at the origin; checked against the reference session in ``../shared``: with
that convention studiocap's own calibration of its footage agrees within 0.5 degrees).
Units are metres (the board's square size is given in cm and converted by caliscope).

Axes: until a world origin is set in caliscope the world is the anchor camera's frame
(+Y down, +Z forward), as in the reference session: :func:`calib.formats.check_rig_axes`
says so. Cameras are named ``cam_<id>`` (caliscope's video files are ``cam_<id>.mp4``);
the writer takes the id from such a name (``cam01`` too), else the camera's index, and
adds a ``name`` key (caliscope ignores it) that the reader prefers, so names survive. Lost on import:
``rotation_count`` (caliscope's display rotation, the calibration is of the unrotated
frames), ``exposure``, ``grid_count``, ``verified_resolutions``, per-camera ``error``
(kept as the rig's mean error). Cameras marked ``ignore = true`` are left out; fisheye
cameras (``fisheye = true`` in newer versions) are refused.
"""

from __future__ import annotations

import math
import os
import re
from pathlib import Path
from typing import Any

import cv2
import numpy as np

from toolkit.camera import Camera, Rig
from toolkit.fileformat import read_toml

__all__ = ["read_caliscope", "write_caliscope"]


def _tables(data: dict, path: str) -> list[tuple[str, dict]]:
    if isinstance(data.get("cameras"), dict):
        tabs = [(f"cameras.{k}", v) for k, v in data["cameras"].items() if isinstance(v, dict)]
    else:
        tabs = [(k, v) for k, v in data.items() if k.startswith("cam_") and isinstance(v, dict)]
    if not tabs:
        raise ValueError(f"{path}: no caliscope camera tables ([cameras.N] or [cam_N])")
    return tabs


def _id(key: str, sec: dict, path: str) -> int:
    for k in ("cam_id", "port"):
        if k in sec:
            v = sec[k]
            try:
                if isinstance(v, bool) or (isinstance(v, float) and not v.is_integer()):
                    raise ValueError  # 1.5 or true is no camera number (int() would cut it to 1)
                return int(v)
            except (TypeError, ValueError, OverflowError):  # OverflowError: inf
                raise ValueError(f"{path}: [{key}] {k} = {sec[k]!r} is not an integer") from None
    m = re.search(r"(\d+)$", key)
    if m is None:
        raise ValueError(f"{path}: [{key}] lacks cam_id")
    return int(m.group(1))


def _array(sec: dict, key: str, table: str, path: str, sizes: tuple[int, ...]) -> np.ndarray:
    try:
        a = np.asarray(sec[key], dtype=float)
    except (TypeError, ValueError):
        a = None
    if a is None or a.size not in sizes:
        raise ValueError(f"{path}: [{table}] {key} must be {' or '.join(map(str, sizes))} numbers, got {sec[key]!r}")
    return a


def read_caliscope(path: str | os.PathLike) -> Rig:
    """Read caliscope's ``camera_array.toml`` into a Rig, cameras in id order, named ``cam_<id>``.

    Raises
    ------
    ValueError
        A missing or broken file, a camera without extrinsics, a fisheye camera; the message
        names the file and the table.
    """
    p = os.fspath(path)
    data = read_toml(p, missing="no such caliscope camera file")
    cams, errors = [], []
    for key, sec in sorted(_tables(data, p), key=lambda kv: _id(kv[0], kv[1], p)):
        ignore = sec.get("ignore", False)
        if not isinstance(ignore, bool):
            raise ValueError(f"{p}: [{key}] ignore must be true or false, got {ignore!r}")
        if ignore:
            continue
        if sec.get("fisheye", False):
            raise ValueError(f"{p}: [{key}] is a fisheye camera, which studiocap's pinhole model cannot represent")
        for k in ("size", "matrix", "rotation", "translation"):
            if k not in sec:
                what = "extrinsics (not yet calibrated?)" if k in ("rotation", "translation") else "key"
                raise ValueError(f"{p}: [{key}] lacks the {what} {k!r}")
        try:
            R = _array(sec, "rotation", key, p, (9, 3))
            R = cv2.Rodrigues(R.reshape(3, 1))[0] if R.size == 3 else R.reshape(3, 3)
            name = sec.get("name") or f"cam_{_id(key, sec, p)}"  # "name": written by studiocap only
            K = _array(sec, "matrix", key, p, (9,)).reshape(3, 3)
            dist = _array(sec, "distortions", key, p, (0, 1, 2, 3, 4, 5)) if "distortions" in sec else np.zeros(5)
            t = _array(sec, "translation", key, p, (3,)).ravel()
            cams.append(Camera(name=str(name), size=tuple(sec["size"]), K=K, dist=dist, R=R, t=t))
        except (TypeError, ValueError) as exc:
            raise ValueError(f"{p}: [{key}] {exc}") from None
        e = sec.get("error")
        if isinstance(e, (int, float)) and math.isfinite(e) and e > 0:  # 0: not calibrated (or written without one)
            errors.append(float(e))
    if not cams:
        raise ValueError(f"{p}: every camera is marked ignore = true")
    try:
        return Rig(cameras=tuple(cams), error_px=float(np.mean(errors)) if len(errors) == len(cams) else None)
    except ValueError as exc:
        raise ValueError(f"{p}: {exc}") from None


def _floats(a: Any) -> Any:
    return np.asarray(a, dtype=float).tolist()


def write_caliscope(rig: Rig, path: str | os.PathLike) -> Path:
    """Write ``rig`` as caliscope's ``camera_array.toml`` (every key caliscope's loader reads); returns the path."""
    import tomli_w

    if not isinstance(rig, Rig):
        raise TypeError(f"rig must be a Rig, got {type(rig).__name__}")
    ids = []
    for i, c in enumerate(rig):
        m = re.fullmatch(r"cam_?(\d+)", c.name)
        ids.append(int(m.group(1)) if m else i)
    if len(set(ids)) != len(ids):
        ids = list(range(len(rig)))
    err = rig.error_px if rig.error_px is not None and math.isfinite(rig.error_px) else 0.0
    cameras = {}
    for cid, c in zip(ids, rig):
        cameras[str(cid)] = {"cam_id": cid, "name": c.name, "rotation_count": 0, "error": float(err), "exposure": 0, "grid_count": 0,
                             "ignore": False, "size": [int(c.width), int(c.height)], "matrix": _floats(c.K),
                             "distortions": _floats(c.dist), "translation": _floats(c.t), "rotation": _floats(c.R),
                             "verified_resolutions": [[int(c.width), int(c.height)]]}
    out = Path(path)
    out.parent.mkdir(parents=True, exist_ok=True)
    with open(out, "wb") as f:
        tomli_w.dump({"cameras": cameras}, f)
    return out

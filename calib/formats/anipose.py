"""anipose / aniposelib ``calibration.toml`` (also Pose2Sim's, and FreeMoCap's to read): read and write.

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

FreeMoCap's ``<recording>_camera_calibration.toml`` is this format with more keys, and is read
here (``freemocap/.../anipose_camera_calibration``, ``core/tasks/calibration/shared/calibration_toml.py``):
FreeMoCap 1.x dumps an aniposelib ``CameraGroup`` (``[cam_i]`` tables) with
``metadata.charuco_square_size``; later versions name each table by its camera id (``id``
overrides ``name``, cameras in ``index`` order) and add ``world_orientation`` and
``world_position`` (derived, ignored here) and ``[metadata.board] square_length_mm``. Its
translations are in the board's unit, which FreeMoCap asks in millimetres; the file says which:
``square_length_mm`` means millimetres, and a ``charuco_square_size`` above 1 is a square in
millimetres (no board square is under 1 mm or over 1 m), so such files are converted to metres.
Its world is camera 0's frame unless a ground plane was set (+Z then not up:
:func:`calib.formats.check_rig_axes` says so).
"""

from __future__ import annotations

import math
import os
import re
from pathlib import Path
from typing import Any

import numpy as np

from toolkit.camera import Rig
from toolkit.rig_file import camera_from_table, read_rig
from toolkit.fileformat import read_toml
from toolkit.fileio import natural_key

__all__ = ["read_anipose", "write_anipose", "looks_like_anipose"]


def _camera_tables(data: dict) -> list[tuple[str, dict]]:
    """The camera tables in rig order: aniposelib's ``[cam_i]`` by number, else (FreeMoCap's
    tables named by camera id) every table but ``[metadata]``, by ``index`` where each has one."""
    numbered = [(k, v) for k, v in data.items() if re.fullmatch(r"cam_\d+", k) and isinstance(v, dict)]
    if numbered:
        return sorted(numbered, key=lambda kv: int(kv[0][4:]))
    tabs = sorted(((k, v) for k, v in data.items() if k != "metadata" and isinstance(v, dict)),
                  key=lambda kv: natural_key(kv[0]))
    if all(isinstance(v.get("index"), int) and not isinstance(v.get("index"), bool) for _, v in tabs):
        tabs.sort(key=lambda kv: kv[1]["index"])
    return [(k, {**v, "name": v["id"]} if isinstance(v.get("id"), str) else v) for k, v in tabs]


def looks_like_anipose(data: dict) -> bool:
    """True for a parsed TOML document whose tables (``[metadata]`` aside) are all camera
    tables: a ``name`` and a ``matrix``, ``rotation`` or ``translation`` (aniposelib, FreeMoCap)."""
    tabs = _camera_tables(data)
    return bool(tabs) and all("name" in v and any(k in v for k in ("matrix", "rotation", "translation")) for _, v in tabs)


def _unit_m(meta: dict) -> float:
    """Metres per translation unit: FreeMoCap's board says millimetres, else metres (not known)."""
    board = meta.get("board")
    if isinstance(board, dict) and "square_length_mm" in board:
        return 1e-3
    square = meta.get("charuco_square_size")
    if isinstance(square, (int, float)) and not isinstance(square, bool) and math.isfinite(square) and square > 1:
        return 1e-3
    return 1.0


def _error_px(meta: dict) -> float | None:
    """aniposelib's ``error`` or FreeMoCap's ``reprojection_error_px`` [px], when a number > 0."""
    for key in ("reprojection_error_px", "error"):
        err = meta.get(key)
        if isinstance(err, (int, float)) and not isinstance(err, bool) and math.isfinite(err) and err > 0:
            return float(err)
    return None


def read_anipose(path: str | os.PathLike) -> Rig:
    """Read an aniposelib (or FreeMoCap) ``calibration.toml`` into a Rig, translations in metres.

    ``[cam_i]`` files go through :func:`toolkit.rig_file.read_rig` (its checks: numbering, units
    and up axis other than metres and +Z refused); FreeMoCap's tables named by camera are read
    table by table. FreeMoCap's millimetres are converted (module docstring).

    Raises
    ------
    ValueError
        A missing or broken file, a fisheye camera, missing keys; the message names the file.
    """
    p = os.fspath(path)
    data = read_toml(p, missing="no such anipose calibration file")
    meta = data.get("metadata", {})
    if not isinstance(meta, dict):
        raise ValueError(f"{p}: [metadata] must be a table, got {type(meta).__name__}")
    tables = _camera_tables(data)
    if not tables:
        raise ValueError(f"{p}: no camera tables ([cam_i], or FreeMoCap's tables named by camera)")
    for key, sec in tables:
        if sec.get("fisheye"):
            raise ValueError(f"{p}: [{key}] is a fisheye camera, which studiocap's pinhole model "
                             "(k1 k2 p1 p2 k3) cannot represent")
    if re.fullmatch(r"cam_\d+", tables[0][0]):
        rig = read_rig(p)
        cams, error_px = rig.cameras, rig.error_px
    else:
        cams, error_px = tuple(camera_from_table(sec, path=p, table=key) for key, sec in tables), None
    unit_m = _unit_m(meta)
    if unit_m != 1.0:
        cams = tuple(c.with_pose(c.R, c.t * unit_m) for c in cams)
    try:
        return Rig(cameras=cams, error_px=error_px if error_px is not None else _error_px(meta),
                   metadata={k: v for k, v in meta.items() if k in ("adjusted",)})
    except ValueError as exc:
        raise ValueError(f"{p}: {exc}") from None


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

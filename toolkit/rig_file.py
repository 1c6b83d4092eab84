"""The rig file ``rig.toml``: read and written (``docs/FORMATS.md``).

A superset of aniposelib's ``calibration.toml``: ``[metadata]`` with ``format =
"studiocap-rig/1"`` and one ``[cam_i]`` section per camera, in rig order (``name``, ``size``,
``matrix``, ``distortions``, ``rotation`` as a Rodrigues vector, ``translation`` in metres,
optionally ``color_transform``). Metadata that would change what the numbers mean (other
units, another up axis) is refused, never ignored. :func:`camera_from_table` reads one
aniposelib-style camera table for the other rig formats of :mod:`calib.formats` too.
"""

from __future__ import annotations

import math
import os
import warnings
from typing import Any

import cv2
import numpy as np

from .camera import Camera, Rig
from .checks import check_array, check_camera_name, check_image_size
from .fileio import check_format_tag, read_toml, write_toml

__all__ = ["RIG_FORMAT", "RIG_MEANING", "RigFileError", "camera_from_table", "read_rig", "write_rig"]

RIG_FORMAT = "studiocap-rig/1"


class RigFileError(ValueError):
    """A rig file that cannot be read: the message names the file and the problem."""


#: The ``[metadata]`` keys of a rig file that would change what its numbers mean, and the
#: one meaning studiocap reads (any spelling in the tuple; the first is what it writes).
#: Another value is refused, never ignored (a rig in millimetres read as metres).
RIG_MEANING = {"units": (("m", "metre", "metres", "meter", "meters"), "metres: convert the translations to metres"),
               "up": (("+z", "z"), "a world with +Z up: rotate the world so that +Z is up")}


def _check_rig_meaning(table: dict, path: str, *, where: str) -> None:
    """Refuse ``units`` and ``up`` values of ``table`` other than those of :data:`RIG_MEANING`."""
    for key, (allowed, fix) in RIG_MEANING.items():
        if key not in table:
            continue
        v = table[key]
        if not isinstance(v, str) or v.strip().lower() not in allowed:
            raise RigFileError(f"{path}: {where}{key} = {v!r} is not supported; studiocap reads rigs in {fix} "
                               f"and set {key} = \"{allowed[0]}\"")


def _need(section: dict, key: str, path: str, sec: str) -> Any:
    if key not in section:
        raise RigFileError(f"{path}: [{sec}] lacks the key {key!r}")
    return section[key]


def camera_from_table(section: Any, *, path: str | os.PathLike, table: str) -> Camera:
    """One camera from an aniposelib-style table (``name``, ``size``, ``matrix``,
    ``distortions``, ``rotation`` as a Rodrigues vector, ``translation``, optional
    ``color_transform``), world -> camera as :class:`Camera`.

    Parameters
    ----------
    section : dict
        The parsed table.
    path : path
        The file, named in every error.
    table : str
        The table's name, named in every error (``cam_0``).

    Raises
    ------
    RigFileError
        ``"<path>: [<table>] <problem>"``: not a table, a missing key, a wrong shape.
    """
    path = os.fspath(path)
    if not isinstance(section, dict):
        raise RigFileError(f"{path}: [{table}] must be a table, got {type(section).__name__}")
    s, k = section, table
    try:
        cam = Camera(
            name=check_camera_name(_need(s, "name", path, k), name="name"),
            size=tuple(_need(s, "size", path, k)),
            K=np.asarray(_need(s, "matrix", path, k), dtype=float),
            dist=np.asarray(_need(s, "distortions", path, k), dtype=float),
            R=cv2.Rodrigues(check_array(_need(s, "rotation", path, k), name="rotation", shape=(3,)))[0],
            t=np.asarray(_need(s, "translation", path, k), dtype=float),
            color_transform=None if "color_transform" not in s else np.asarray(s["color_transform"], dtype=float),
        )
        check_image_size(cam.size, name=f"camera {cam.name!r} size")  # before any image is allocated
    except RigFileError:
        raise
    except (ValueError, TypeError) as exc:
        raise RigFileError(f"{path}: [{k}] {exc}") from None
    return cam


def read_rig(path: str | os.PathLike) -> Rig:
    """Read a ``rig.toml`` (also plain aniposelib ``calibration.toml`` files).

    ``[metadata]`` may hold any keys (kept in ``Rig.metadata``), but ``units`` and ``up``
    only with the meaning studiocap reads, metres and +Z up (:data:`RIG_MEANING`); a
    top-level key other than ``[metadata]`` and the ``[cam_i]`` tables is ignored with a
    warning (``UserWarning``) naming the file.

    Raises
    ------
    RigFileError
        Naming the file and the problem: missing file, bad TOML, unknown format
        version, units other than metres, an up axis other than +Z, missing keys,
        wrong shapes.
    """
    path = os.fspath(path)
    data = read_toml(path, missing="no such rig file", error=RigFileError)
    meta = data.get("metadata", {})
    if not isinstance(meta, dict):
        raise RigFileError(f"{path}: [metadata] must be a table, got {type(meta).__name__} {meta!r}")
    meta = dict(meta)
    if meta.get("format") is not None:  # plain aniposelib files have no tag
        check_format_tag(meta["format"], RIG_FORMAT, path=path, key="metadata.format", error=RigFileError)
    _check_rig_meaning(meta, path, where="metadata.")
    _check_rig_meaning(data, path, where="")  # misplaced, but meant: refused as well
    stray = [k for k in data if k != "metadata" and not k.startswith("cam_")]
    if stray:
        warnings.warn(f"{path}: top-level key(s) {', '.join(map(repr, stray))} ignored (a rig.toml holds "
                      "[metadata] and [cam_0] .. [cam_n] tables)", stacklevel=2)
    keys = [k for k in data if k.startswith("cam_")]
    try:
        keys.sort(key=lambda k: int(k[4:]))
    except ValueError:
        raise RigFileError(f"{path}: camera sections must be named cam_0 .. cam_n, got {keys}") from None
    if not keys:
        raise RigFileError(f"{path}: no [cam_i] sections")
    if [int(k[4:]) for k in keys] != list(range(len(keys))):
        raise RigFileError(f"{path}: camera sections must be numbered cam_0 .. cam_{len(keys) - 1} without gaps, got {keys}")
    cams = [camera_from_table(data[k], path=path, table=k) for k in keys]
    error = meta.pop("error_px", None)
    meta.pop("format", None)
    if error is not None and (isinstance(error, bool) or not isinstance(error, (int, float)) or not math.isfinite(error)
                              or error < 0):
        raise RigFileError(f"{path}: metadata.error_px must be a finite number >= 0, got {error!r}")
    try:
        return Rig(cameras=tuple(cams), error_px=None if error is None else float(error), metadata=meta)
    except (ValueError, TypeError) as exc:
        raise RigFileError(f"{path}: {exc}") from None


def _floats(a: np.ndarray) -> Any:
    return np.asarray(a, dtype=float).tolist()


def write_rig(rig: Rig, path: str | os.PathLike) -> None:
    """Write ``rig`` as ``rig.toml`` (atomically: a temporary file renamed into place)."""
    if not isinstance(rig, Rig):
        raise TypeError(f"rig must be a Rig, got {type(rig).__name__}")
    meta: dict[str, Any] = {"format": RIG_FORMAT, "units": "m", "up": "+z"}
    meta.update({k: v for k, v in rig.metadata.items() if k not in ("format", "error_px")})
    if rig.error_px is not None and math.isfinite(rig.error_px):
        meta["error_px"] = float(rig.error_px)
    doc: dict[str, Any] = {"metadata": meta}
    for i, c in enumerate(rig.cameras):
        sec: dict[str, Any] = {
            "name": c.name,
            "size": [int(c.size[0]), int(c.size[1])],
            "matrix": _floats(c.K),
            "distortions": _floats(c.dist),
            "rotation": _floats(c.rvec),
            "translation": _floats(c.t),
        }
        if c.color_transform is not None:
            sec["color_transform"] = _floats(c.color_transform)
        doc[f"cam_{i}"] = sec
    write_toml(path, doc)

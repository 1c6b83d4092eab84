"""OpenCap's per-camera calibration pickles (``cameraIntrinsicsExtrinsics.pickle``): read and write.

A rig import, not a paper method (the paper assumes a calibrated rig, Sect. 4).

Layout, from OpenCap's own code (``opencap-core/utilsChecker.py``: ``calcIntrinsics`` and
``calcExtrinsics``, ``saveCameraParameters``) and as Pose2Sim reads and writes it
(``Pose2Sim/calibration.py``, ``calib_opencap_fun``; ``Utilities/calib_toml_to_opencap.py``):
one pickled ``dict`` per camera of numpy arrays,

- ``intrinsicMat`` (3, 3) [px] and ``distortion`` (1, 5) ``k1 k2 p1 p2 k3``, as
  ``cv2.calibrateCamera`` returns them;
- ``imageSize`` (2, 1): **height, width** (``np.shape(image)[0:2]``) [px];
- ``rotation`` (3, 3) and ``translation`` (3, 1): ``cv2.solvePnP``'s board pose, so
  **world -> camera** in OpenCV's camera frame (``X_cam = R X_board + t``; OpenCap names it
  ``R_worldFromCamera`` but projects with ``P = K [R | t]``), the translation in the board's
  unit, **millimetres** (Pose2Sim divides by 1000); ``rotation_EulerAngles`` (3, 1) is the
  same rotation as a Rodrigues vector (read when ``rotation`` is missing).

The world is the checkerboard's frame. OpenCap's board usually stands upright against a
wall (board x along its rows, y down the board, z into the wall), so +Z is horizontal:
:func:`calib.formats.check_rig_axes` says so. Pose2Sim turns such a world to stand +Z up
(``X' = Rz(pi) Rx(-pi/2) X``): ``upright_board=True`` does the same. File layouts read: a
folder of ``*.pickle`` files, one per camera named by the file (Pose2Sim's ``camNN.pickle``),
OpenCap's session layout ``Videos/<Cam>/cameraIntrinsicsExtrinsics.pickle`` (named by the
folder), or one file. A file with intrinsics only (``cameraIntrinsics.pickle``) is refused.

Pickle runs code while it loads, so files are loaded by :class:`CalibrationUnpickler`, which
resolves only numpy's array and dtype reconstruction and refuses every other class with an
error naming the file. The writer writes a folder ``<camera>.pickle`` per camera (or one
file), the keys above in OpenCap's shapes, translations in mm. Lost on export: colour
transforms and the rig's error.
"""

from __future__ import annotations

import codecs
import io
import os
import pickle
from pathlib import Path
from typing import Any

import cv2
import numpy as np

from toolkit.camera import Camera, Rig
from toolkit.checks import check_positive
from toolkit.fileio import atomic_write, read_bytes

from .common import camera_files, write_camera_files

__all__ = ["CalibrationUnpickler", "read_opencap", "read_opencap_camera", "write_opencap", "looks_like_opencap_folder"]

SUFFIX = ".pickle"
#: OpenCap's name of a camera's calibration in ``Videos/<Cam>/``.
SESSION_FILE = "cameraIntrinsicsExtrinsics.pickle"
#: No calibration pickle is larger (OpenCap's are about 1 KB).
MAX_BYTES = 1 << 20
# Pose2Sim's turn of an upright board's world to +Z up: X' = Rz(pi) Rx(-pi/2) X.
_UPRIGHT = np.array([[-1.0, 0.0, 0.0], [0.0, 0.0, -1.0], [0.0, -1.0, 0.0]])


def _latin1_encode(text: str, encoding: str = "latin1") -> bytes:
    """``_codecs.encode`` as protocol-2 pickles of arrays use it (bytes as latin-1 text), and nothing else."""
    if codecs.lookup(encoding).name != "iso8859-1":
        raise pickle.UnpicklingError(f"refers to _codecs.encode with the codec {encoding!r}")
    return codecs.encode(text, "latin1")


def _allowed() -> dict[tuple[str, str], Any]:
    core = np._core if hasattr(np, "_core") else np.core  # numpy 2 names numpy.core numpy._core
    table: dict[tuple[str, str], Any] = {("numpy", "ndarray"): np.ndarray, ("numpy", "dtype"): np.dtype,
                                         ("_codecs", "encode"): _latin1_encode}
    for mod in ("numpy.core", "numpy._core"):  # pickles of numpy 1 and 2
        table[(f"{mod}.multiarray", "_reconstruct")] = core.multiarray._reconstruct
        table[(f"{mod}.multiarray", "scalar")] = core.multiarray.scalar
        table[(f"{mod}.numeric", "_frombuffer")] = core.numeric._frombuffer
    return table


class CalibrationUnpickler(pickle.Unpickler):
    """An unpickler that builds dicts, lists, numbers, strings and numpy arrays, and nothing else.

    ``find_class`` resolves only numpy's array reconstruction (``_reconstruct``,
    ``_frombuffer``, ``ndarray``, ``dtype``, ``scalar``; under ``numpy.core`` or
    ``numpy._core``) and protocol 2's latin-1 ``_codecs.encode``; any other global (a
    class, a function such as ``os.system``) raises :class:`pickle.UnpicklingError`
    naming it, before anything is called.
    """

    _ALLOWED = _allowed()

    def find_class(self, module: str, name: str) -> Any:
        try:
            return self._ALLOWED[(module, name)]
        except KeyError:
            raise pickle.UnpicklingError(f"refers to {module}.{name}, which a calibration pickle never holds "
                                         "(pickle runs code while it loads: refused, nothing was run)") from None


def _load(path: Path) -> dict:
    data = read_bytes(path, missing="no such OpenCap calibration file")  # a regular file only
    if len(data) > MAX_BYTES:
        raise ValueError(f"{path}: {len(data)} bytes, too large for an OpenCap calibration pickle")
    try:
        obj = CalibrationUnpickler(io.BytesIO(data)).load()
    except Exception as exc:  # refused globals; a truncated or corrupt pickle raises EOFError, ValueError, ...
        what = str(exc) if isinstance(exc, pickle.UnpicklingError) else f"{type(exc).__name__}: {exc}"
        what = " ".join(what.split())[:200]  # one line: a corrupt pickle's text may hold its own bytes
        raise ValueError(f"{path}: not an OpenCap calibration pickle: {what}") from None
    if not isinstance(obj, dict):
        raise ValueError(f"{path}: not an OpenCap calibration pickle: holds a {type(obj).__name__}, not a dict")
    return obj


def _array(d: dict, key: str, path: Path, sizes: tuple[int, ...]) -> np.ndarray:
    if key not in d:
        why = " (an intrinsics-only file is not a rig)" if key in ("rotation", "translation") else ""
        raise ValueError(f"{path}: lacks {key!r}{why}")
    try:
        a = np.asarray(d[key], dtype=np.float64)
    except (TypeError, ValueError):
        raise ValueError(f"{path}: {key} is not an array of numbers") from None
    if a.size not in sizes or not np.all(np.isfinite(a)):
        raise ValueError(f"{path}: {key} must be {' or '.join(map(str, sizes))} finite numbers, got shape {a.shape}")
    return a


def _camera_name(path: Path) -> str:
    return path.parent.name if path.name == SESSION_FILE else path.name[: -len(SUFFIX)]


def read_opencap_camera(path: str | os.PathLike, *, unit_m: float = 1e-3) -> Camera:
    """Read one OpenCap calibration pickle into a Camera (module docstring; world = the board's frame).

    Parameters
    ----------
    path : path
        The ``.pickle`` file; the camera is named by the file, or by its folder for
        ``cameraIntrinsicsExtrinsics.pickle``.
    unit_m : float, keyword-only
        Metres per unit of ``translation`` (OpenCap: millimetres).

    Raises
    ------
    ValueError
        A pickle that refers to anything but numpy arrays, not a dict, a missing key
        (``rotation``/``translation``: an intrinsics-only file), a wrong shape; the message
        names the file.
    """
    p = Path(path)
    check_positive(unit_m, name="unit_m")
    d = _load(p)
    K = _array(d, "intrinsicMat", p, (9,)).reshape(3, 3)
    dist = _array(d, "distortion", p, (4, 5, 8, 12, 14)).ravel()
    if dist.size > 5 and np.any(dist[5:] != 0):
        raise ValueError(f"{p}: distortion has {dist.size} values: the terms after k3 are not in studiocap's model")
    h, w = _array(d, "imageSize", p, (2,)).ravel()
    if "rotation" in d or "rotation_EulerAngles" not in d:
        R = _array(d, "rotation", p, (9,)).reshape(3, 3)
    else:
        R = cv2.Rodrigues(_array(d, "rotation_EulerAngles", p, (3,)).reshape(3, 1))[0]
    t = _array(d, "translation", p, (3,)).ravel() * unit_m
    if w != int(w) or h != int(h):
        raise ValueError(f"{p}: imageSize {h:g} x {w:g} (height, width) is not whole pixels")
    try:
        return Camera(name=_camera_name(p), size=(int(w), int(h)), K=K, dist=dist[:5], R=R, t=t)
    except ValueError as exc:
        raise ValueError(f"{p}: {exc}") from None


def _session_files(root: Path) -> list[Path]:
    return [d / SESSION_FILE for d in sorted((d for d in root.iterdir() if d.is_dir()), key=lambda d: d.name.lower())
            if (d / SESSION_FILE).is_file()]


def looks_like_opencap_folder(path: str | os.PathLike) -> bool:
    """True for a folder holding ``*.pickle`` files, or camera folders with ``cameraIntrinsicsExtrinsics.pickle``."""
    p = Path(path)
    return p.is_dir() and bool(camera_files(p, (SUFFIX,)) or _session_files(p))


def read_opencap(path: str | os.PathLike, *, unit_m: float = 1e-3, upright_board: bool = False) -> Rig:
    """Read OpenCap calibration pickles into a Rig (OpenCV camera frames, metres).

    Parameters
    ----------
    path : path
        One ``.pickle`` file, a folder of them (natural name order), or an OpenCap
        ``Videos`` folder of ``<Cam>/cameraIntrinsicsExtrinsics.pickle``.
    unit_m : float, keyword-only
        Metres per unit of ``translation`` (OpenCap: millimetres).
    upright_board : bool, keyword-only
        Turn the world as Pose2Sim does for OpenCap's upright board, ``X' = Rz(pi)
        Rx(-pi/2) X`` (the board's "down" becomes -Z); default: the board's frame as stored.

    Raises
    ------
    ValueError
        No calibration pickle, or any file :func:`read_opencap_camera` refuses.
    """
    p = Path(path)
    if p.is_dir():
        files = camera_files(p, (SUFFIX,)) or _session_files(p)
        if not files:
            raise ValueError(f"{p}: no OpenCap calibration (*.pickle, or <Cam>/{SESSION_FILE}) in the folder")
    else:
        files = [p]
    cams = [read_opencap_camera(f, unit_m=unit_m) for f in files]
    if upright_board:  # R' = R W^T with W the turn; the camera centres turn with the world, t stays
        cams = [c.with_pose(c.R @ _UPRIGHT.T, c.t) for c in cams]
    try:
        return Rig(cameras=tuple(cams))
    except ValueError as exc:
        raise ValueError(f"{p}: {exc}") from None


def _pickle(c: Camera) -> bytes:
    doc = {"distortion": np.asarray(c.dist, dtype=np.float64).reshape(1, 5), "intrinsicMat": np.array(c.K, dtype=np.float64),
           "imageSize": np.array([[float(c.height)], [float(c.width)]]), "rotation": np.array(c.R, dtype=np.float64),
           "translation": np.asarray(c.t, dtype=np.float64).reshape(3, 1) * 1000.0, "rotation_EulerAngles": c.rvec.reshape(3, 1)}
    return pickle.dumps(doc, protocol=4)


def write_opencap(rig: Rig, path: str | os.PathLike) -> Path:
    """Write one OpenCap pickle per camera into the folder ``path`` (``<camera>.pickle``).

    When ``path`` ends in ``.pickle`` and the rig has one camera, that file is written
    instead. Translations in mm, image size as (height, width). Returns the folder or file.
    """
    return write_camera_files(rig, path, lambda c, f: atomic_write(f, _pickle(c)), suffix=SUFFIX, suffixes=(SUFFIX,),
                              what="OpenCap")

"""One camera per ``cv2.FileStorage`` file (XML, YAML or JSON), or a folder of them: read and write.

Course and lab setups keep a calibration as one OpenCV file per camera, written by
``cv2.FileStorage`` after ``calibrateCamera`` / ``stereoCalibrate``, with no fixed key names.
The reader takes the first key present of each group (case as written):

- intrinsics: ``camera_matrix``, ``cameraMatrix``, ``K``, ``intrinsic_matrix``, ``intrinsics``,
  ``mtx``, ``M``; distortion ``distortion_coefficients``, ``dist_coeffs``, ``distCoeffs``,
  ``dist``, ``D``, ``distortion`` (``k1 k2 p1 p2 k3``; fewer padded with zeros, more refused:
  the rational and thin-prism terms are not in studiocap's model);
- image size: ``image_width`` and ``image_height``, or ``image_size`` / ``imageSize``
  ``[width, height]``, or ``width``/``height``; without one it is taken from the principal
  point (``2 c + 1``) with a warning;
- rotation world -> camera: ``R``, ``rotation_matrix``, ``Rot``, ``rotation`` (3x3, or 3
  values as a Rodrigues vector), ``rvec``, ``rotation_vector``; translation ``T``, ``t``,
  ``tvec``, ``translation``, ``translation_vector``; or one 3x4 / 4x4 ``extrinsics``,
  ``extrinsic``, ``RT``, ``Rt``, ``world_to_camera`` matrix ``[R | t]``. A file without
  extrinsics is refused (an intrinsics-only file is not a rig);
- the camera's name: ``camera_name`` / ``name``, else the file's stem.

The convention is OpenCV's (camera frame x right, y down, z forward, ``X_cam = R X_world +
t``); the units are those of the calibration object, millimetres as often as metres, and
the world is the board's frame: neither is recorded, so :func:`calib.formats.check_rig_axes`
checks them. The writer writes ``camera_name``, ``image_width``, ``image_height``,
``camera_matrix``, ``distortion_coefficients`` (5x1), ``R`` (3x3), ``rvec`` and ``tvec``
(3x1, metres): a folder ``<camera>.yml`` per camera (``.xml`` with ``ext="xml"``), or a
single file for a one-camera rig. Lost on export: colour transforms and the rig's error.
A rig import, not a paper method (the paper assumes a calibrated rig, Sect. 4).
"""

from __future__ import annotations

import os
import warnings
from pathlib import Path

import cv2
import numpy as np

from toolkit.camera import Camera, Rig

from .common import camera_files, write_camera_files

__all__ = ["cv2_reason", "open_storage", "read_matrix", "read_opencv", "read_opencv_camera", "write_opencv"]

SUFFIXES = (".xml", ".yml", ".yaml", ".json")
_K = ("camera_matrix", "cameraMatrix", "K", "intrinsic_matrix", "intrinsics", "mtx", "M")
_DIST = ("distortion_coefficients", "dist_coeffs", "distCoeffs", "dist", "D", "distortion")
_ROT = ("R", "rotation_matrix", "Rot", "rotation", "rvec", "rotation_vector")
_TRANS = ("T", "t", "tvec", "translation", "translation_vector")
_RT = ("extrinsics", "extrinsic", "RT", "Rt", "world_to_camera")


def _node(fs: cv2.FileStorage, keys: tuple[str, ...]) -> tuple[str, cv2.FileNode] | None:
    for k in keys:
        n = fs.getNode(k)
        if not n.empty():
            return k, n
    return None


#: The largest matrix an opencv-matrix node of a camera file may declare (a 4x4 is the largest used).
MAX_MATRIX_VALUES = 64


def _number(node: cv2.FileNode, key: str, path: Path) -> float:
    """The value of a number node; a string, a table or a non-finite value is refused (``real()``
    would give 0 for a string)."""
    if not (node.isReal() or node.isInt()):
        raise ValueError(f"{path}: {key} must be a number")
    v = float(node.real())
    if not np.isfinite(v):
        raise ValueError(f"{path}: {key} must be finite, got {v}")
    return v


def _dims(node: cv2.FileNode, key: str, path: Path) -> list[int]:
    """The dimensions of a matrix node: ``rows`` and ``cols``, or an nd-matrix's ``sizes``."""
    sizes = node.getNode("sizes")
    if not sizes.empty():
        if sizes.isSeq() and not 1 <= sizes.size() <= 4:
            raise ValueError(f"{path}: {key} is a malformed matrix ({sizes.size()} dimensions)")
        vals = [sizes.at(i) for i in range(sizes.size())] if sizes.isSeq() else [sizes]
        dims = [_number(v, f"{key}.sizes", path) for v in vals]
    else:
        missing = [k for k in ("rows", "cols") if node.getNode(k).empty()]
        if missing:
            raise ValueError(f"{path}: {key} is a malformed matrix (it lacks {', '.join(missing)})")
        dims = [_number(node.getNode(k), f"{key}.{k}", path) for k in ("rows", "cols")]
    if not all(d == int(d) and 1 <= d <= MAX_MATRIX_VALUES for d in dims):
        raise ValueError(f"{path}: {key} is a malformed matrix (dimensions {' x '.join(f'{d:g}' for d in dims)})")
    return [int(d) for d in dims]


def read_matrix(node: cv2.FileNode, key: str, path: Path) -> np.ndarray:
    """The values of an ``!!opencv-matrix`` (a map with ``rows``, ``cols``, ``dt``, ``data``;
    ``!!opencv-nd-matrix``: ``sizes`` for ``rows`` and ``cols``), a list of numbers or a
    number, as float64 ``(rows, cols * channels)`` / ``sizes`` / ``(n,)`` / ``(1,)``.

    Read node by node, not through ``FileNode.mat()``: OpenCV 5.1's matrix reader writes past
    its buffer when a matrix lacks ``cols`` (measured: glibc aborted the process a few reads
    later), so a damaged camera file never reaches it. Every failure names the file and key.
    """
    if node.isSeq():
        if node.size() > MAX_MATRIX_VALUES:
            raise ValueError(f"{path}: {key} has {node.size()} values, more than a camera file holds")
        return np.asarray([_number(node.at(i), f"{key}[{i}]", path) for i in range(node.size())], dtype=np.float64)
    if node.isReal() or node.isInt():
        return np.asarray([_number(node, key, path)])
    if not node.isMap():
        raise ValueError(f"{path}: {key} is neither a matrix nor a list of numbers")
    missing = [k for k in ("dt", "data") if node.getNode(k).empty()]
    if missing:
        raise ValueError(f"{path}: {key} is a malformed matrix (it lacks {', '.join(missing)})")
    dims = _dims(node, key, path)
    dt_node = node.getNode("dt")
    dt = dt_node.string() if dt_node.isString() else ""
    channels = int(dt[:-1]) if len(dt) > 1 and dt[:-1].isdigit() else 1
    n = int(np.prod(dims)) * channels
    if not dt or dt[-1] not in "ucwsifd" or not 1 <= channels <= 4 or n > MAX_MATRIX_VALUES:
        raise ValueError(f"{path}: {key} is a malformed matrix (dimensions {' x '.join(map(str, dims))}, dt {dt!r})")
    data = node.getNode("data")
    if not data.isSeq() or data.size() != n:
        raise ValueError(f"{path}: {key} is a malformed matrix (its data do not match its rows and cols)")
    vals = np.asarray([_number(data.at(i), f"{key}.data[{i}]", path) for i in range(n)], dtype=np.float64)
    return vals.reshape(dims if channels == 1 else [*dims, channels])


def _int(fs: cv2.FileStorage, key: str, path: Path) -> int | None:
    n = fs.getNode(key)
    return None if n.empty() else int(round(_number(n, key, path)))


def cv2_reason(exc: cv2.error) -> str:
    """The one-line reason of an OpenCV error (its text spans lines and names OpenCV's sources)."""
    msg = getattr(exc, "err", "") or str(exc)
    return " ".join(str(msg).split())[:120]


def open_storage(path: str | os.PathLike) -> cv2.FileStorage:
    """Open an OpenCV FileStorage file (XML/YAML/JSON) for reading; a file it cannot parse
    is a ValueError naming it (OpenCV raises ``cv2.error`` or a bare ``SystemError``)."""
    p = Path(path)
    try:
        fs = cv2.FileStorage(str(p), cv2.FILE_STORAGE_READ)
    except (cv2.error, SystemError):  # cv2 raises SystemError for some parse errors, its text says nothing more
        raise ValueError(f"{p}: not an OpenCV FileStorage file (XML/YAML/JSON): cannot be parsed") from None
    if not fs.isOpened():
        raise ValueError(f"{p}: not an OpenCV FileStorage file (XML/YAML/JSON)")
    return fs


def read_opencv_camera(path: str | os.PathLike) -> Camera:
    """Read one camera from one ``cv2.FileStorage`` file (keys in the module docstring).

    Raises
    ------
    ValueError
        The file cannot be parsed, or lacks the camera matrix or the extrinsics, or a
        value has the wrong size; the message names the file and the key.
    """
    p = Path(path)
    if not p.is_file():
        raise ValueError(f"{p}: no such OpenCV camera file")
    fs = open_storage(p)
    try:
        found = _node(fs, _K)
        if found is None:
            raise ValueError(f"{p}: no camera matrix (one of {', '.join(_K)})")
        K = read_matrix(found[1], found[0], p)
        if K.size != 9:
            raise ValueError(f"{p}: {found[0]} must have 9 values (3x3), got {K.size}")
        K = K.reshape(3, 3)
        found = _node(fs, _DIST)
        dist = np.zeros(5) if found is None else read_matrix(found[1], found[0], p).ravel()
        if dist.size > 5:
            if np.any(dist[5:] != 0):
                raise ValueError(f"{p}: {found[0]} has {dist.size} values: the terms after k3 (rational, thin prism, "
                                 "tilt) are not in studiocap's k1 k2 p1 p2 k3 model")
            dist = dist[:5]
        R = t = None
        rt = _node(fs, _RT)
        if rt is not None:
            M = read_matrix(rt[1], rt[0], p)
            if M.size not in (12, 16):
                raise ValueError(f"{p}: {rt[0]} must be 3x4 or 4x4 [R | t], got {M.size} values")
            M = M.reshape(-1, 4)
            R, t = M[:3, :3], M[:3, 3]
        rot, trans = _node(fs, _ROT), _node(fs, _TRANS)
        if rot is not None:
            R = read_matrix(rot[1], rot[0], p)
            if R.size == 3:
                R = cv2.Rodrigues(R.reshape(3, 1))[0]
            elif R.size == 9:
                R = R.reshape(3, 3)
            else:
                raise ValueError(f"{p}: {rot[0]} must be 3x3 or a Rodrigues vector, got {R.size} values")
        if trans is not None:
            t = read_matrix(trans[1], trans[0], p).ravel()
            if t.size != 3:
                raise ValueError(f"{p}: {trans[0]} must have 3 values, got {t.size}")
        if R is None or t is None:
            raise ValueError(f"{p}: no extrinsics (rotation: one of {', '.join(_ROT)}; translation: one of "
                             f"{', '.join(_TRANS)}; or {', '.join(_RT)}): an intrinsics-only file is not a rig")
        w, h = _int(fs, "image_width", p), _int(fs, "image_height", p)
        if w is None or h is None:
            sz = _node(fs, ("image_size", "imageSize", "size"))
            if sz is not None and read_matrix(sz[1], sz[0], p).size == 2:
                w, h = (int(round(v)) for v in read_matrix(sz[1], sz[0], p).ravel())
            else:
                w, h = _int(fs, "width", p), _int(fs, "height", p)
        if w is None or h is None:
            w, h = int(round(2 * K[0, 2] + 1)), int(round(2 * K[1, 2] + 1))
            warnings.warn(f"{p}: no image size: taken as {w}x{h} from the principal point", stacklevel=3)
        name_node = _node(fs, ("camera_name", "name"))
        name = name_node[1].string() if name_node is not None and name_node[1].isString() else p.name.split(".")[0]
    except cv2.error as exc:  # e.g. a root that is not a map: OpenCV asserts
        raise ValueError(f"{p}: not a readable OpenCV camera file ({cv2_reason(exc)})") from None
    finally:
        fs.release()
    try:
        return Camera(name=name, size=(w, h), K=K, dist=dist, R=R, t=t)
    except ValueError as exc:
        raise ValueError(f"{p}: {exc}") from None


def read_opencv(path: str | os.PathLike) -> Rig:
    """Read one OpenCV camera file, or every ``.xml/.yml/.yaml/.json`` camera file of a folder.

    In a folder, files in natural name order; files with no camera matrix (notes, board
    files) are skipped; any other problem is an error naming the file.
    """
    p = Path(path)
    if p.is_dir():
        files = camera_files(p, SUFFIXES)
        cams = []
        for f in files:
            try:
                cams.append(read_opencv_camera(f))
            except ValueError as exc:
                if "no camera matrix" not in str(exc) and "not an OpenCV FileStorage" not in str(exc):
                    raise
        if not cams:
            raise ValueError(f"{p}: no OpenCV camera file (.xml/.yml/.yaml/.json with a camera matrix) in the folder")
    else:
        cams = [read_opencv_camera(p)]
    try:
        return Rig(cameras=tuple(cams))
    except ValueError as exc:
        raise ValueError(f"{p}: {exc}") from None


def _write_one(c: Camera, path: Path) -> None:
    fs = cv2.FileStorage(str(path), cv2.FILE_STORAGE_WRITE)
    try:
        fs.write("camera_name", c.name)
        fs.write("image_width", int(c.width))
        fs.write("image_height", int(c.height))
        fs.write("camera_matrix", np.asarray(c.K, dtype=np.float64))
        fs.write("distortion_coefficients", np.asarray(c.dist, dtype=np.float64).reshape(5, 1))
        fs.write("R", np.asarray(c.R, dtype=np.float64))
        fs.write("rvec", c.rvec.reshape(3, 1))
        fs.write("tvec", np.asarray(c.t, dtype=np.float64).reshape(3, 1))
    finally:
        fs.release()


def write_opencv(rig: Rig, path: str | os.PathLike, *, ext: str = "yml") -> Path:
    """Write one OpenCV file per camera into the folder ``path`` (``<camera>.<ext>``).

    When ``path`` ends in ``.xml``, ``.yml``, ``.yaml`` or ``.json`` and the rig has one
    camera, that file is written instead. Returns the folder or file written.
    """
    if ext not in ("xml", "yml", "yaml", "json"):
        raise ValueError(f"ext must be one of xml, yml, yaml, json, got {ext!r}")
    return write_camera_files(rig, path, _write_one, suffix=f".{ext}", suffixes=SUFFIXES, what="OpenCV")

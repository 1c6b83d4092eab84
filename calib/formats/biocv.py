"""bioCV / mc_dev per-camera calibration text files (``00.calib``, or no suffix): read and write.

A rig import, not a paper method (the paper assumes a calibrated rig, Sect. 4).

Layout, from the format's own reader and writer (University of Bath ``mc_core``,
``src/calib/calibration.cpp``: ``Calibration::Read`` and ``Write``, and ``docs/chapters/
calib.md``), as Pose2Sim reads it (``Pose2Sim/calibration.py``, ``calib_biocv_fun``;
``Utilities/calib_mcdev_to_toml.py``): whitespace-separated numbers, written one row a line
with blank lines between the blocks,

- ``width`` and ``height`` [px];
- ``K``, 3 x 3 row by row [px]: ``[[f, s, cx], [0, a f, cy], [0, 0, 1]]`` (a non-zero shear
  ``s`` is dropped with a warning: OpenCV's model has none);
- ``L``, 4 x 4 row by row: the **world -> camera** transform (``p_c = L p_w``, mc_core's
  ``TransformToCamera``) in OpenCV's camera frame, translation in the calibration grid's
  unit, **millimetres** in mc_dev's configurations and the bioCV data set (Pose2Sim divides
  by 1000; ``unit_m`` otherwise);
- 5 distortion values ``k1 k2 p1 p2 k3``, OpenCV's model (mc_core's ``Distort``: the same
  radial and tangential terms about the principal point). Pose2Sim keeps only 4; all 5 are
  read (a file with 4 is padded with ``k3 = 0``).

mc_core writes floats at 6 significant digits, so the rotation in ``L`` is made exactly
orthonormal (it must be one to 1e-5). The world is the one mc_dev's alignment tool set: an
origin and x, y axes clicked on the floor, so +Z is up or down depending on the clicks:
:func:`calib.formats.check_rig_axes` checks. Files are one per camera, named by the camera
(``00.calib``; the bioCV data set ships them without a suffix). The writer writes
``<camera>.calib`` files in millimetres at full precision in mc_core's layout.
"""

from __future__ import annotations

import os
import warnings
from pathlib import Path

import numpy as np

from toolkit.camera import Camera, Rig
from toolkit.checks import check_positive
from toolkit.fileio import atomic_write, read_bytes

from .common import camera_files, nearest_rotation, write_camera_files

__all__ = ["read_biocv", "read_biocv_camera", "write_biocv", "looks_like_biocv", "looks_like_biocv_folder"]

SUFFIX = ".calib"
# width, height, K (9), L (16), then 4 or 5 distortion values
_COUNTS = (31, 32)
# a file larger than this is no calibration (mc_core's are about 300 bytes)
_MAX_BYTES = 4096


def _numbers(path: Path) -> np.ndarray | str:
    """The file's numbers, or why it is not a bioCV calibration."""
    if path.is_file() and path.stat().st_size > _MAX_BYTES:  # not read: a video file has no suffix either
        return f"{path.stat().st_size} bytes, too large for a bioCV calibration"
    data = read_bytes(path, missing="no such bioCV calibration file")
    try:
        vals = np.array([float(x) for x in data.decode("ascii").split()])
    except (UnicodeDecodeError, ValueError):
        return "not a bioCV calibration (whitespace-separated numbers)"
    if vals.size not in _COUNTS:
        return (f"not a bioCV calibration: {vals.size} numbers, expected 32 (width, height, K 3x3, L 4x4, "
                "k1 k2 p1 p2 k3)")
    if not np.all(np.isfinite(vals)):
        return "not a bioCV calibration: a number is not finite"
    return vals


def looks_like_biocv(path: str | os.PathLike) -> bool:
    """True for a file named ``*.calib``, or a small file without a suffix that holds a bioCV calibration."""
    p = Path(path)
    if not p.is_file():
        return False
    if p.suffix.lower() == SUFFIX:
        return True
    try:
        return p.suffix == "" and not isinstance(_numbers(p), str)
    except ValueError:
        return False


def looks_like_biocv_folder(path: str | os.PathLike) -> bool:
    """True for a folder holding ``*.calib`` files, or files without a suffix that are all bioCV calibrations."""
    return Path(path).is_dir() and bool(_files(Path(path)))


def _files(root: Path) -> list[Path]:
    named = camera_files(root, (SUFFIX,))
    if named:
        return named
    bare = camera_files(root, ("",))
    return bare if bare and all(looks_like_biocv(f) for f in bare) else []


def read_biocv_camera(path: str | os.PathLike, *, unit_m: float = 1e-3) -> Camera:
    """Read one bioCV calibration file into a Camera named by the file (without ``.calib``).

    Parameters
    ----------
    path : path
    unit_m : float, keyword-only
        Metres per unit of ``L``'s translation (mc_dev: millimetres).

    Raises
    ------
    ValueError
        Not 31 or 32 numbers, a size that is not whole pixels, an ``L`` whose last row is not
        ``0 0 0 1`` or whose rotation is not one; the message names the file.
    """
    p = Path(path)
    check_positive(unit_m, name="unit_m")
    vals = _numbers(p)
    if isinstance(vals, str):
        raise ValueError(f"{p}: {vals}")
    w, h = vals[:2]
    if w != int(w) or h != int(h):
        raise ValueError(f"{p}: image size {w:g} x {h:g} is not whole pixels")
    K = vals[2:11].reshape(3, 3).copy()
    L = vals[11:27].reshape(4, 4)
    if not np.allclose(L[3], [0.0, 0.0, 0.0, 1.0], atol=1e-9):
        raise ValueError(f"{p}: L's last row must be 0 0 0 1, got {L[3].tolist()}")
    name = p.name[: -len(SUFFIX)] if p.suffix.lower() == SUFFIX else p.name
    if K[0, 1] != 0:
        warnings.warn(f"{p}: shear K[0, 1] = {K[0, 1]:g} dropped (OpenCV's model has none)", stacklevel=2)
        K[0, 1] = 0.0
    R = nearest_rotation(L[:3, :3], path=p, what="L[:3, :3]")
    try:
        return Camera(name=name, size=(int(w), int(h)), K=K, dist=vals[27:], R=R, t=L[:3, 3] * unit_m)
    except ValueError as exc:
        raise ValueError(f"{p}: {exc}") from None


def read_biocv(path: str | os.PathLike, *, unit_m: float = 1e-3) -> Rig:
    """Read bioCV calibrations into a Rig: one file, or every ``*.calib`` of a folder (else its
    files without a suffix), in natural name order. See :func:`read_biocv_camera`."""
    p = Path(path)
    if p.is_dir():
        files = _files(p)
        if not files:
            raise ValueError(f"{p}: no bioCV calibration (*.calib, or files without a suffix) in the folder")
    else:
        files = [p]
    cams = tuple(read_biocv_camera(f, unit_m=unit_m) for f in files)
    try:
        return Rig(cameras=cams)
    except ValueError as exc:
        raise ValueError(f"{p}: {exc}") from None


def _text(c: Camera) -> str:
    L = np.eye(4)
    L[:3, :3], L[:3, 3] = c.R, np.asarray(c.t) * 1000.0
    row = lambda a: " ".join(repr(float(x)) for x in a)  # noqa: E731
    return (f"{c.width}\n{c.height}\n" + "".join(row(r) + "\n" for r in c.K) + "\n"
            + "".join(row(r) + "\n" for r in L) + "\n" + row(c.dist) + "\n")


def write_biocv(rig: Rig, path: str | os.PathLike) -> Path:
    """Write one bioCV file per camera into the folder ``path`` (``<camera>.calib``, millimetres).

    When ``path`` ends in ``.calib`` and the rig has one camera, that file is written
    instead. Returns the folder or file written.
    """
    return write_camera_files(rig, path, lambda c, f: atomic_write(f, _text(c)), suffix=SUFFIX, suffixes=(SUFFIX,),
                              what="bioCV")

"""What several rig readers and writers share: rotations read from text, folders of camera files.

- :func:`nearest_rotation`: a rotation matrix read from a file that keeps a few digits
  (Qualisys, bioCV) is a rotation only to about 1e-6; it is checked and made exact.
- :func:`camera_files`: the camera files of a folder (one file per camera: OpenCV,
  OpenCap, bioCV), in natural name order.
- :func:`check_camera_folder`: a folder of camera files is read whole, so a writer
  refuses a folder that already holds another rig's files.
- :func:`write_camera_files`: a rig as a folder of such files, or a one-camera rig as one.

A rig import, not a paper method (the paper assumes a calibrated rig, Sect. 4).
"""

from __future__ import annotations

import os
from collections.abc import Callable, Iterable
from pathlib import Path

import numpy as np

from toolkit.camera import Camera, Rig
from toolkit.fileio import natural_key

__all__ = ["nearest_rotation", "camera_files", "check_camera_folder", "write_camera_files"]


def nearest_rotation(M: np.ndarray, *, path: str | os.PathLike, what: str, atol: float = 1e-5) -> np.ndarray:
    """The rotation nearest ``M`` (by SVD) when ``M`` is one to within ``atol``.

    Parameters
    ----------
    M : (3, 3) float
        A rotation as a file stores it, to a few digits.
    path : path
        The file, named in the error.
    what : str
        Which matrix, named in the error (``"camera 'c1' <transform>"``).
    atol : float, keyword-only
        How far ``M @ M.T`` may be from the identity.

    Returns
    -------
    (3, 3) float64
        Orthonormal with det +1 (to 1e-15).

    Raises
    ------
    ValueError
        ``"<path>: <what> is not a rotation"`` (not orthonormal, or a reflection).
    """
    M = np.asarray(M, dtype=np.float64)
    if M.shape != (3, 3) or not np.allclose(M @ M.T, np.eye(3), atol=atol) or np.linalg.det(M) < 0:
        raise ValueError(f"{path}: {what} is not a rotation (orthonormal, det +1)")
    U, _, Vt = np.linalg.svd(M)
    return U @ Vt


def camera_files(folder: str | os.PathLike, suffixes: Iterable[str]) -> list[Path]:
    """The regular files of ``folder`` whose suffix (lower case) is one of ``suffixes``,
    in natural name order (``c2`` before ``c10``); ``""`` stands for files without one."""
    ends = tuple(suffixes)
    return sorted((f for f in Path(folder).iterdir() if f.is_file() and not f.name.startswith(".")
                   and f.suffix.lower() in ends), key=lambda f: natural_key(f.name))


def check_camera_folder(out: str | os.PathLike, ours: Iterable[str], suffixes: Iterable[str]) -> None:
    """Refuse to write camera files into ``out`` when it holds camera files (of ``suffixes``)
    other than ``ours`` (file names): a reader takes every one of them as a camera.

    Raises
    ------
    ValueError
        Naming the folder and up to four of the other files.
    """
    out = Path(out)
    if not out.is_dir():
        return
    mine = set(ours)
    other = [q.name for q in camera_files(out, suffixes) if q.name not in mine]
    if other:
        raise ValueError(f"{out}: holds camera files not of this rig ({', '.join(other[:4])}"
                         f"{', ...' if len(other) > 4 else ''}), which a reader would take as cameras; give an "
                         "empty folder or remove them")


def write_camera_files(rig: Rig, path: str | os.PathLike, write_one: Callable[[Camera, Path], object], *,
                       suffix: str, suffixes: Iterable[str], what: str) -> Path:
    """Write ``rig`` one file per camera: ``write_one(camera, file)`` for each.

    Parameters
    ----------
    rig : Rig
    path : path
        A folder, which gets ``<camera><suffix>`` files; or, for a one-camera rig, a file
        whose suffix is one of ``suffixes``.
    write_one : callable
        Writes one camera's file.
    suffix : str, keyword-only
        The suffix of the files written into a folder (``".pickle"``).
    suffixes : iterable of str, keyword-only
        The suffixes of the format's camera files (lower case).
    what : str, keyword-only
        The format's name, for errors (``"OpenCap"``).

    Returns
    -------
    pathlib.Path
        The folder or file written.

    Raises
    ------
    TypeError
        ``rig`` is not a Rig.
    ValueError
        A file name for a rig of several cameras; a folder holding other camera files.
    """
    if not isinstance(rig, Rig):
        raise TypeError(f"rig must be a Rig, got {type(rig).__name__}")
    out, ends = Path(path), tuple(suffixes)
    if out.suffix.lower() in ends:
        if len(rig) != 1:
            raise ValueError(f"{out}: one {what} file holds one camera; give a folder for {len(rig)} cameras")
        out.parent.mkdir(parents=True, exist_ok=True)
        write_one(rig[0], out)
        return out
    check_camera_folder(out, {f"{c.name}{suffix}" for c in rig}, ends)
    out.mkdir(parents=True, exist_ok=True)
    for c in rig:
        write_one(c, out / f"{c.name}{suffix}")
    return out

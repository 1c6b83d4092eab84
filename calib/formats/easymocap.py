"""Import and export EasyMocap's camera files ``intri.yml`` and ``extri.yml`` (``cv2.FileStorage``).

EasyMocap's names: ``names`` (the camera list), in ``intri.yml`` ``K_<cam>`` (3x3) and
``dist_<cam>`` (1x5, ``k1 k2 p1 p2 k3``); in ``extri.yml`` ``R_<cam>`` (Rodrigues,
3x1), ``Rot_<cam>`` (3x3) and ``T_<cam>`` (3x1, metres), world -> camera as in
studiocap. The image size, which EasyMocap keeps elsewhere, is written as ``H_<cam>``
and ``W_<cam>`` in ``intri.yml``; on import without them the size is taken from
``image_size`` or from the principal point (``2 * c + 1``, with a warning).

Units and axes are those of the calibration: EasyMocap works in metres with the board on
the floor, but its world's +Z is whatever the board's was (often down, or the board
standing up): :func:`calib.formats.check_rig_axes` checks it. Distortion maps one to one;
lost on export: colour transforms and the rig's error. A rig import, not a paper method.
"""

from __future__ import annotations

import os
import warnings
from pathlib import Path

import cv2
import numpy as np

from toolkit.camera import Camera, Rig

from .opencv import cv2_reason, open_storage, read_matrix

__all__ = ["read_easymocap", "write_easymocap"]


def _write_names(fs: cv2.FileStorage, names: list[str]) -> None:
    fs.startWriteStruct("names", cv2.FileNode_SEQ)
    for n in names:
        fs.write("", n)
    fs.endWriteStruct()


def write_easymocap(rig: Rig, folder: str | os.PathLike) -> tuple[Path, Path]:
    """Write ``folder/intri.yml`` and ``folder/extri.yml`` for ``rig``; returns their paths."""
    if not isinstance(rig, Rig):
        raise TypeError(f"rig must be a Rig, got {type(rig).__name__}")
    out = Path(folder)
    if out.name in ("intri.yml", "extri.yml"):
        out = out.parent
    out.mkdir(parents=True, exist_ok=True)
    pi, pe = out / "intri.yml", out / "extri.yml"
    fi = cv2.FileStorage(str(pi), cv2.FILE_STORAGE_WRITE)
    fe = cv2.FileStorage(str(pe), cv2.FILE_STORAGE_WRITE)
    try:
        _write_names(fi, rig.names)
        _write_names(fe, rig.names)
        for c in rig:
            fi.write(f"K_{c.name}", np.asarray(c.K, dtype=np.float64))
            fi.write(f"dist_{c.name}", np.asarray(c.dist, dtype=np.float64).reshape(1, 5))
            fi.write(f"H_{c.name}", int(c.height))
            fi.write(f"W_{c.name}", int(c.width))
            fe.write(f"R_{c.name}", c.rvec.reshape(3, 1))
            fe.write(f"Rot_{c.name}", np.asarray(c.R, dtype=np.float64))
            fe.write(f"T_{c.name}", np.asarray(c.t, dtype=np.float64).reshape(3, 1))
    finally:
        fi.release()
        fe.release()
    return pi, pe


def _read_names(fs: cv2.FileStorage, path: Path) -> list[str]:
    node = fs.getNode("names")
    if node.empty():
        raise ValueError(f"{path}: lacks the 'names' list")
    if not node.isSeq() or not all(node.at(i).isString() for i in range(node.size())):
        raise ValueError(f"{path}: 'names' must be a list of camera names")
    return [node.at(i).string() for i in range(node.size())]


def _mat(fs: cv2.FileStorage, key: str, path: Path, shape: tuple[int, ...]) -> np.ndarray:
    node = fs.getNode(key)
    if node.empty():
        raise ValueError(f"{path}: lacks {key}")
    m = read_matrix(node, key, path)
    if m.size != int(np.prod(shape)):
        raise ValueError(f"{path}: {key} must have {int(np.prod(shape))} values, got {m.shape}")
    return m.reshape(shape)


def read_easymocap(folder: str | os.PathLike, *, image_size: tuple[int, int] | None = None) -> Rig:
    """Read ``folder/intri.yml`` and ``folder/extri.yml`` into a Rig (cameras in ``names`` order).

    The rotation is taken from ``Rot_<cam>`` when present, else from ``R_<cam>``.

    Raises
    ------
    ValueError
        A missing file or key, naming the file.
    """
    root = Path(folder)
    if root.name in ("intri.yml", "extri.yml"):  # either file stands for its folder
        root = root.parent
    pi, pe = root / "intri.yml", root / "extri.yml"
    for p in (pi, pe):
        if not p.is_file():
            raise ValueError(f"{p}: no such EasyMocap camera file")
    fi, fe = open_storage(pi), open_storage(pe)
    try:
        names = _read_names(fi, pi)
        cams = []
        for n in names:
            K = _mat(fi, f"K_{n}", pi, (3, 3))
            dist = _mat(fi, f"dist_{n}", pi, (5,)) if not fi.getNode(f"dist_{n}").empty() else np.zeros(5)
            if not fe.getNode(f"Rot_{n}").empty():
                R = _mat(fe, f"Rot_{n}", pe, (3, 3))
            else:
                R = cv2.Rodrigues(_mat(fe, f"R_{n}", pe, (3,)))[0]
            t = _mat(fe, f"T_{n}", pe, (3,))
            h, w = fi.getNode(f"H_{n}"), fi.getNode(f"W_{n}")
            if not h.empty() and not w.empty():
                size = (int(round(read_matrix(w, f"W_{n}", pi).item())), int(round(read_matrix(h, f"H_{n}", pi).item())))
            elif image_size is not None:
                size = (int(image_size[0]), int(image_size[1]))
            else:
                size = (int(round(2 * K[0, 2] + 1)), int(round(2 * K[1, 2] + 1)))
                warnings.warn(f"{pi}: no H_{n}/W_{n}: image size of {n!r} taken as {size[0]}x{size[1]} "
                              "from the principal point", stacklevel=2)
            try:
                cams.append(Camera(name=n, size=size, K=K, dist=dist, R=R, t=t))
            except ValueError as exc:
                raise ValueError(f"{pi}: camera {n!r}: {exc}") from None
    except cv2.error as exc:  # e.g. a root that is not a map: OpenCV asserts
        raise ValueError(f"{pi} / {pe.name}: not readable EasyMocap camera files ({cv2_reason(exc)})") from None
    finally:
        fi.release()
        fe.release()
    return Rig(cameras=tuple(cams))

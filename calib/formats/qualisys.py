"""Qualisys Track Manager calibration files (``.qca.txt``, XML): read and write.

A rig import, not a paper method (the paper assumes a calibrated rig, Sect. 4).

Conventions of the file, as Pose2Sim's converter reads them (``Pose2Sim/calibration.py``,
``read_qca`` and ``calib_qca_fun``) and as checked here against the Pose2Sim demo:

- one ``<camera>`` per camera under ``<cameras>``, named by its ``serial`` attribute; only
  video cameras are kept (``model`` containing ``Video``, or ``none``/absent), in file order;
- ``<transform>``: ``r11 .. r33`` and the camera position ``x y z`` in **millimetres** in the
  Qualisys world (+Z up). Read row by row into ``M``, ``M`` is the world -> camera rotation
  of a camera frame with y up and z backwards (OpenGL-like); OpenCV's frame is that one turned
  half a turn about x: ``R = diag(1, -1, -1) @ M`` and ``t = -R @ position / 1000``;
- ``<intrinsic>``: focal lengths and principal point in sensor sub-pixel units, 64 per pixel,
  on the full sensor: ``fx = focalLengthU / 64``, ``cx = centerPointU / 64 - fov_video.left``
  (and ``top`` for ``cy``), each divided by a binning factor and scaled by
  ``video_resolution / 1080`` where the file gives a resolution; ``fy`` from
  ``focalLengthV`` (else ``fx / pixelAspectRatio``);
- image size from ``<fov_video>``: ``right - left + 1`` by ``bottom - top + 1``;
- distortion ``radialDistortion1..3`` and ``tangentalDistortion1..2`` map to OpenCV's
  ``k1 k2 k3`` and ``p1 p2`` **as stored**. Pose2Sim divides them by 64 as well; the demo's
  own checkerboard photos (``cv2.calibrateCamera``: k1 -0.040 .. -0.078, p1 and p2 of
  the stored signs) agree with the stored values, not with a 64 times smaller k1, so the
  values are taken as they are (``pose2sim_distortion=True`` reproduces Pose2Sim).

What is lost on import: ``skew`` (OpenCV's projection ignores it; a non-zero skew is dropped
with a warning), ``viewrotation`` (warned about when non-zero), the residuals (``avg-residual``
is in mm, not px), the marker field of view and the lens focal length in mm. The writer
produces a file this reader reads back exactly (the full sensor is the video window, pixel
units times 64, ``focallength = 0`` as the lens focal length in mm is not known).
"""

from __future__ import annotations

import math
import os
import re
import warnings
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np

from toolkit.camera import Camera, Rig
from toolkit.fileio import read_bytes

from .common import nearest_rotation

__all__ = ["read_qualisys", "write_qualisys", "looks_like_qualisys"]

#: Sensor sub-pixel units per pixel in a .qca.txt ``<intrinsic>``.
SUBPIXELS = 64.0
# Qualisys camera frame (y up, z backwards) -> OpenCV camera frame (y down, z forwards).
_FLIP = np.diag([1.0, -1.0, -1.0])


def looks_like_qualisys(path: str | os.PathLike) -> bool:
    """True when ``path`` is a file whose name ends in ``.qca.txt`` or that starts as a QTM calibration."""
    p = Path(path)
    if not p.is_file():
        return False
    if p.name.lower().endswith(".qca.txt") or p.suffix.lower() == ".qca":
        return True
    try:
        head = p.read_bytes()[:512].decode("ascii", "replace")
    except OSError:
        return False
    return "<calibration" in head and "<cameras" in head


def _float(el: ET.Element, key: str, path: Path, *, default: float | None = None) -> float:
    val = el.get(key)
    if val is None or val.strip().lower() in ("", "none", "n/a"):
        if default is not None:
            return default
        raise ValueError(f"{path}: <{el.tag}> lacks the attribute {key!r}")
    try:
        x = float(val)
    except ValueError:
        raise ValueError(f"{path}: <{el.tag}> {key}={val!r} is not a number") from None
    if not math.isfinite(x):
        raise ValueError(f"{path}: <{el.tag}> {key}={val!r} is not finite")
    return x


def _child(cam: ET.Element, tag: str, path: Path, name: str) -> ET.Element:
    el = cam.find(tag)
    if el is None:
        raise ValueError(f"{path}: camera {name!r} lacks <{tag}>")
    return el


def _is_video(cam: ET.Element) -> bool:
    model = (cam.get("model") or "none").strip().lower()
    return model == "none" or "video" in model


def read_qualisys(path: str | os.PathLike, *, binning_factor: int = 1, pose2sim_distortion: bool = False) -> Rig:
    """Read a Qualisys ``.qca.txt`` calibration into a Rig (OpenCV camera frames, metres, +Z up).

    Parameters
    ----------
    path : path
        The ``.qca.txt`` file.
    binning_factor : int, keyword-only
        Pixel binning of the recorded video (2 when a 1080p sensor filmed at 540p).
    pose2sim_distortion : bool, keyword-only
        Divide the distortion coefficients by 64 as Pose2Sim does (see the module docstring).

    Returns
    -------
    Rig
        The video cameras in file order, named by their ``serial``.

    Raises
    ------
    ValueError
        Not XML, not a Qualisys calibration, no video camera, a missing or non-numeric
        attribute, a transform that is not a rotation; the message names the file.
    """
    p = Path(path)
    if binning_factor not in (1, 2, 4):
        raise ValueError(f"binning_factor must be 1, 2 or 4, got {binning_factor!r}")
    data = read_bytes(p, missing="no such Qualisys calibration file")  # a regular file only
    try:
        root = ET.fromstring(data)
    except (ET.ParseError, LookupError) as exc:  # LookupError: an unknown encoding in the declaration
        raise ValueError(f"{p}: not a Qualisys calibration (XML): {exc}") from None
    except OSError as exc:
        raise ValueError(f"{p}: cannot read: {exc}") from None
    if root.tag != "calibration" or root.find("cameras") is None:
        raise ValueError(f"{p}: not a Qualisys calibration (no <calibration><cameras>)")
    tags = [c for c in root.findall("cameras/camera") if _is_video(c)]
    if not tags:
        raise ValueError(f"{p}: no video camera in <cameras>")
    cams = []
    for i, tag in enumerate(tags):
        name = (tag.get("serial") or f"cam{i + 1:02d}").strip()
        res = tag.get("video_resolution")
        scale = 1.0
        if res not in (None, "", "N/A", "none"):
            m = re.match(r"\s*(\d+)", res)
            if m is None:
                raise ValueError(f"{p}: camera {name!r} video_resolution={res!r} is not like '1080p'")
            scale = int(m.group(1)) / 1080.0
        if _float(tag, "viewrotation", p, default=0.0) != 0.0:
            warnings.warn(f"{p}: camera {name!r} viewrotation={tag.get('viewrotation')} ignored (calibration of the unrotated image)", stacklevel=2)
        fov = _child(tag, "fov_video", p, name)
        left, top = _float(fov, "left", p), _float(fov, "top", p)
        width = (_float(fov, "right", p) - left + 1) / binning_factor * scale
        height = (_float(fov, "bottom", p) - top + 1) / binning_factor * scale
        intr = _child(tag, "intrinsic", p, name)
        fx = _float(intr, "focalLengthU", p) / SUBPIXELS / binning_factor * scale
        if intr.get("focalLengthV") is not None:
            fy = _float(intr, "focalLengthV", p) / SUBPIXELS / binning_factor * scale
        else:
            fy = fx / _float(intr, "pixelAspectRatio", p, default=1.0)
        cx = (_float(intr, "centerPointU", p) / SUBPIXELS / binning_factor - left) * scale
        cy = (_float(intr, "centerPointV", p) / SUBPIXELS / binning_factor - top) * scale
        if _float(intr, "skew", p, default=0.0) != 0.0:
            warnings.warn(f"{p}: camera {name!r} skew={intr.get('skew')} dropped (OpenCV's model has none)", stacklevel=2)
        k1, k2, k3 = (_float(intr, f"radialDistortion{j}", p, default=0.0) for j in (1, 2, 3))
        p1, p2 = (_float(intr, f"tangentalDistortion{j}", p, default=0.0) for j in (1, 2))
        dist = np.array([k1, k2, p1, p2, k3])
        if pose2sim_distortion:
            dist = dist / SUBPIXELS / binning_factor
        tr = _child(tag, "transform", p, name)
        M = np.array([[_float(tr, f"r{a}{b}", p) for b in (1, 2, 3)] for a in (1, 2, 3)])
        R = _FLIP @ nearest_rotation(M, path=p, what=f"camera {name!r} <transform> r11..r33")
        centre_m = np.array([_float(tr, k, p) for k in "xyz"]) / 1000.0
        K = np.array([[fx, 0.0, cx], [0.0, fy, cy], [0.0, 0.0, 1.0]])
        try:
            cams.append(Camera(name=name, size=(int(round(width)), int(round(height))), K=K, dist=dist, R=R, t=-R @ centre_m))
        except ValueError as exc:
            raise ValueError(f"{p}: camera {name!r}: {exc}") from None
    try:
        return Rig(cameras=tuple(cams))
    except ValueError as exc:
        raise ValueError(f"{p}: {exc}") from None


def _fmt(x: float) -> str:
    return repr(float(x))


def write_qualisys(rig: Rig, path: str | os.PathLike) -> Path:
    """Write ``rig`` as a ``.qca.txt`` that :func:`read_qualisys` reads back to the same cameras.

    Each camera becomes a ``model="none"`` video camera whose sensor is its image
    (``fov_video`` 0 .. size - 1); positions in mm. Returns the path written.
    """
    if not isinstance(rig, Rig):
        raise TypeError(f"rig must be a Rig, got {type(rig).__name__}")
    root = ET.Element("calibration", {"created": "studiocap", "source": "studiocap", "type": "regular"})
    ET.SubElement(root, "results", {"min-max-diff": "0.", "std-dev": "0."})
    cams_el = ET.SubElement(root, "cameras")
    for c in rig:
        cam = ET.SubElement(cams_el, "camera", {"active": "1", "avg-residual": "0", "model": "none",
                                                "serial": c.name, "viewrotation": "0"})
        box = {"left": "0", "top": "0", "right": str(c.width - 1), "bottom": str(c.height - 1)}
        for tag in ("fov_marker", "fov_marker_max", "fov_video", "fov_video_max"):
            ET.SubElement(cam, tag, box)
        M = _FLIP @ c.R
        pos = c.centre * 1000.0
        attrs = {f"r{a + 1}{b + 1}": _fmt(M[a, b]) for a in range(3) for b in range(3)}
        attrs.update({k: _fmt(v) for k, v in zip("xyz", pos)})
        ET.SubElement(cam, "transform", attrs)
        K, d = c.K, c.dist
        ET.SubElement(cam, "intrinsic", {
            "centerPointU": _fmt(K[0, 2] * SUBPIXELS), "centerPointV": _fmt(K[1, 2] * SUBPIXELS),
            "focalLengthU": _fmt(K[0, 0] * SUBPIXELS), "focalLengthV": _fmt(K[1, 1] * SUBPIXELS),
            "focallength": "0", "radialDistortion1": _fmt(d[0]), "radialDistortion2": _fmt(d[1]),
            "radialDistortion3": _fmt(d[4]), "sensorMaxU": str(c.width * int(SUBPIXELS)),
            "sensorMaxV": str(c.height * int(SUBPIXELS)), "sensorMinU": "0", "sensorMinV": "0", "skew": "0",
            "tangentalDistortion1": _fmt(d[2]), "tangentalDistortion2": _fmt(d[3]),
        })
    ET.indent(root)
    out = Path(path)
    out.parent.mkdir(parents=True, exist_ok=True)
    ET.ElementTree(root).write(out, encoding="ASCII", xml_declaration=True)
    return out

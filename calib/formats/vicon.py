"""Vicon ``.xcp`` calibrations (XML, written by Nexus and Shogun): read and write.

A rig import, not a paper method (the paper assumes a calibrated rig, Sect. 4).

Layout, as Pose2Sim's converter reads it (``Pose2Sim/calibration.py``, ``read_vicon`` and
``calib_vicon_fun``) and as OpenCap's (``xcpToCameraParameters``) and other readers of
Vicon files do:

- ``<Cameras>`` holds one ``<Camera>`` per device with ``DEVICEID`` (the camera's name
  here, as in Pose2Sim and in Vicon's video file names ``<trial>.<DEVICEID>.<time>.avi``),
  ``SENSOR_SIZE="w h"`` [px], ``PIXEL_ASPECT_RATIO`` (``fy = f / ratio``), ``SKEW``, ``TYPE``
  and ``DISPLAY_TYPE``. A camera is calibrated when it has ``<KeyFrames><KeyFrame>``; the
  first key frame is read (more than one, a moving camera, is warned about). Only video
  cameras are kept by default (``TYPE`` or ``DISPLAY_TYPE`` naming Video or Vue, or
  ``ISDV="1"``), as Pose2Sim keeps ``TYPE`` containing "video": the optical marker cameras
  have no footage;
- ``<KeyFrame>``: ``FOCAL_LENGTH`` [px], ``PRINCIPAL_POINT="cx cy"`` [px] (taken in OpenCV's
  pixel convention, as Pose2Sim does), ``POSITION="x y z"``, the camera centre in
  **millimetres** in Vicon's world (+Z up), and ``ORIENTATION="x y z w"``, a quaternion with
  the scalar **last**. Its rotation matrix (Hamilton convention, ``scipy``'s ``from_quat``) is
  the **world -> camera** rotation of a camera frame that is OpenCV's (x right, y down, z
  forward): Pose2Sim transposes its ``quat2mat(q, scalar_idx=3)`` and transposes again in
  ``world_to_camera_persp``, OpenCap projects with it directly. So ``R = R(q)``,
  ``t = -R @ position / 1000``;
- distortion ``VICON_RADIAL2="<model> cx cy w0 w1 [w2]"`` (older files ``VICON_RADIAL="w0
  w1"``, centred on the principal point): Vicon's model is not OpenCV's. It *undistorts*
  measured pixels, about its own centre, with the radius in **pixels** of the measured
  point: ``d = (u - cx, a (v - cy))``, ``r = |d|``, ``s = 1 + w0 r^2 + w1 r^4 + w2 r^6``,
  ``u' = cx + s d_x``, ``v' = cy + s d_y / a`` (the iterative undistortion Vicon support
  confirmed, in a reader of Vicon files on GitHub). Pose2Sim passes ``w0 w1`` on as
  OpenCV's ``k1 k2``, which is wrong in unit and in direction. Here OpenCV's ``k1 k2 p1 p2
  k3`` are fitted (linear least squares, in pixels) to Vicon's model over the whole image;
  the fit's worst error is warned about above 0.05 px. It is within 0.01 px where Vicon's
  centre is the principal point (``w = -4e-8, 3e-14`` on 1280 x 720 px, f = 1000 px: 25 px of
  distortion in the corners); a centre a few pixels off costs more, as OpenCV's model is
  centred on the principal point (0.01 to 0.07 px for 3.6 px);
- ``IMAGE_ERROR`` [px] (the mean over the cameras is kept as the rig's error) and
  ``WORLD_ERROR`` [mm] (dropped).

The writer writes every camera as a ``TYPE="VideoFile"`` video camera with the keys above,
``VICON_RADIAL2="ThirdOrderRadial cx cy w0 w1 w2"`` fitted to the camera's distortion (about
the principal point: OpenCV's tangential terms have no Vicon counterpart, warned about when
the fit is off by more than 0.05 px) and the exact OpenCV distortion in an extra attribute
``STUDIOCAP_OPENCV_DISTORTION`` (Vicon-style readers ignore it), which this reader prefers
while ``VICON_RADIAL2`` is still the one fitted to it, so round trips keep every pixel.
"""

from __future__ import annotations

import math
import os
import warnings
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np
from scipy.spatial.transform import Rotation

from toolkit.camera import Camera, Rig
from toolkit.checks import check_choice
from toolkit.fileio import atomic_write, read_bytes

__all__ = ["read_vicon", "write_vicon", "looks_like_vicon", "opencv_from_vicon", "vicon_from_opencv"]

#: Worst pixel error of a distortion fit that passes without a warning [px].
FIT_WARN_PX = 0.05
_STORED = "STUDIOCAP_OPENCV_DISTORTION"


def looks_like_vicon(path: str | os.PathLike) -> bool:
    """True when ``path`` is a file named ``*.xcp`` or one that starts as Vicon's XML ``<Cameras>``."""
    p = Path(path)
    if not p.is_file():
        return False
    if p.suffix.lower() == ".xcp":
        return True
    try:
        with open(p, "rb") as f:
            head = f.read(512).decode("ascii", "replace")
    except OSError:
        return False
    return "<Cameras" in head and "<Camera " in head


def _numbers(el: ET.Element, key: str, path: Path, name: str, counts: tuple[int, ...],
             *, default: tuple[float, ...] | None = None, skip: int = 0) -> np.ndarray:
    """The numbers of attribute ``key`` (after ``skip`` leading words), one of ``counts`` many."""
    text = el.get(key)
    if text is None:
        if default is not None:
            return np.asarray(default, dtype=float)
        raise ValueError(f"{path}: camera {name!r} <{el.tag}> lacks {key}")
    try:
        vals = np.array([float(x) for x in text.split()[skip:]])
    except ValueError:
        vals = np.array([np.nan])
    if vals.size not in counts or not np.all(np.isfinite(vals)):
        raise ValueError(f"{path}: camera {name!r} {key}={text!r} must be {' or '.join(map(str, counts))} finite "
                         f"numbers{' after a model name' if skip else ''}")
    return vals


def _is_video(cam: ET.Element) -> bool:
    kind = f"{cam.get('TYPE', '')} {cam.get('DISPLAY_TYPE', '')}".lower()
    return "video" in kind or "vue" in kind or cam.get("ISDV") == "1"


def _image_grid(size: tuple[int, int], *, steps: int = 41) -> np.ndarray:
    """Pixels spread over the whole image, edges and corners included, ``(k, 2)`` [px]."""
    u, v = np.meshgrid(np.linspace(-0.5, size[0] - 0.5, steps), np.linspace(-0.5, size[1] - 0.5, steps))
    return np.stack([u.ravel(), v.ravel()], axis=1)


def _vicon_undistort(uv: np.ndarray, centre: np.ndarray, w: np.ndarray, aspect: float) -> np.ndarray:
    """Vicon's correction of measured pixels ``uv (k, 2)`` (module docstring) [px]."""
    d = uv - centre
    r2 = d[:, 0] ** 2 + (aspect * d[:, 1]) ** 2
    s = 1.0 + r2 * (w[0] + r2 * (w[1] + r2 * w[2]))
    return centre + s[:, None] * d


def _opencv_design(xu: np.ndarray, f: np.ndarray) -> np.ndarray:
    """Rows of OpenCV's distortion, linear in ``k1 k2 p1 p2 k3``, at undistorted normalized
    points ``xu (k, 2)``, in pixels (x rows times fx, y rows times fy): ``(2k, 5)``."""
    x, y = xu[:, 0], xu[:, 1]
    r2 = x * x + y * y
    A = np.empty((2 * len(x), 5))
    A[0::2] = np.stack([x * r2, x * r2 ** 2, 2 * x * y, r2 + 2 * x * x, x * r2 ** 3], axis=1) * f[0]
    A[1::2] = np.stack([y * r2, y * r2 ** 2, r2 + 2 * y * y, 2 * x * y, y * r2 ** 3], axis=1) * f[1]
    return A


def opencv_from_vicon(K: np.ndarray, size: tuple[int, int], centre: np.ndarray, w: np.ndarray, *,
                      aspect: float = 1.0) -> tuple[np.ndarray, float]:
    """OpenCV's distortion that best matches Vicon's, over the image.

    Parameters
    ----------
    K : (3, 3) float
        The camera matrix [px].
    size : (2,) int
        ``(width, height)`` [px].
    centre : (2,) float
        Vicon's distortion centre [px].
    w : (3,) float
        Vicon's ``w0 w1 w2`` [px^-2, px^-4, px^-6].
    aspect : float, keyword-only
        ``PIXEL_ASPECT_RATIO``.

    Returns
    -------
    dist : (5,) float64
        ``k1 k2 p1 p2 k3``.
    worst_px : float
        The largest distance between the two models' pixels over the image [px].

    Raises
    ------
    ValueError
        Values so far out of range that the image maps beyond finite numbers.
    """
    uv_d = _image_grid(size)
    f, c = np.array([K[0, 0], K[1, 1]]), np.array([K[0, 2], K[1, 2]])
    with np.errstate(all="ignore"):  # values out of range give inf or nan, refused below (LAPACK would print)
        uv_u = _vicon_undistort(uv_d, np.asarray(centre, dtype=float), np.asarray(w, dtype=float), aspect)
        xu = (uv_u - c) / f
        A = _opencv_design(xu, f)
        b = (uv_d - uv_u).ravel()
    if not (np.all(np.isfinite(A)) and np.all(np.isfinite(b))):
        raise ValueError(f"the distortion (centre {centre[0]:g} {centre[1]:g}, w {' '.join(f'{x:g}' for x in w)}) "
                         "maps the image beyond finite numbers: no OpenCV equivalent")
    dist = np.linalg.lstsq(A, b, rcond=None)[0]
    res = (A @ dist - b).reshape(-1, 2)
    return dist, float(np.sqrt((res ** 2).sum(axis=1)).max())


def vicon_from_opencv(camera: Camera) -> tuple[np.ndarray, float]:
    """Vicon's ``w0 w1 w2`` about the principal point that best match ``camera``'s distortion.

    Returns
    -------
    w : (3,) float64
        [px^-2, px^-4, px^-6].
    worst_px : float
        The largest pixel error of Vicon's model against the camera's over the image [px].
    """
    K = camera.K
    aspect = K[0, 0] / K[1, 1]
    if not camera.has_distortion:
        return np.zeros(3), 0.0
    uv_d = _image_grid(camera.size)
    c = K[:2, 2]
    uv_u = camera.normalized_rays(uv_d)[:, :2] * np.diag(K)[:2] + c
    d = uv_d - c
    rho2 = (d[:, 0] ** 2 + (aspect * d[:, 1]) ** 2) / K[0, 0] ** 2  # radius in focal lengths: a well-scaled fit
    A = np.concatenate([d[:, :, None] * (rho2 ** k)[:, None, None] for k in (1, 2, 3)], axis=2).reshape(-1, 3)
    b = (uv_u - uv_d).ravel()
    w_rho = np.linalg.lstsq(A, b, rcond=None)[0]
    res = (A @ w_rho - b).reshape(-1, 2)
    return w_rho / K[0, 0] ** np.array([2.0, 4.0, 6.0]), float(np.sqrt((res ** 2).sum(axis=1)).max())


def _distortion(kf: ET.Element, K: np.ndarray, size: tuple[int, int], aspect: float, path: Path, name: str) -> np.ndarray:
    if kf.get("VICON_RADIAL2") is not None:  # "<model> cx cy w0 w1 [w2]"
        vals = _numbers(kf, "VICON_RADIAL2", path, name, (4, 5), skip=1)
        centre, w = vals[:2], np.append(vals[2:], np.zeros(5 - vals.size))
    else:
        w = np.append(_numbers(kf, "VICON_RADIAL", path, name, (2, 3), default=(0.0, 0.0)), 0.0)[:3]
        centre = K[:2, 2]
    if kf.get(_STORED) is not None:  # studiocap's exact distortion, while VICON_RADIAL2 is still the one fitted to it
        stored = _numbers(kf, _STORED, path, name, (5,))
        fitted, _ = vicon_from_opencv(Camera(name=name, size=size, K=K, dist=stored))
        if np.array_equal(centre, K[:2, 2]) and np.allclose(w, fitted, rtol=1e-6, atol=1e-300):
            return stored
        warnings.warn(f"{path}: camera {name!r} VICON_RADIAL2 is not the one fitted to {_STORED} (edited in Vicon?): "
                      "VICON_RADIAL2 is used", stacklevel=3)
    try:
        dist, worst = opencv_from_vicon(K, size, centre, w, aspect=aspect)
    except ValueError as exc:
        raise ValueError(f"{path}: camera {name!r}: {exc}") from None
    if worst > FIT_WARN_PX:
        warnings.warn(f"{path}: camera {name!r}: OpenCV's k1 k2 p1 p2 k3 match Vicon's distortion within "
                      f"{worst:.2g} px only", stacklevel=3)
    return dist


def read_vicon(path: str | os.PathLike, *, cameras: str = "video") -> Rig:
    """Read a Vicon ``.xcp`` calibration into a Rig (OpenCV camera frames, metres, +Z up).

    Parameters
    ----------
    path : path
        The ``.xcp`` file.
    cameras : {'video', 'all'}, keyword-only
        Keep the calibrated video cameras (default), or every calibrated camera (the
        optical marker cameras too).

    Returns
    -------
    Rig
        Cameras in file order, named by ``DEVICEID``.

    Raises
    ------
    ValueError
        Not XML, not a Vicon calibration, no calibrated (video) camera, a missing or
        non-numeric attribute, a zero quaternion; the message names the file.
    """
    check_choice(cameras, ("video", "all"), name="cameras")
    p = Path(path)
    data = read_bytes(p, missing="no such Vicon calibration file")
    try:
        root = ET.fromstring(data)
    except (ET.ParseError, LookupError) as exc:  # LookupError: an unknown encoding in the declaration
        raise ValueError(f"{p}: not a Vicon calibration (XML): {exc}") from None
    if root.tag != "Cameras":
        raise ValueError(f"{p}: not a Vicon calibration (no <Cameras>)")
    tags = [c for c in root.findall("Camera") if c.find("KeyFrames/KeyFrame") is not None]
    if cameras == "video":
        tags = [c for c in tags if _is_video(c)]
    if not tags:
        raise ValueError(f"{p}: no calibrated {'video ' if cameras == 'video' else ''}camera (a <Camera> with a "
                         "<KeyFrames><KeyFrame>)")
    cams, errors = [], []
    for i, tag in enumerate(tags):
        name = (tag.get("DEVICEID") or tag.get("USERID") or f"cam{i + 1:02d}").strip()
        w, h = _numbers(tag, "SENSOR_SIZE", p, name, (2,))
        if w != int(w) or h != int(h):
            raise ValueError(f"{p}: camera {name!r} SENSOR_SIZE={tag.get('SENSOR_SIZE')!r} must be whole pixels")
        (aspect,) = _numbers(tag, "PIXEL_ASPECT_RATIO", p, name, (1,), default=(1.0,))
        if aspect <= 0:
            raise ValueError(f"{p}: camera {name!r} PIXEL_ASPECT_RATIO must be > 0, got {aspect:g}")
        if _numbers(tag, "SKEW", p, name, (1,), default=(0.0,))[0] != 0:
            warnings.warn(f"{p}: camera {name!r} SKEW={tag.get('SKEW')} dropped (OpenCV's model has none)", stacklevel=2)
        frames = tag.findall("KeyFrames/KeyFrame")
        if len(frames) > 1:
            warnings.warn(f"{p}: camera {name!r} has {len(frames)} key frames (a moving camera?): the first is read",
                          stacklevel=2)
        kf = frames[0]
        (f,) = _numbers(kf, "FOCAL_LENGTH", p, name, (1,))
        cx, cy = _numbers(kf, "PRINCIPAL_POINT", p, name, (2,))
        q = _numbers(kf, "ORIENTATION", p, name, (4,))
        if not 0.5 < np.linalg.norm(q) < 2.0:
            raise ValueError(f"{p}: camera {name!r} ORIENTATION={kf.get('ORIENTATION')!r} is not a unit quaternion")
        R = Rotation.from_quat(q).as_matrix()  # x y z w, normalized
        centre_m = _numbers(kf, "POSITION", p, name, (3,)) / 1000.0
        K = np.array([[f, 0.0, cx], [0.0, f / aspect, cy], [0.0, 0.0, 1.0]])
        try:
            size = (int(w), int(h))
            dist = _distortion(kf, K, size, aspect, p, name)
            cams.append(Camera(name=name, size=size, K=K, dist=dist, R=R, t=-R @ centre_m))
        except ValueError as exc:  # Camera's own checks name the camera, not the file
            raise ValueError(str(exc) if str(exc).startswith(str(p)) else f"{p}: {exc}") from None
        err = kf.get("IMAGE_ERROR")
        if err is not None:
            errors.append(float(_numbers(kf, "IMAGE_ERROR", p, name, (1,))[0]))
    try:
        return Rig(cameras=tuple(cams), error_px=float(np.mean(errors)) if len(errors) == len(cams) else None)
    except ValueError as exc:
        raise ValueError(f"{p}: {exc}") from None


def _fmt(*xs: float) -> str:
    return " ".join(repr(float(x)) for x in xs)


def write_vicon(rig: Rig, path: str | os.PathLike) -> Path:
    """Write ``rig`` as a Vicon ``.xcp`` that :func:`read_vicon` reads back to the same cameras.

    Every camera is a ``TYPE="VideoFile"`` video camera named by ``DEVICEID``; positions in mm;
    the distortion as ``VICON_RADIAL2`` (fitted, module docstring) and exactly in
    ``STUDIOCAP_OPENCV_DISTORTION``. Returns the path written.
    """
    if not isinstance(rig, Rig):
        raise TypeError(f"rig must be a Rig, got {type(rig).__name__}")
    err = rig.error_px if rig.error_px is not None and math.isfinite(rig.error_px) else 0.0
    root = ET.Element("Cameras", {"VERSION": "1.0"})
    for i, c in enumerate(rig):
        K = c.K
        w, worst = vicon_from_opencv(c)
        if worst > FIT_WARN_PX:
            warnings.warn(f"camera {c.name!r}: Vicon's radial model matches its distortion within {worst:.2g} px only "
                          f"(kept exactly in {_STORED})", stacklevel=2)
        cam = ET.SubElement(root, "Camera", {
            "DEVICEID": c.name, "DISPLAY_TYPE": "VideoFile", "ISDV": "1", "NAME": c.name,
            "PIXEL_ASPECT_RATIO": _fmt(K[0, 0] / K[1, 1]), "SENSOR_SIZE": f"{c.width} {c.height}", "SKEW": "0",
            "TYPE": "VideoFile", "USERID": str(i + 1)})
        ET.SubElement(ET.SubElement(cam, "KeyFrames"), "KeyFrame", {
            "FOCAL_LENGTH": _fmt(K[0, 0]), "FRAME": "0", "IMAGE_ERROR": _fmt(err),
            "ORIENTATION": _fmt(*Rotation.from_matrix(c.R).as_quat()), "POSITION": _fmt(*(c.centre * 1000.0)),
            "PRINCIPAL_POINT": _fmt(K[0, 2], K[1, 2]), "VICON_RADIAL2": f"ThirdOrderRadial {_fmt(K[0, 2], K[1, 2], *w)}",
            "WORLD_ERROR": "0", _STORED: _fmt(*c.dist)})
    ET.indent(root)
    out = Path(path)
    out.parent.mkdir(parents=True, exist_ok=True)
    atomic_write(out, ET.tostring(root, encoding="UTF-8", xml_declaration=True))
    return out

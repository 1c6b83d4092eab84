"""Camera poses from hand-clicked image points of known 3D points (``calibrate --points FILE``).

For cameras that detect no board (too far, too oblique, a board lying flat seen edge-on),
the user clicks in one image of each such camera the pixels of points whose world
coordinates are known: board corners on the floor, or surveyed scene points as
Pose2Sim's "scene" method does. With the camera's intrinsics held (known from an
intrinsics session), ``cv2.solvePnP`` (SQPnP, then Levenberg-Marquardt) gives its pose.
File format: ``studiocap-points/1`` (docs/FORMATS.md). Sect. 4 (calibration).
"""

from __future__ import annotations

import os
from typing import NamedTuple

import cv2
import numpy as np

from toolkit.camera import Camera
from toolkit.fileio import check_format_tag, read_toml

__all__ = ["POINTS_FORMAT", "ClickedPoints", "PointsPose", "pose_from_points", "read_points"]

POINTS_FORMAT = "studiocap-points/1"


class ClickedPoints(NamedTuple):
    """The content of a points file.

    Attributes
    ----------
    points : dict name -> (3,) float64
        Known world points [m] (the rig's world frame).
    cameras : dict camera -> dict name -> (2,) float64
        Clicked pixel positions [px] of named points, per camera.
    """

    points: dict[str, np.ndarray]
    cameras: dict[str, dict[str, np.ndarray]]


def _vector(value: object, n: int, where: str, path: str) -> np.ndarray:
    try:
        a = np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError):
        a = np.zeros(0)
    if a.shape != (n,) or not np.all(np.isfinite(a)):
        raise ValueError(f"{path}: {where} must be {n} finite numbers, got {value!r}")
    return a


def read_points(path: str | os.PathLike) -> ClickedPoints:
    """Read a ``studiocap-points/1`` TOML file.

    Raises
    ------
    ValueError
        Naming the file and the problem (missing sections, a clicked point not among
        ``[points]``, bad numbers).
    """
    p = os.fspath(path)
    doc = read_toml(p, missing="no such points file")
    check_format_tag(doc.get("format"), POINTS_FORMAT, path=p)
    if not isinstance(doc.get("points"), dict) or not doc["points"]:
        raise ValueError(f"{p}: needs a [points] table of named world points (name = [x, y, z] in metres)")
    if not isinstance(doc.get("cameras"), dict) or not doc["cameras"]:
        raise ValueError(f"{p}: needs [cameras.<name>] tables of clicked pixels (name = [u, v])")
    pts = {str(k): _vector(v, 3, f"points.{k}", p) for k, v in doc["points"].items()}
    cams: dict[str, dict[str, np.ndarray]] = {}
    for cam, clicks in doc["cameras"].items():
        if not isinstance(clicks, dict):
            raise ValueError(f"{p}: cameras.{cam} must be a table of name = [u, v]")
        unknown = sorted(set(clicks) - set(pts))
        if unknown:
            raise ValueError(f"{p}: cameras.{cam} clicks points not in [points]: {unknown}")
        cams[str(cam)] = {str(k): _vector(v, 2, f"cameras.{cam}.{k}", p) for k, v in clicks.items()}
    return ClickedPoints(points=pts, cameras=cams)


class PointsPose(NamedTuple):
    """The result of :func:`pose_from_points`.

    Attributes
    ----------
    camera : Camera
        The input camera with its pose (world -> camera) from the points.
    rms_px : float
        RMS reprojection error of the clicked points [px].
    n_points : int
    """

    camera: Camera
    rms_px: float
    n_points: int


def pose_from_points(camera: Camera, clicks: dict[str, np.ndarray], points: dict[str, np.ndarray]) -> PointsPose:
    """Pose of ``camera`` (intrinsics held) from clicked pixels of known world points.

    Parameters
    ----------
    camera : Camera
        Intrinsics (``K``, ``dist``) to hold; its pose is replaced.
    clicks : dict name -> (2,) [px]
    points : dict name -> (3,) [m]

    Raises
    ------
    ValueError
        Fewer than 4 points, points on one line, or a pose with points behind the camera.
    """
    names = [k for k in clicks if k in points]
    if len(names) < 4:
        raise ValueError(f"camera {camera.name}: needs at least 4 clicked points of known position, got {len(names)}")
    X = np.array([points[k] for k in names], dtype=np.float64)
    uv = np.array([clicks[k] for k in names], dtype=np.float64)
    if np.linalg.matrix_rank(X - X.mean(0), tol=1e-6) < 2:
        raise ValueError(f"camera {camera.name}: the clicked points lie on one line: their pose is undetermined")
    ok, rv, tv = cv2.solvePnP(X, uv.reshape(-1, 1, 2), camera.K, camera.dist, flags=cv2.SOLVEPNP_SQPNP)
    if not ok:
        raise ValueError(f"camera {camera.name}: no pose fits the clicked points")
    rv, tv = cv2.solvePnPRefineLM(X, uv.reshape(-1, 1, 2), camera.K, camera.dist, rv, tv)
    R = cv2.Rodrigues(rv)[0]
    t = tv.ravel()
    if np.any((X @ R.T + t)[:, 2] <= 0):
        raise ValueError(f"camera {camera.name}: the pose from the clicked points puts some of them behind the camera: "
                         "check the point names and the pixel order (u = column, v = row)")
    cam = camera.with_pose(R, t)
    rms = float(np.sqrt(np.mean(np.sum((cam.project(X) - uv) ** 2, axis=1))))
    return PointsPose(camera=cam, rms_px=rms, n_points=len(names))

"""Pinhole cameras with OpenCV distortion, and the rig file ``rig.toml``.

Conventions (``docs/FORMATS.md``): world frame right-handed, metres, +Z up.
Camera frame as OpenCV: x right, y down, z forward; world to camera is
``X_cam = R @ X_world + t``. Pixel (0, 0) is the centre of the top-left pixel.
Distortion is OpenCV's ``k1 k2 p1 p2 k3``.

The rig file is a superset of aniposelib's ``calibration.toml``: ``[metadata]`` with
``format = "studiocap-rig/1"`` and one ``[cam_i]`` section per camera, in rig order.
Projection goes through ``cv2.projectPoints`` and ray casting through
``cv2.undistortPoints`` so that studiocap and OpenCV never disagree.
"""

from __future__ import annotations

import math
import os
import warnings
from collections.abc import Iterator, Sequence
from dataclasses import dataclass, field, replace
from typing import Any

import cv2
import numba
import numpy as np

from .checks import check_array, check_camera_name, check_image_size, check_points, check_positive
from .fileio import check_format_tag, read_toml, write_toml

__all__ = [
    "Camera",
    "Rig",
    "RigFileError",
    "check_camera",
    "check_cameras",
    "check_per_camera",
    "read_rig",
    "write_rig",
    "camera_from_table",
    "look_at",
    "apply_affine_color",
    "RIG_FORMAT",
    "RIG_MEANING",
]

RIG_FORMAT = "studiocap-rig/1"

# Undistortion to 1e-10 px (reprojection error), at most 50 iterations.
_UNDISTORT_CRITERIA = (cv2.TERM_CRITERIA_COUNT | cv2.TERM_CRITERIA_EPS, 50, 1e-10)


class RigFileError(ValueError):
    """A rig file that cannot be read: the message names the file and the problem."""


def _to_pixels_loop(Xc: np.ndarray, fx: float, fy: float, cx: float, cy: float, k1: float, k2: float, p1: float,
                    p2: float, k3: float, distort: bool, out: np.ndarray) -> None:
    """Camera coordinates ``(k, 3)`` [m] to pixels ``out (k, 2)`` [px] by OpenCV's model
    (compiled by numba below, :data:`_to_pixels`; the plain function is kept for the tests)."""
    for i in range(Xc.shape[0]):
        z = Xc[i, 2]
        iz = 1.0 / z if z != 0.0 else 1.0
        x = Xc[i, 0] * iz
        y = Xc[i, 1] * iz
        if distort:
            r2 = x * x + y * y
            radial = 1.0 + r2 * (k1 + r2 * (k2 + r2 * k3))
            xy2 = 2.0 * x * y
            xd = x * radial + p1 * xy2 + p2 * (r2 + 2.0 * x * x)
            yd = y * radial + p1 * (r2 + 2.0 * y * y) + p2 * xy2
            x, y = xd, yd
        out[i, 0] = fx * x + cx
        out[i, 1] = fy * y + cy


_to_pixels = numba.njit(cache=True, nogil=True)(_to_pixels_loop)


@dataclass(frozen=True, eq=False)
class Camera:
    """A calibrated pinhole camera with OpenCV distortion.

    Parameters
    ----------
    name : str
        The camera's folder name in a take.
    size : (2,) int
        ``(width, height)`` [px].
    K : (3, 3) float
        Intrinsic matrix ``[[fx, 0, cx], [0, fy, cy], [0, 0, 1]]`` [px] (no skew: OpenCV's
        projection ignores it).
    dist : (5,) float
        Distortion ``k1 k2 p1 p2 k3``.
    R : (3, 3) float
        Rotation world -> camera (orthonormal, det +1).
    t : (3,) float
        Translation world -> camera [m].
    color_transform : (3, 4) float or None
        Affine map of this camera's RGB (0..255) to the rig's reference colour space:
        ``rgb_ref = A @ [r, g, b, 1]``. ``None`` means identity.
    """

    name: str
    size: tuple[int, int]
    K: np.ndarray
    dist: np.ndarray = field(default_factory=lambda: np.zeros(5))
    R: np.ndarray = field(default_factory=lambda: np.eye(3))
    t: np.ndarray = field(default_factory=lambda: np.zeros(3))
    color_transform: np.ndarray | None = None
    #: fx, fy, cx, cy, k1, k2, p1, p2, k3 and has_distortion as Python scalars (set from K and dist)
    _pixel_model: tuple[Any, ...] = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        if not isinstance(self.name, str) or not self.name:
            raise ValueError(f"camera name must be a non-empty string, got {self.name!r}")
        try:
            if any(isinstance(v, (bool, np.bool_)) for v in self.size):
                raise TypeError("a bool is not a size")
            size = tuple(int(s) for s in check_array(self.size, name="size", shape=(2,), dtype=np.int64))
        except (ValueError, TypeError):
            size = ()
        if len(size) != 2 or min(size) <= 0:
            raise ValueError(f"camera {self.name!r}: size must be (width, height) > 0, got {self.size!r}")
        try:
            check_image_size(size)
        except ValueError as exc:
            raise ValueError(f"camera {self.name!r}: {exc}") from None
        K = check_array(self.K, name=f"camera {self.name!r} K", shape=(3, 3))
        if K[0, 0] <= 0 or K[1, 1] <= 0 or abs(K[2, 2] - 1) > 1e-9 or K[1, 0] or K[2, 0] or K[2, 1]:
            raise ValueError(f"camera {self.name!r}: K must be [[fx, 0, cx], [0, fy, cy], [0, 0, 1]] with fx, fy > 0")
        if K[0, 1]:
            # cv2.projectPoints and cv2.undistortPoints ignore K[0, 1]: a skewed K
            # would make studiocap and OpenCV (and aniposelib) disagree.
            raise ValueError(f"camera {self.name!r}: K must have zero skew K[0, 1] (OpenCV ignores it), got {K[0, 1]!r}")
        dist = check_array(self.dist, name=f"camera {self.name!r} dist").ravel()
        if dist.size < 5:
            dist = np.concatenate([dist, np.zeros(5 - dist.size)])
        if dist.size != 5:
            raise ValueError(f"camera {self.name!r}: dist must have 5 values k1 k2 p1 p2 k3, got {dist.size}")
        R = check_array(self.R, name=f"camera {self.name!r} R")
        if R.shape == (3,):
            R = cv2.Rodrigues(R)[0]
        if R.shape != (3, 3):
            raise ValueError(f"camera {self.name!r}: R must be (3, 3) or a Rodrigues (3,), got {R.shape}")
        if not np.allclose(R @ R.T, np.eye(3), atol=1e-6) or np.linalg.det(R) < 0:
            raise ValueError(f"camera {self.name!r}: R must be a rotation (orthonormal, det +1)")
        t = check_array(self.t, name=f"camera {self.name!r} t", shape=(3,))
        A = None
        if self.color_transform is not None:
            A = check_array(self.color_transform, name=f"camera {self.name!r} color_transform", shape=(3, 4))
        for key, val in (("size", size), ("K", K), ("dist", dist), ("R", R), ("t", t), ("color_transform", A)):
            if isinstance(val, np.ndarray):
                val.setflags(write=False)
            object.__setattr__(self, key, val)
        # the projection's scalars, read once (project_with_depth runs per evaluation in the fits)
        object.__setattr__(self, "_pixel_model", (float(K[0, 0]), float(K[1, 1]), float(K[0, 2]), float(K[1, 2]),
                                                  *dist.tolist(), bool((dist != 0).any())))

    # -- derived quantities -------------------------------------------------------
    @property
    def width(self) -> int:
        return self.size[0]

    @property
    def height(self) -> int:
        return self.size[1]

    @property
    def rvec(self) -> np.ndarray:
        """Rodrigues vector of ``R``, ``(3,)``."""
        return cv2.Rodrigues(np.asarray(self.R))[0].ravel()

    @property
    def centre(self) -> np.ndarray:
        """Optical centre in the world, ``(3,)`` [m]: ``-R.T @ t``."""
        return -self.R.T @ self.t

    @property
    def forward(self) -> np.ndarray:
        """Viewing direction (camera +z) in the world, ``(3,)`` unit."""
        return self.R[2].copy()

    @property
    def P(self) -> np.ndarray:
        """Projection matrix ``K [R | t]``, ``(3, 4)`` (ignores distortion)."""
        return self.K @ np.hstack([self.R, self.t[:, None]])

    @property
    def has_distortion(self) -> bool:
        return self._pixel_model[-1]

    # -- geometry -----------------------------------------------------------------
    def world_to_camera(self, X: Any) -> np.ndarray:
        """World points ``(k, 3)`` [m] to camera coordinates ``(k, 3)`` [m]."""
        return self._to_camera(check_points(X, name="X"))

    def _to_camera(self, X: np.ndarray) -> np.ndarray:
        """:meth:`world_to_camera` of checked points."""
        return X @ self.R.T + self.t

    def depth(self, X: Any) -> np.ndarray:
        """Camera z of world points, ``(k,)`` [m] (negative behind the camera)."""
        return self.world_to_camera(X)[:, 2]

    def project(self, X: Any) -> np.ndarray:
        """Project world points to pixels with distortion, as ``cv2.projectPoints``.

        Parameters
        ----------
        X : (k, 3) float
            World points [m].

        Returns
        -------
        (k, 2) float64
            Pixel coordinates [px]; points behind the camera still get a value (as
            from OpenCV), check :meth:`depth` for visibility.
        """
        return self.project_with_depth(X)[0]

    def project_with_depth(self, X: Any) -> tuple[np.ndarray, np.ndarray]:
        """:meth:`project` and :meth:`depth` in one pass.

        Parameters
        ----------
        X : (k, 3) float
            World points [m].

        Returns
        -------
        uv : (k, 2) float64
            Pixel coordinates [px], as :meth:`project`.
        z : (k,) float64
            Camera z [m] (negative behind the camera), as :meth:`depth`.
        """
        # The OpenCV model written out (cv2.projectPoints costs ~5x more on the fitting's
        # per-evaluation vertex counts); tests check it against cv2.projectPoints. The
        # rotation is numpy's product (world_to_camera), the rest one compiled pass
        # (_to_pixels) with numpy's operations in numpy's order, so the pixels are numpy's
        # to the bit. Like OpenCV, a point with z == 0 is divided by 1.
        return self._project_checked(check_points(X, name="X"))

    def _project_checked(self, X: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """:meth:`project_with_depth` of points already checked (``(k, 3)`` finite
        float64): the rasterizer's per-camera call on a mesh it checked once."""
        Xc = self._to_camera(X)
        out = np.empty((len(Xc), 2))
        fx, fy, cx, cy, k1, k2, p1, p2, k3, distort = self._pixel_model
        _to_pixels(Xc, fx, fy, cx, cy, k1, k2, p1, p2, k3, distort, out)
        return out, Xc[:, 2]

    def in_image(self, uv: Any) -> np.ndarray:
        """Which pixel positions lie inside the image area.

        The image area is ``[-0.5, w - 0.5] x [-0.5, h - 0.5]`` (pixel (0, 0) is the centre
        of the top-left pixel, so this is the union of all pixels, borders included).

        Parameters
        ----------
        uv : (k, 2) float
            Pixel positions [px], e.g. from :meth:`project`; NaN or inf count as outside.

        Returns
        -------
        (k,) bool
        """
        p = np.asarray(uv, dtype=np.float64)
        if p.ndim != 2 or p.shape[1] != 2:
            raise ValueError(f"uv must have shape (k, 2), got {p.shape}")
        with np.errstate(invalid="ignore"):
            return (p[:, 0] >= -0.5) & (p[:, 0] <= self.width - 0.5) & (p[:, 1] >= -0.5) & (p[:, 1] <= self.height - 0.5)

    def normalized_rays(self, uv: Any) -> np.ndarray:
        """Undistorted normalized image coordinates ``(k, 3)`` with z = 1 (camera frame)."""
        uv = check_points(uv, name="uv", dim=2)
        if len(uv) == 0:
            return np.zeros((0, 3))
        if self.has_distortion:
            # cv2's default is a fixed 5 iterations, which leaves ~0.3 px of error in
            # the corners of a moderately distorted image: iterate to convergence.
            xy = cv2.undistortPoints(uv.reshape(-1, 1, 2), self.K, self.dist, criteria=_UNDISTORT_CRITERIA).reshape(-1, 2)
        else:
            xy = (uv - self.K[:2, 2]) / np.diag(self.K)[:2]
        return np.hstack([xy, np.ones((len(xy), 1))])

    def rays(self, uv: Any) -> tuple[np.ndarray, np.ndarray]:
        """World rays through pixels, distortion undone.

        Parameters
        ----------
        uv : (k, 2) float
            Pixel coordinates [px].

        Returns
        -------
        origins : (k, 3) float64
            The camera centre, repeated [m].
        directions : (k, 3) float64
            Unit directions in the world.
        """
        n = self.normalized_rays(uv)
        # R.T @ n for each row, written out: for a million pixel rays BLAS' threaded
        # (k, 3) @ (3, 3) is several times slower on a busy machine
        R = self.R
        d = n[:, 0:1] * R[0] + n[:, 1:2] * R[1] + n[:, 2:3] * R[2]
        d /= np.sqrt(np.einsum("ij,ij->i", d, d))[:, None]
        return np.repeat(self.centre[None], len(d), axis=0), d

    def pixel_grid(self) -> np.ndarray:
        """Centres of all pixels, row-major, ``(h * w, 2)`` [px]."""
        u, v = np.meshgrid(np.arange(self.width, dtype=np.float64), np.arange(self.height, dtype=np.float64))
        return np.stack([u.ravel(), v.ravel()], axis=1)

    def scaled(self, factor: float) -> "Camera":
        """The same camera imaging at ``factor`` times the resolution (image pyramids).

        Pixel centres stay consistent: ``u' = factor * (u + 0.5) - 0.5``.
        """
        f = check_positive(factor, name="factor")
        w, h = max(1, int(round(self.width * f))), max(1, int(round(self.height * f)))
        sx, sy = w / self.width, h / self.height
        K = self.K.copy()
        K[0] *= sx
        K[1] *= sy
        K[0, 2] = sx * (self.K[0, 2] + 0.5) - 0.5
        K[1, 2] = sy * (self.K[1, 2] + 0.5) - 0.5
        return replace(self, size=(w, h), K=K)

    def with_pose(self, R: Any, t: Any) -> "Camera":
        """A copy with another world -> camera pose."""
        return replace(self, R=np.asarray(R, dtype=float), t=np.asarray(t, dtype=float))

    def apply_color_transform(self, image: Any) -> np.ndarray:
        """Map an RGB image ``(h, w, 3)`` of this camera to the reference colour space.

        Returns ``(h, w, 3)`` uint8 (clipped); identity if no transform is set.
        """
        if self.color_transform is None:
            return apply_affine_color(image, np.hstack([np.eye(3), np.zeros((3, 1))]))
        return apply_affine_color(image, self.color_transform)

    def __repr__(self) -> str:
        fx = self.K[0, 0]
        c = np.round(self.centre, 3).tolist()
        return f"Camera({self.name!r}, size={self.size}, fx={fx:.1f}, centre={c})"


def check_camera(camera: Any, *, name: str = "camera") -> Camera:
    """``camera`` itself if it is a :class:`Camera`; otherwise a TypeError naming ``name``."""
    if not isinstance(camera, Camera):
        raise TypeError(f"{name} must be a Camera, got {type(camera).__name__}")
    return camera


def check_cameras(cameras: Any, *, name: str = "cameras", allow_empty: bool = False) -> tuple[Camera, ...]:
    """Check a sequence of :class:`Camera` objects (a :class:`Rig` is one); returns a tuple.

    Raises
    ------
    TypeError
        For a single Camera, a non-sequence, or an element that is not a Camera
        (naming its index).
    ValueError
        For an empty sequence unless ``allow_empty``.
    """
    if isinstance(cameras, Camera):
        raise TypeError(f"{name} must be a sequence of Camera objects, got a single Camera (wrap it in a list)")
    try:
        cams = tuple(cameras)
    except TypeError:
        raise TypeError(f"{name} must be a sequence of Camera objects, got {type(cameras).__name__}") from None
    if not cams and not allow_empty:
        raise ValueError(f"{name} must not be empty")
    for i, c in enumerate(cams):
        if not isinstance(c, Camera):
            raise TypeError(f"{name} must hold Camera objects: {name}[{i}] must be a Camera, got {type(c).__name__}")
    return cams


def check_per_camera(items: Any, cameras: Sequence[Camera], *, name: str, what: str) -> list:
    """``items`` as a list holding one entry per camera, else a ValueError naming ``name``.

    Parameters
    ----------
    items : iterable
        Per-camera data (images, masks, fields, ...), in the order of ``cameras``.
    cameras : sequence of Camera
    name : str
        The argument's name, for the message.
    what : str
        What one entry is, for the message (``"image"``, ``"mask"``, ...).
    """
    out = list(items)
    if len(out) != len(cameras):
        raise ValueError(f"{name} must hold one {what} per camera ({len(cameras)}), got {len(out)}")
    return out


def apply_affine_color(image: Any, A: Any) -> np.ndarray:
    """Apply a 3x4 affine colour map to an RGB image: ``rgb' = A @ [r, g, b, 1]``.

    Parameters
    ----------
    image : (h, w, 3) uint8 or float
        RGB values on the 0..255 scale.
    A : (3, 4) float

    Returns
    -------
    (h, w, 3) uint8
        Rounded and clipped to 0..255.
    """
    img = np.asarray(image)
    if img.ndim != 3 or img.shape[2] != 3:
        raise ValueError(f"image must have shape (h, w, 3), got {img.shape}")
    A = check_array(A, name="A", shape=(3, 4))
    # cv2.transform applies the affine map per pixel in one pass; numpy's (N, 3) @ (3, 3)
    # goes through threaded BLAS and is ~100x slower on a loaded 2-core machine.
    out = cv2.transform(img.astype(np.float32, copy=False), A.astype(np.float32))
    return np.clip(out + 0.5, 0, 255).astype(np.uint8)


def look_at(
    name: str,
    eye: Any,
    target: Any,
    *,
    size: tuple[int, int],
    focal_px: float,
    up: Any = (0.0, 0.0, 1.0),
    dist: Any = (0.0, 0.0, 0.0, 0.0, 0.0),
) -> Camera:
    """A camera at ``eye`` [m] looking at ``target`` [m], image ``up`` roughly world ``up``.

    The principal point is the image centre ``((w - 1) / 2, (h - 1) / 2)``.
    """
    eye = check_array(eye, name="eye", shape=(3,))
    target = check_array(target, name="target", shape=(3,))
    up = check_array(up, name="up", shape=(3,))
    z = target - eye
    if np.linalg.norm(z) < 1e-12:
        raise ValueError("eye and target must differ")
    z /= np.linalg.norm(z)
    x = np.cross(z, up)
    if np.linalg.norm(x) < 1e-9:
        raise ValueError("up must not be parallel to the viewing direction")
    x /= np.linalg.norm(x)
    y = np.cross(z, x)
    R = np.stack([x, y, z])
    w, h = size
    f = check_positive(focal_px, name="focal_px")
    K = np.array([[f, 0.0, (w - 1) / 2], [0.0, f, (h - 1) / 2], [0.0, 0.0, 1.0]])
    return Camera(name=name, size=(w, h), K=K, dist=np.asarray(dist, dtype=float), R=R, t=-R @ eye)


@dataclass(frozen=True)
class Rig:
    """An ordered set of cameras in one world frame.

    Parameters
    ----------
    cameras : tuple of Camera
        In rig order (``cam_0`` first); names must be unique.
    error_px : float or None
        RMS reprojection error of the calibration [px], if known.
    metadata : dict
        Extra ``[metadata]`` keys kept on a round trip.
    """

    cameras: tuple[Camera, ...]
    error_px: float | None = None
    metadata: dict[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        cams = tuple(self.cameras)
        if not cams:
            raise ValueError("a rig needs at least one camera")
        for c in cams:
            if not isinstance(c, Camera):
                raise TypeError(f"rig cameras must be Camera objects, got {type(c).__name__}")
        names = [c.name for c in cams]
        dup = sorted({n for n in names if names.count(n) > 1})
        if dup:
            raise ValueError(f"camera names must be unique, repeated: {dup}")
        object.__setattr__(self, "cameras", cams)

    @property
    def names(self) -> list[str]:
        return [c.name for c in self.cameras]

    def __len__(self) -> int:
        return len(self.cameras)

    def __iter__(self) -> Iterator[Camera]:
        return iter(self.cameras)

    def __getitem__(self, key: int | str) -> Camera:
        if isinstance(key, str):
            for c in self.cameras:
                if c.name == key:
                    return c
            raise KeyError(f"no camera named {key!r} in the rig (cameras: {self.names})")
        return self.cameras[key]

    def scaled(self, factor: float) -> "Rig":
        """Every camera at ``factor`` times the resolution; see :meth:`Camera.scaled`."""
        return replace(self, cameras=tuple(c.scaled(factor) for c in self.cameras))

    def subset(self, names: Sequence[str]) -> "Rig":
        return replace(self, cameras=tuple(self[n] for n in names))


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

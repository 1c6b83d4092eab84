"""Pinhole cameras with OpenCV distortion, and the rig that holds them.

Conventions (``docs/FORMATS.md``): world frame right-handed, metres, +Z up.
Camera frame as OpenCV: x right, y down, z forward; world to camera is
``X_cam = R @ X_world + t``. Pixel (0, 0) is the centre of the top-left pixel.
Distortion is OpenCV's ``k1 k2 p1 p2 k3``.

The rig file ``rig.toml`` is read and written by :mod:`toolkit.rig_file`.
Projection goes through ``cv2.projectPoints`` and ray casting through
``cv2.undistortPoints`` so that studiocap and OpenCV never disagree.
"""

from __future__ import annotations

from collections.abc import Iterator, Sequence
from dataclasses import dataclass, field, replace
from typing import Any

import cv2
import numba
import numpy as np

from .checks import check_array, check_image_size, check_points, check_positive

__all__ = [
    "Camera",
    "Rig",
    "check_camera",
    "check_cameras",
    "check_per_camera",
    "look_at",
    "apply_affine_color",
]

# Undistortion to 1e-10 px (reprojection error), at most 50 iterations.
_UNDISTORT_CRITERIA = (cv2.TERM_CRITERIA_COUNT | cv2.TERM_CRITERIA_EPS, 50, 1e-10)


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

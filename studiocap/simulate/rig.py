"""The default virtual studio rig: convergent cameras around a 4 x 4 x 3 m capture area.

Like the paper's studio (Sect. 4): eight cameras with 1004 x 1004 sensors placed
convergently around the centre of the capture volume.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from toolkit.camera import Camera, Rig, look_at
from toolkit.checks import check_int, check_positive

__all__ = ["studio_rig", "color_responses", "invert_color_response"]


def studio_rig(
    *,
    n_cameras: int = 8,
    size: tuple[int, int] = (1004, 1004),
    fov_deg: float = 52.0,
    radius_m: float = 4.2,
    heights_m: Sequence[float] = (2.3, 1.2),
    target: Sequence[float] = (0.0, 0.0, 0.95),
    distortion: Sequence[float] = (-0.08, 0.02, 0.0, 0.0, 0.0),
    rng: np.random.Generator | int | None = 0,
) -> Rig:
    """Cameras on a circle of ``radius_m`` around the origin, looking at ``target``.

    Parameters
    ----------
    n_cameras : int, default 8
    size : (width, height) [px], default (1004, 1004)
    fov_deg : float
        Horizontal field of view [deg]; sets the focal length.
    radius_m : float
        Distance of the cameras from the vertical axis through the origin [m].
    heights_m : sequence of float
        Camera heights above the floor [m], used in turn (high, low, high, ...).
    target : (3,) float
        The point every camera looks at [m].
    distortion : (5,) float
        OpenCV ``k1 k2 p1 p2 k3`` for every camera (k1 varied slightly per camera).
    rng : Generator, int or None
        Jitter of positions (a few cm), aim and distortion, so cameras are not identical.

    Returns
    -------
    Rig
        Cameras named ``c0 .. c{n-1}`` in order around the circle.
    """
    from toolkit.checks import check_rng

    n = check_int(n_cameras, name="n_cameras", minimum=1)
    check_positive(radius_m, name="radius_m")
    gen = check_rng(rng)
    w, _ = size
    focal = (w / 2) / np.tan(np.radians(check_positive(fov_deg, name="fov_deg")) / 2)
    target = np.asarray(target, dtype=float)
    cams: list[Camera] = []
    for i in range(n):
        a = 2 * np.pi * i / n + gen.uniform(-0.05, 0.05)
        h = heights_m[i % len(heights_m)] + gen.uniform(-0.05, 0.05)
        r = radius_m + gen.uniform(-0.1, 0.1)
        eye = np.array([r * np.cos(a), r * np.sin(a), h])
        aim = target + gen.uniform(-0.05, 0.05, 3)
        dist = np.asarray(distortion, dtype=float).copy()
        dist[0] *= 1 + gen.uniform(-0.1, 0.1)
        cams.append(look_at(f"c{i}", eye, aim, size=tuple(size), focal_px=focal * (1 + gen.uniform(-0.01, 0.01)), dist=dist))
    return Rig(cameras=tuple(cams))


def color_responses(
    n_cameras: int, *, strength: float = 1.0, rng: np.random.Generator | int | None = 0
) -> np.ndarray:
    """Per-camera colour responses of the virtual studio: gain and offset per channel.

    A camera records ``rgb_cam = A @ [rgb_true, 1]`` (then clipped and quantized) with
    ``A = [diag(gain) | offset]``; gains within about +-15 %, offsets within about
    +-12 levels (for ``strength`` 1). Camera responses of a real studio differ this much
    before colour calibration (Sect. 4).

    Returns
    -------
    (n_cameras, 3, 4) float64
    """
    from toolkit.checks import check_rng

    gen = check_rng(rng)
    n = check_int(n_cameras, name="n_cameras", minimum=1)
    A = np.zeros((n, 3, 4))
    for i in range(n):
        A[i, :, :3] = np.diag(1.0 + strength * gen.uniform(-0.15, 0.15, 3))
        A[i, :, 3] = strength * gen.uniform(-12.0, 12.0, 3)
    return A


def invert_color_response(A: np.ndarray) -> np.ndarray:
    """The 3x4 affine map that undoes ``A`` (camera colour -> true colour)."""
    A = np.asarray(A, dtype=float)
    M = np.linalg.inv(A[:, :3])
    return np.hstack([M, -(M @ A[:, 3])[:, None]])

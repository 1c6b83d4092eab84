"""Temporal Gaussian filtering of per-vertex displacement sequences (end of Sect. 7.3).

"To remove temporal noise from the dynamically refined body geometry the vertex
displacements are gauss-filtered in a post-processing step." The filter runs along
the frame axis with ``scipy.ndimage.gaussian_filter1d``. Missing frames (NaN) are
handled by normalized convolution: the data with NaN set to 0 and a 0/1 validity
weight are filtered alike and divided, so a missing value is filled from its valid
neighbours in time and valid values are not pulled towards zero.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from scipy.ndimage import gaussian_filter1d

from .checks import check_array, check_choice, check_int, check_nonnegative

__all__ = ["gaussian_filter_time", "BOUNDARY_MODES"]

BOUNDARY_MODES = ("nearest", "reflect", "mirror", "wrap")


def gaussian_filter_time(
    D: Any,
    *,
    sigma_frames: float,
    axis: int = 0,
    mode: str = "nearest",
    truncate: float = 4.0,
) -> np.ndarray:
    """Gaussian-filter a sequence along its time axis, tolerating missing frames.

    Parameters
    ----------
    D : (T, ...) float
        Values per frame along ``axis`` (e.g. ``(T, n)`` normal displacements [m] or
        ``(T, n, 3)`` displacement vectors [m]). NaN marks a missing value.
    sigma_frames : float
        Standard deviation of the Gaussian [frames], >= 0; 0 returns a copy (with
        NaN left in place).
    axis : int, default 0
        The frame axis.
    mode : {'nearest', 'reflect', 'mirror', 'wrap'}, default 'nearest'
        How the sequence is extended past its first and last frame
        (``scipy.ndimage`` boundary modes). ``'nearest'`` repeats the end frames, so a
        constant sequence stays constant and the ends are not pulled towards zero.
    truncate : float, default 4.0
        Kernel half-width in standard deviations.

    Returns
    -------
    ndarray, the shape of ``D``, float64
        Filtered values, in the unit of ``D``. A value stays NaN only where no valid
        value lies within the kernel's reach in its time series.
    """
    X = check_array(D, name="D", finite=False)
    if np.any(np.isinf(X)):
        raise ValueError("D must not hold infinite values (NaN marks a missing frame)")
    s = check_nonnegative(sigma_frames, name="sigma_frames")
    if X.ndim == 0:
        raise ValueError("D must have at least one (time) axis, got a scalar")
    ax = check_int(axis, name="axis", minimum=-X.ndim, maximum=X.ndim - 1)
    mode = check_choice(mode, BOUNDARY_MODES, name="mode")
    tr = check_nonnegative(truncate, name="truncate")
    if s == 0 or X.shape[ax] == 0:
        return X
    valid = ~np.isnan(X)
    if valid.all():
        return gaussian_filter1d(X, s, axis=ax, mode=mode, truncate=tr)
    num = gaussian_filter1d(np.where(valid, X, 0.0), s, axis=ax, mode=mode, truncate=tr)
    den = gaussian_filter1d(valid.astype(np.float64), s, axis=ax, mode=mode, truncate=tr)
    with np.errstate(invalid="ignore", divide="ignore"):
        out = num / den
    out[den <= 1e-12] = np.nan
    return out

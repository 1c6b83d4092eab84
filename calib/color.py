"""Colour calibration (paper Sect. 4): a 3x4 affine map per camera into the reference camera's colours.

Corresponding colours come from the calibration footage itself: the board's black
squares, its white paper and, where the board carries one, the colour chart, located
in every camera through the calibrated board pose. Each surface patch is sampled on a
small grid inside it (away from its edges) with bilinear interpolation and averaged;
samples near saturation, too oblique or too small in the image are left out.

For every pair of cameras that saw the same patch at the same instant,
``A_c @ [rgb_c, 1] = A_d @ [rgb_d, 1]``, with ``A_ref = [I | 0]``. These equations are
linear in the unknown maps and independent per output channel; they are solved by
least squares (``numpy.linalg.lstsq``), then pairs whose residual exceeds
``reject_k`` robust standard deviations (1.4826 MAD) are dropped and the fit repeated.
Cameras that are not linked to the reference by any shared patch keep the identity.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from concurrent.futures import ThreadPoolExecutor
from typing import Any, NamedTuple

import cv2
import numpy as np
from scipy.sparse.csgraph import connected_components

from toolkit.camera import Rig
from toolkit.checks import check_array, check_int, check_positive

from .boards import Board

__all__ = ["ColorCalibration", "ColorSamples", "estimate_color_transforms", "pair_color_difference", "sample_board_colors", "surface_patches"]


class ColorSamples(NamedTuple):
    """Colours of board patches seen by the cameras.

    Attributes
    ----------
    values : (n_cameras, k, 3) float64
        Mean RGB (0..255) of each (frame, patch) observation; NaN where a camera did
        not see it (or the sample was rejected).
    frame : (k,) int64
        The frame of each observation.
    patch : (k,) int64
        Index into :func:`surface_patches` of the board.
    """

    values: np.ndarray
    frame: np.ndarray
    patch: np.ndarray


class ColorCalibration(NamedTuple):
    """The result of :func:`estimate_color_transforms`.

    Attributes
    ----------
    transforms : (n_cameras, 3, 4) float64
        ``rgb_ref = A @ [r, g, b, 1]`` per camera (identity for the reference).
    before, after : float
        Mean RGB distance between two cameras' values of the same patch at the same
        instant, before and after the transforms, over all valid pairs [levels].
    n_pairs : int
        Camera pairs of observations used.
    inlier_fraction : float
        Share of pairs kept by the outlier rejection.
    linked : (n_cameras,) bool
        Cameras linked to the reference by shared patches (others keep the identity).
    """

    transforms: np.ndarray
    before: float
    after: float
    n_pairs: int
    inlier_fraction: float
    linked: np.ndarray

    @property
    def reduction(self) -> float:
        """``1 - after / before``: the share of the colour difference removed."""
        return float(1.0 - self.after / self.before) if self.before > 0 else 0.0


def surface_patches(board: Board) -> tuple[np.ndarray, np.ndarray]:
    """Plain-coloured patches of the board: centres ``(k, 3)`` [m] and half-sizes ``(k, 2)`` [m].

    Black squares, white paper (beside the ChArUco markers or the white squares), then
    the chart patches. The half-sizes bound the sampling grid inside each patch.
    """
    s = board.square_length_m
    black, white = board.square_centres()
    half_b = np.tile([s / 4, s / 4], (len(black), 1))
    if board.type == "charuco":
        m = (s - float(board.marker_length_m)) / 2
        half_w = np.tile([m / 4, s / 4], (len(white), 1))
    else:
        half_w = np.tile([s / 4, s / 4], (len(white), 1))
    C = [black, white]
    H = [half_b, half_w]
    if board.chart is not None:
        C.append(board.chart.patch_centres())
        H.append(np.tile([board.chart.patch_m / 4, board.chart.patch_m / 4], (board.chart.n_patches, 1)))
    return np.concatenate(C), np.concatenate(H)


def sample_board_colors(
    rig: Rig,
    board: Board,
    board_poses: dict[int, np.ndarray],
    load_image: Callable[[int, int], np.ndarray],
    *,
    frames: Sequence[int] | None = None,
    grid: int = 3,
    min_patch_px: float = 8.0,
    min_cos: float = 0.3,
    saturation: tuple[float, float] = (4.0, 251.0),
    workers: int = 2,
) -> ColorSamples:
    """Sample the board's plain patches in every camera that sees them.

    Parameters
    ----------
    rig : Rig
        Calibrated cameras.
    board : Board
    board_poses : dict frame -> (4, 4) float
        Board -> world transforms.
    load_image : callable(camera_index, frame) -> (h, w, 3) uint8 RGB
    frames : sequence of int, optional
        Frames to use (default: all of ``board_poses``).
    grid : int
        Samples per side of the grid inside a patch.
    min_patch_px : float
        A patch must be at least this many pixels across in the image (its sampling
        grid spans the central half), so that blur does not mix in its neighbours.
    min_cos : float
        Views more oblique than ``arccos(min_cos)`` are skipped.
    saturation : (low, high)
        Samples with a channel outside ``[low, high]`` are rejected.

    Returns
    -------
    ColorSamples
    """
    g = check_int(grid, name="grid", minimum=1)
    check_positive(min_patch_px, name="min_patch_px")
    centres, half = surface_patches(board)
    lin = np.linspace(-1.0, 1.0, g) if g > 1 else np.zeros(1)
    ox, oy = np.meshgrid(lin, lin)
    offs = np.stack([ox.ravel(), oy.ravel()], axis=1)  # (g*g, 2)
    pts = centres[:, None, :2] + offs[None] * half[:, None, :]
    pts = np.concatenate([pts, np.zeros(pts.shape[:2] + (1,))], axis=2).reshape(-1, 3)
    n_p, n_s = len(centres), g * g
    use = sorted(board_poses) if frames is None else [int(f) for f in frames if int(f) in board_poses]
    n_cam = len(rig)
    values = np.full((n_cam, len(use) * n_p, 3), np.nan)

    def one(job: tuple[int, int]) -> None:
        fi, c = job
        f = use[fi]
        cam = rig[c]
        T = board_poses[f]
        n = T[:3, 2]
        X = pts @ T[:3, :3].T + T[:3, 3]
        view = X.mean(axis=0) - cam.centre
        cosv = float(view @ n) / np.linalg.norm(view)
        if cosv < min_cos:  # the printed side faces -n
            return
        uv = cam.project(X).reshape(n_p, n_s, 2)
        depth = cam.depth(X).reshape(n_p, n_s)
        w, h = cam.size
        inside = np.all((uv[..., 0] >= 1) & (uv[..., 0] <= w - 2) & (uv[..., 1] >= 1) & (uv[..., 1] <= h - 2) & (depth > 0), axis=1)
        # The grid's extent along the patch's own axes in the image (an oblique or
        # rotated thin strip is narrow across, however wide its bounding box).
        G = uv.reshape(n_p, g, g, 2)
        wx = np.linalg.norm(G[:, :, -1] - G[:, :, 0], axis=2).min(axis=1)
        wy = np.linalg.norm(G[:, -1, :] - G[:, 0, :], axis=2).min(axis=1)
        span = np.minimum(wx, wy)
        ok = inside & (2 * span >= min_patch_px)
        if not ok.any():
            return
        img = np.asarray(load_image(c, f))
        m = uv.reshape(-1, 2).astype(np.float32)
        samp = cv2.remap(img, m[:, 0].reshape(-1, 1), m[:, 1].reshape(-1, 1), cv2.INTER_LINEAR).reshape(n_p, n_s, 3).astype(float)
        lo, hi = saturation
        ok &= np.all((samp >= lo) & (samp <= hi), axis=(1, 2))
        vals = samp.mean(axis=1)
        vals[~ok] = np.nan
        values[c, fi * n_p : (fi + 1) * n_p] = vals

    jobs = [(fi, c) for fi in range(len(use)) for c in range(n_cam)]
    if workers > 1:
        with ThreadPoolExecutor(workers) as ex:
            list(ex.map(one, jobs))
    else:
        for j in jobs:
            one(j)
    frame = np.repeat(np.asarray(use, dtype=np.int64), n_p)
    patch = np.tile(np.arange(n_p, dtype=np.int64), len(use))
    return ColorSamples(values=values, frame=frame, patch=patch)


def _pairs(values: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    seen = np.all(np.isfinite(values), axis=2)  # (n_cam, k)
    ci, di, ki = [], [], []
    n = len(values)
    for c in range(n):
        for d in range(c + 1, n):
            k = np.flatnonzero(seen[c] & seen[d])
            ci.append(np.full(len(k), c))
            di.append(np.full(len(k), d))
            ki.append(k)
    if not ci:
        z = np.zeros(0, dtype=np.int64)
        return z, z, z
    return np.concatenate(ci).astype(np.int64), np.concatenate(di).astype(np.int64), np.concatenate(ki).astype(np.int64)


def pair_color_difference(values: Any, transforms: Any | None = None) -> float:
    """Mean RGB distance between cameras' values of the same observation [levels].

    Parameters
    ----------
    values : (n_cameras, k, 3) float, NaN where unseen
    transforms : (n_cameras, 3, 4) float, optional
        Applied first (``A @ [rgb, 1]``).
    """
    V = check_array(values, name="values", finite=False)
    if V.ndim != 3 or V.shape[2] != 3:
        raise ValueError(f"values must have shape (n_cameras, k, 3), got {V.shape}")
    if transforms is not None:
        A = check_array(transforms, name="transforms", shape=(len(V), 3, 4))
        V = np.einsum("cij,ckj->cki", A[:, :, :3], V) + A[:, None, :, 3]
    c, d, k = _pairs(V)
    if len(k) == 0:
        return float("nan")
    return float(np.mean(np.linalg.norm(V[c, k] - V[d, k], axis=1)))


def estimate_color_transforms(
    values: Any,
    *,
    reference: int = 0,
    n_iterations: int = 5,
    reject_k: float = 3.0,
    min_threshold: float = 1.0,
) -> ColorCalibration:
    """Affine colour maps into the reference camera's colours from shared patch colours.

    Parameters
    ----------
    values : (n_cameras, k, 3) float
        Colours of observations (NaN where unseen), e.g. ``ColorSamples.values``.
    reference : int
        The camera whose colours are the reference (its map is the identity).
    n_iterations : int
        Rounds of fit and outlier rejection.
    reject_k : float
        Pairs with a residual above ``reject_k`` robust sigmas (and above
        ``min_threshold`` levels) are outliers.

    Returns
    -------
    ColorCalibration
    """
    V = check_array(values, name="values", finite=False)
    if V.ndim != 3 or V.shape[2] != 3:
        raise ValueError(f"values must have shape (n_cameras, k, 3), got {V.shape}")
    n = len(V)
    ref = check_int(reference, name="reference", minimum=0, maximum=n - 1)
    check_int(n_iterations, name="n_iterations", minimum=1)
    check_positive(reject_k, name="reject_k")
    c, d, k = _pairs(V)
    adj = np.zeros((n, n), dtype=np.int8)
    adj[c, d] = 1
    _, lab = connected_components(adj, directed=False)
    linked = lab == lab[ref]
    A = np.tile(np.hstack([np.eye(3), np.zeros((3, 1))]), (n, 1, 1))
    before = pair_color_difference(V)
    if len(k) == 0 or linked.sum() < 2:
        return ColorCalibration(A, before, before, 0, 0.0, linked)
    sel = linked[c] & linked[d]
    c, d, k = c[sel], d[sel], k[sel]
    unknown = [i for i in range(n) if linked[i] and i != ref]
    col = {cam: j for j, cam in enumerate(unknown)}
    scale = 255.0
    Xh = np.concatenate([V / scale, np.ones(V.shape[:2] + (1,))], axis=2)  # (n, k, 4)
    inl = np.ones(len(k), dtype=bool)
    for _ in range(n_iterations):
        cc, dd, kk = c[inl], d[inl], k[inl]
        M = np.zeros((len(kk), 4 * len(unknown)))
        rhs = np.zeros((len(kk), 3))
        for side, sign in ((cc, 1.0), (dd, -1.0)):
            xs = Xh[side, kk]
            for cam, j in col.items():
                rows = side == cam
                M[rows, 4 * j : 4 * j + 4] += sign * xs[rows]
            rows = side == ref
            rhs[rows] -= sign * xs[rows, :3]
        sol = np.linalg.lstsq(M, rhs, rcond=None)[0]  # (4 * u, 3): one column per channel
        for cam, j in col.items():
            a = sol[4 * j : 4 * j + 4].T  # (3, 4) on the scaled values
            A[cam] = np.hstack([a[:, :3], a[:, 3:] * scale])
        W = np.einsum("cij,ckj->cki", A[:, :, :3], V) + A[:, None, :, 3]
        r = np.linalg.norm(W[c, k] - W[d, k], axis=1)
        med = np.median(r[inl])
        sigma = 1.4826 * np.median(np.abs(r[inl] - med))
        new = r <= max(med + reject_k * sigma, min_threshold)
        if np.array_equal(new, inl):
            break
        inl = new
    after = pair_color_difference(V, A)
    return ColorCalibration(A, before, after, len(k), float(inl.mean()), linked)

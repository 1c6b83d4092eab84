"""Extrinsics: every camera in one frame, by a spanning tree of shared views and a bundle adjustment.

1. The overlap matrix counts, for each pair of cameras, the frames in which both saw
   the board. A disconnected overlap graph is an error naming the cameras cut off from
   the reference camera.
2. Initialisation along a maximum-weight spanning tree of that graph (most shared views
   first) from the reference camera: the relative pose of each tree edge is the one,
   among the per-frame estimates ``T_j,f @ inv(T_i,f)``, with the smallest median
   reprojection error over all shared frames (robust to a bad view).
3. A global bundle adjustment over all camera poses, board poses and (optionally)
   intrinsics: ``scipy.optimize.least_squares`` (trust region, ``soft_l1`` robust loss
   with a 1 px scale, sparse Jacobian). The reference camera stays at the identity,
   which fixes the gauge; the world frame is set afterwards (:mod:`calib.world`).

Poses here are world -> camera, ``X_cam = R @ X + t``, and board -> world
``X = R_b @ X_board + t_b``.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any, NamedTuple

import cv2
import numpy as np
from scipy.optimize import least_squares
from scipy.sparse import coo_matrix, csr_matrix
from scipy.sparse.csgraph import (
    breadth_first_order,
    connected_components,
    minimum_spanning_tree,
)
from scipy.spatial.transform import Rotation

from toolkit.checks import check_array, check_int

from .boards import Board
from .detect import Detection

__all__ = [
    "BundleResult",
    "Observations",
    "bundle_adjust",
    "format_overlap",
    "initial_poses",
    "overlap_matrix",
    "require_connected",
    "spanning_tree",
]


class Observations(NamedTuple):
    """Board corners of all cameras, flattened.

    Attributes
    ----------
    camera : (k,) int64
        Camera index of each corner observation.
    frame : (k,) int64
        Frame index.
    points : (k, 3) float64
        The corner in the board frame [m].
    uv : (k, 2) float64
        Where it was detected [px].
    """

    camera: np.ndarray
    frame: np.ndarray
    points: np.ndarray
    uv: np.ndarray

    @classmethod
    def from_detections(cls, per_camera: Sequence[dict[int, Detection]], board: Board) -> Observations:
        """From ``per_camera[c][frame] = Detection`` (only the views to use)."""
        pts3 = board.corner_points()
        cam, fr, P, uv = [], [], [], []
        for c, views in enumerate(per_camera):
            for f in sorted(views):
                d = views[f]
                cam.append(np.full(len(d.ids), c))
                fr.append(np.full(len(d.ids), f))
                P.append(pts3[d.ids])
                uv.append(d.corners)
        if not cam:
            return cls(np.zeros(0, np.int64), np.zeros(0, np.int64), np.zeros((0, 3)), np.zeros((0, 2)))
        return cls(
            np.concatenate(cam).astype(np.int64), np.concatenate(fr).astype(np.int64), np.concatenate(P), np.concatenate(uv)
        )


def overlap_matrix(frames: Sequence[Any], *, n_frames: int | None = None) -> np.ndarray:
    """Shared board views between cameras.

    Parameters
    ----------
    frames : sequence of (k_c,) int
        For each camera, the frames in which it saw the board.

    Returns
    -------
    (n, n) int64
        ``M[i, j]`` = frames seen by both i and j; the diagonal counts each camera's views.
    """
    sets = [np.unique(check_array(f, name="frames", dtype=np.int64).ravel()) for f in frames]
    n = len(sets)
    top = n_frames if n_frames is not None else 1 + max((int(s.max()) for s in sets if len(s)), default=-1)
    A = np.zeros((n, max(top, 0)), dtype=np.int64)
    for i, s in enumerate(sets):
        A[i, s] = 1
    return A @ A.T


def format_overlap(overlap: np.ndarray, names: Sequence[str]) -> str:
    """The overlap matrix as a text table (shared board views per camera pair)."""
    M = np.asarray(overlap)
    w = max(4, max(len(n) for n in names) + 1, len(str(int(M.max(initial=0)))) + 1)
    lines = [" " * w + "".join(f"{n:>{w}}" for n in names)]
    for i, n in enumerate(names):
        lines.append(f"{n:>{w}}" + "".join(f"{int(M[i, j]):>{w}}" for j in range(len(names))))
    return "\n".join(lines)


def require_connected(overlap: np.ndarray, names: Sequence[str], *, reference: int = 0, min_shared: int = 1) -> None:
    """Raise a ``ValueError`` naming the cameras not linked to ``reference`` by shared views.

    Two cameras are linked when they share at least ``min_shared`` frames.
    """
    M = np.asarray(overlap)
    n = len(names)
    if M.shape != (n, n):
        raise ValueError(f"overlap must have shape ({n}, {n}), got {M.shape}")
    adj = (M >= min_shared) & ~np.eye(n, dtype=bool)
    _, labels = connected_components(adj.astype(np.int8), directed=False)
    cut = [names[i] for i in range(n) if labels[i] != labels[reference]]
    if cut:
        groups: dict[int, list[str]] = {}
        for i in range(n):
            groups.setdefault(int(labels[i]), []).append(names[i])
        desc = "; ".join("{" + ", ".join(g) + "}" for g in groups.values())
        raise ValueError(
            f"the cameras' overlap graph is disconnected: camera(s) {', '.join(cut)} share no board view "
            f"(at least {min_shared} frame(s)) with the group of reference camera {names[reference]}; groups: {desc}. "
            "Record frames where the board is seen by a camera of each group at the same time"
        )


def spanning_tree(overlap: np.ndarray, *, reference: int = 0) -> list[tuple[int, int]]:
    """Edges ``(child, parent)`` of a maximum-weight spanning tree, in breadth-first order from ``reference``."""
    M = np.asarray(overlap, dtype=float)
    n = len(M)
    if n == 1:
        return []
    W = np.where((M > 0) & ~np.eye(n, dtype=bool), M.max() + 1.0 - M, 0.0)
    T = minimum_spanning_tree(W)
    T = T + T.T
    order, pred = breadth_first_order(T, reference, directed=False, return_predecessors=True)
    return [(int(c), int(pred[c])) for c in order[1:]]


def _T(rvec: Any, tvec: Any) -> np.ndarray:
    T = np.eye(4)
    T[:3, :3] = cv2.Rodrigues(np.asarray(rvec, float).reshape(3))[0]
    T[:3, 3] = np.asarray(tvec, float).reshape(3)
    return T


def _reproj(T_board_cam: np.ndarray, pts: np.ndarray, uv: np.ndarray, K: np.ndarray, dist: np.ndarray) -> float:
    rv = cv2.Rodrigues(T_board_cam[:3, :3])[0]
    proj, _ = cv2.projectPoints(pts, rv, T_board_cam[:3, 3], K, dist)
    return float(np.sqrt(np.mean(np.sum((proj.reshape(-1, 2) - uv) ** 2, axis=1))))


def initial_poses(
    board_in_camera: Sequence[dict[int, np.ndarray]],
    per_camera: Sequence[dict[int, Detection]],
    board: Board,
    Ks: Sequence[np.ndarray],
    dists: Sequence[np.ndarray],
    overlap: np.ndarray,
    *,
    reference: int = 0,
) -> tuple[np.ndarray, dict[int, np.ndarray]]:
    """Camera poses in the reference camera's frame and board poses, from single-camera board poses.

    Parameters
    ----------
    board_in_camera : per camera, frame -> (4, 4) board -> camera transform
    per_camera : per camera, frame -> Detection
    board, Ks, dists : the board and each camera's intrinsics
    overlap : (n, n) int
    reference : int

    Returns
    -------
    cameras : (n, 4, 4) float64
        World (= reference camera) -> camera transforms.
    boards : dict frame -> (4, 4) float64
        Board -> world, from the camera that saw the most corners in that frame.
    """
    n = len(board_in_camera)
    pts3 = board.corner_points()
    cams = np.full((n, 4, 4), np.nan)
    cams[reference] = np.eye(4)
    for child, parent in spanning_tree(overlap, reference=reference):
        shared = sorted(set(board_in_camera[child]) & set(board_in_camera[parent]))
        best, best_err = None, np.inf
        cands = [board_in_camera[child][f] @ np.linalg.inv(board_in_camera[parent][f]) for f in shared]
        for T_cp in cands:
            errs = [
                _reproj(T_cp @ board_in_camera[parent][f], pts3[per_camera[child][f].ids], per_camera[child][f].corners,
                        Ks[child], dists[child])
                for f in shared
            ]
            e = float(np.median(errs))
            if e < best_err:
                best, best_err = T_cp, e
        cams[child] = best @ cams[parent]
    boards: dict[int, np.ndarray] = {}
    frames = sorted(set().union(*[set(b) for b in board_in_camera]))
    for f in frames:
        seen = [c for c in range(n) if f in board_in_camera[c] and np.all(np.isfinite(cams[c]))]
        if not seen:
            continue
        c = max(seen, key=lambda k: len(per_camera[k][f].ids))
        boards[f] = np.linalg.inv(cams[c]) @ board_in_camera[c][f]
    return cams, boards


class _Solution(NamedTuple):
    x: np.ndarray
    fun: np.ndarray
    nfev: int


def _robust(loss: str, z: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``rho(z)`` and ``rho'(z)`` of scipy's robust losses, ``z = (r / f_scale)**2``."""
    if loss == "linear":
        return z, np.ones_like(z)
    if loss == "soft_l1":
        s = np.sqrt(1 + z)
        return 2 * (s - 1), 1 / s
    if loss == "huber":
        big = z > 1
        sq = np.sqrt(np.where(big, z, 1.0))
        return np.where(big, 2 * sq - 1, z), np.where(big, 1 / sq, 1.0)
    if loss == "cauchy":
        return np.log1p(z), 1 / (1 + z)
    raise ValueError(f"loss must be one of {{'linear', 'soft_l1', 'huber', 'cauchy'}}, got {loss!r}")


def _sparse_lm(fun: Any, jac: Any, x0: np.ndarray, *, loss: str, f_scale: float, ftol: float, max_iter: int) -> _Solution:
    """Levenberg-Marquardt with iteratively reweighted robust loss on the sparse normal equations.

    Written here because SciPy has no LM for sparse Jacobians: with some 10^3 unknowns
    the normal matrix ``J^T W J`` is small and dense, and one Cholesky solve per step
    (``scipy.linalg.cho_factor``) beats the trust-region LSMR iterations by far.
    Marquardt's scaling ``lambda * diag(J^T W J)`` makes steps invariant to parameter units.
    """
    from scipy.linalg import LinAlgError, cho_factor, cho_solve

    def cost_of(r: np.ndarray) -> float:
        return float(0.5 * f_scale**2 * _robust(loss, (r / f_scale) ** 2)[0].sum())

    x = x0.copy()
    r = fun(x)
    cost = cost_of(r)
    lam = 1e-3
    nfev = 1
    for _ in range(max_iter):
        J = jac(x)
        w = _robust(loss, (r / f_scale) ** 2)[1]
        JW = J.multiply(w[:, None]).tocsr()
        A = (J.T @ JW).toarray()
        g = JW.T @ r
        d = np.maximum(np.diag(A), 1e-12)
        improved = False
        for _ in range(12):
            try:
                step = -cho_solve(cho_factor(A + lam * np.diag(d)), g)
            except LinAlgError:
                lam *= 10
                continue
            x_new = x + step
            r_new = fun(x_new)
            nfev += 1
            c_new = cost_of(r_new)
            if c_new < cost:
                improved = True
                rel = (cost - c_new) / max(cost, 1e-300)
                x, r, cost = x_new, r_new, c_new
                lam = max(lam / 3, 1e-9)
                break
            lam *= 4
        if not improved or rel < ftol:
            break
    return _Solution(x=x, fun=r, nfev=nfev)


class BundleResult(NamedTuple):
    """The result of :func:`bundle_adjust`.

    Attributes
    ----------
    cameras : (n, 4, 4) float64
        World -> camera transforms (the reference camera is the identity).
    Ks : (n, 3, 3) float64
    dists : (n, 5) float64
    boards : dict frame -> (4, 4) float64
        Board -> world.
    residuals : (k, 2) float64
        Reprojection error of each observation [px] (projected - detected).
    rms_px : float
        RMS of all residuals [px].
    camera_rms_px : (n,) float64
    n_iterations : int
        Function evaluations of the solver.
    """

    cameras: np.ndarray
    Ks: np.ndarray
    dists: np.ndarray
    boards: dict[int, np.ndarray]
    residuals: np.ndarray
    rms_px: float
    camera_rms_px: np.ndarray
    n_iterations: int


_INTR = ("fx", "fy", "cx", "cy", "k1", "k2", "p1", "p2", "k3")


def bundle_adjust(
    obs: Observations,
    cameras: np.ndarray,
    Ks: Sequence[np.ndarray],
    dists: Sequence[np.ndarray],
    boards: dict[int, np.ndarray],
    *,
    reference: int = 0,
    refine_intrinsics: bool | Sequence[bool] = True,
    fix_k3: bool = False,
    zero_tangent: bool = False,
    fix_aspect: bool = False,
    loss: str = "soft_l1",
    f_scale_px: float = 1.0,
    max_nfev: int = 100,
    ftol: float = 1e-5,
    analytic_jacobian: bool = True,
    solver: str = "lm",
) -> BundleResult:
    """Jointly refine camera poses, board poses and intrinsics by robust least squares.

    Parameters
    ----------
    obs : Observations
    cameras : (n, 4, 4) float
        Initial world -> camera transforms.
    Ks, dists : per camera (3, 3) and (5,)
    boards : dict frame -> (4, 4)
        Initial board -> world transforms; observations of frames not in it are ignored.
    reference : int
        The camera held at its initial pose (gauge).
    refine_intrinsics : bool or sequence of bool
        Per camera (or for all): refine ``fx fy cx cy k1 k2 p1 p2 k3``.
    fix_k3, zero_tangent : bool
        Keep ``k3``, or ``p1`` and ``p2``, out of the refinement (at their initial values).
    fix_aspect : bool
        Refine one focal length, keeping ``fy / fx`` at its initial value.
    solver : {'lm', 'trf'}
        ``'lm'``: Levenberg-Marquardt on the sparse normal equations (below);
        ``'trf'``: ``scipy.optimize.least_squares`` (same loss; slower here, its LSMR
        inner solver needs thousands of products per step on this ill-conditioned
        problem).
    ftol : float
        Relative cost change at which the solver stops (the tail of the trust-region
        iterations moves the cameras by far less than their uncertainty).
    loss : {'linear', 'soft_l1', 'huber', 'cauchy'}
        Robust loss of ``scipy.optimize.least_squares``, scale ``f_scale_px``.

    Returns
    -------
    BundleResult
    """
    n = len(cameras)
    check_int(reference, name="reference", minimum=0, maximum=n - 1)
    if isinstance(refine_intrinsics, (bool, np.bool_)):
        refine = [bool(refine_intrinsics)] * n
    else:
        refine = [bool(r) for r in refine_intrinsics]
        if len(refine) != n:
            raise ValueError(f"refine_intrinsics must have one flag per camera ({n}), got {len(refine)}")
    keep = np.isin(obs.frame, list(boards)) & np.all(np.isfinite(cameras[obs.camera].reshape(len(obs.camera), -1)), axis=1)
    cam_o, fr_o, P_o, uv_o = obs.camera[keep], obs.frame[keep], obs.points[keep], obs.uv[keep]
    frames = np.array(sorted(set(boards) & set(fr_o.tolist())), dtype=np.int64)  # boards nobody sees drop out
    fidx = np.searchsorted(frames, fr_o)
    drop = {"k3"} if fix_k3 else set()
    if zero_tangent:
        drop |= {"p1", "p2"}
    if fix_aspect:
        drop |= {"fy"}
    intr_names = [k for k in _INTR if k not in drop]
    n_int = len(intr_names)
    pose_cams = [c for c in range(n) if c != reference]
    intr_cams = [c for c in range(n) if refine[c]]
    col = 0
    pose_col = {}
    for c in pose_cams:
        pose_col[c] = col
        col += 6
    intr_col = {}
    for c in intr_cams:
        intr_col[c] = col
        col += n_int
    board_col0 = col
    n_par = col + 6 * len(frames)

    def intr_vec(c: int) -> np.ndarray:
        K, d = np.asarray(Ks[c]), np.asarray(dists[c]).ravel()
        full = np.array([K[0, 0], K[1, 1], K[0, 2], K[1, 2], *d[:5]])
        return full[[_INTR.index(k) for k in intr_names]]

    x0 = np.zeros(n_par)
    for c in pose_cams:
        x0[pose_col[c] : pose_col[c] + 3] = cv2.Rodrigues(cameras[c][:3, :3])[0].ravel()
        x0[pose_col[c] + 3 : pose_col[c] + 6] = cameras[c][:3, 3]
    for c in intr_cams:
        x0[intr_col[c] : intr_col[c] + n_int] = intr_vec(c)
    for i, f in enumerate(frames):
        x0[board_col0 + 6 * i : board_col0 + 6 * i + 3] = cv2.Rodrigues(boards[int(f)][:3, :3])[0].ravel()
        x0[board_col0 + 6 * i + 3 : board_col0 + 6 * i + 6] = boards[int(f)][:3, 3]
    by_cam = [np.flatnonzero(cam_o == c) for c in range(n)]

    def unpack(x: np.ndarray) -> tuple[list[np.ndarray], list[np.ndarray], list[np.ndarray], list[np.ndarray], np.ndarray, np.ndarray]:
        Rc, tc, Kc, dc = [], [], [], []
        for c in range(n):
            if c in pose_col:
                j = pose_col[c]
                Rc.append(Rotation.from_rotvec(x[j : j + 3]).as_matrix())
                tc.append(x[j + 3 : j + 6])
            else:
                Rc.append(cameras[c][:3, :3])
                tc.append(cameras[c][:3, 3])
            K = np.array(Ks[c], dtype=float)
            d = np.array(dists[c], dtype=float).ravel()[:5].copy()
            if c in intr_col:
                vals = dict(zip(intr_names, x[intr_col[c] : intr_col[c] + n_int]))
                fy = vals["fy"] if "fy" in vals else vals["fx"] * K[1, 1] / K[0, 0]
                K = np.array([[vals["fx"], K[0, 1], vals["cx"]], [0.0, fy, vals["cy"]], [0.0, 0.0, 1.0]])
                for k, name in enumerate(("k1", "k2", "p1", "p2", "k3")):
                    if name in vals:
                        d[k] = vals[name]
            Kc.append(K)
            dc.append(d)
        bp = x[board_col0:].reshape(-1, 6)
        Rb = Rotation.from_rotvec(bp[:, :3]).as_matrix() if len(bp) else np.zeros((0, 3, 3))
        return Rc, tc, Kc, dc, Rb, bp[:, 3:]

    def project(x: np.ndarray) -> np.ndarray:
        Rc, tc, Kc, dc, Rb, tb = unpack(x)
        out = np.empty((len(cam_o), 2))
        Xw = np.einsum("kij,kj->ki", Rb[fidx], P_o) + tb[fidx]
        zero = np.zeros(3)
        for c in range(n):
            idx = by_cam[c]
            if len(idx) == 0:
                continue
            Xc = Xw[idx] @ Rc[c].T + tc[c]
            uv, _ = cv2.projectPoints(Xc.reshape(-1, 1, 3), zero, zero, Kc[c], dc[c])
            out[idx] = uv.reshape(-1, 2)
        return out

    def fun(x: np.ndarray) -> np.ndarray:
        return (project(x) - uv_o).ravel()

    k = len(cam_o)
    r2 = np.stack([2 * np.arange(k), 2 * np.arange(k) + 1], axis=1)
    jcol = {"fx": 6, "fy": 7, "cx": 8, "cy": 9, "k1": 10, "k2": 11, "p1": 12, "p2": 13, "k3": 14}

    def jac(x: np.ndarray) -> csr_matrix:
        # Analytic Jacobian: cv2.projectPoints gives d(uv)/d(camera pose, f, c, dist); the
        # board pose enters through X_world, with d(uv)/dX_world = d(uv)/dt_cam @ R_cam and
        # dR/dr from cv2.Rodrigues. Exact and about 20x cheaper than finite differences.
        Rc, tc, Kc, dc, Rb, tb = unpack(x)
        bp = x[board_col0:].reshape(-1, 6)
        JR = np.array([cv2.Rodrigues(bp[i, :3])[1] for i in range(len(bp))]).reshape(-1, 3, 3, 3)
        Xw = np.einsum("kij,kj->ki", Rb[fidx], P_o) + tb[fidx]
        dXdr = np.einsum("nkij,nj->nik", JR[fidx], P_o)  # dX_i / dr_k
        R_, C_, V_ = [], [], []

        def put(idx: np.ndarray, vals: np.ndarray, cols: np.ndarray) -> None:
            m = vals.shape[2]
            R_.append(np.broadcast_to(r2[idx][:, :, None], (len(idx), 2, m)).ravel())
            cc = cols[:, None, :] if cols.ndim == 2 else cols[None, None, :]
            C_.append(np.broadcast_to(cc, (len(idx), 2, m)).ravel())
            V_.append(vals.ravel())

        for c in range(n):
            idx = by_cam[c]
            if len(idx) == 0:
                continue
            rv = cv2.Rodrigues(Rc[c])[0]
            _, J = cv2.projectPoints(Xw[idx].reshape(-1, 1, 3), rv, tc[c], Kc[c], dc[c])
            J = J.reshape(len(idx), 2, -1)
            if c in pose_col:
                put(idx, J[:, :, :6], pose_col[c] + np.arange(6))
            if c in intr_col:
                cols_i = []
                vals_i = []
                for j, name in enumerate(intr_names):
                    v = J[:, :, jcol[name]]
                    if name == "fx" and "fy" not in intr_names:
                        v = v + (Kc[c][1, 1] / Kc[c][0, 0]) * J[:, :, 7]
                    vals_i.append(v)
                    cols_i.append(intr_col[c] + j)
                put(idx, np.stack(vals_i, axis=2), np.array(cols_i))
            dpdX = J[:, :, 3:6] @ Rc[c]
            bcols = board_col0 + 6 * fidx[idx][:, None] + np.arange(6)[None]
            put(idx, np.concatenate([np.einsum("nij,njk->nik", dpdX, dXdr[idx]), dpdX], axis=2), bcols)
        return csr_matrix((np.concatenate(V_), (np.concatenate(R_), np.concatenate(C_))), shape=(2 * k, n_par))

    # Sparsity: an observation depends on its camera's pose and intrinsics and its frame's board pose.
    rows, cols = [], []
    for c in range(n):
        idx = by_cam[c]
        blocks = []
        if c in pose_col:
            blocks.append(np.arange(pose_col[c], pose_col[c] + 6))
        if c in intr_col:
            blocks.append(np.arange(intr_col[c], intr_col[c] + n_int))
        if blocks and len(idx):
            cc = np.concatenate(blocks)
            rr = r2[idx].ravel()
            rows.append(np.repeat(rr, len(cc)))
            cols.append(np.tile(cc, len(rr)))
    bc = board_col0 + 6 * fidx[:, None] + np.arange(6)[None]
    rows.append(np.repeat(r2, 6, axis=1).ravel())
    cols.append(np.repeat(bc[:, None, :], 2, axis=1).ravel())
    rows_a, cols_a = np.concatenate(rows), np.concatenate(cols)
    S = coo_matrix((np.ones(len(rows_a), dtype=np.int8), (rows_a, cols_a)), shape=(2 * k, n_par)).tocsr()
    S.data[:] = 1
    if k == 0 or n_par == 0:
        raise ValueError("bundle_adjust needs observations of boards with an initial pose")
    jac_mode: Any = jac if analytic_jacobian else "2-point"
    if solver == "lm":
        sol = _sparse_lm(fun, jac, x0, loss=loss, f_scale=f_scale_px, ftol=ftol, max_iter=max_nfev)
    else:
        sol = least_squares(
            fun, x0, jac=jac_mode, jac_sparsity=None if jac_mode is jac else S, method="trf", loss=loss, f_scale=f_scale_px,
            x_scale="jac", xtol=1e-8, ftol=ftol, gtol=1e-10, max_nfev=max_nfev, tr_options={"regularize": False},
        )
    Rc, tc, Kc, dc, Rb, tb = unpack(sol.x)
    cams = np.zeros((n, 4, 4))
    for c in range(n):
        cams[c] = np.eye(4)
        cams[c][:3, :3] = Rc[c]
        cams[c][:3, 3] = tc[c]
    out_boards = {}
    for i, f in enumerate(frames):
        T = np.eye(4)
        T[:3, :3] = Rb[i]
        T[:3, 3] = tb[i]
        out_boards[int(f)] = T
    res = sol.fun.reshape(-1, 2)
    full = np.full((len(obs.camera), 2), np.nan)
    full[keep] = res
    d2 = np.sum(res**2, axis=1)
    cam_rms = np.array([np.sqrt(d2[by_cam[c]].mean()) if len(by_cam[c]) else np.nan for c in range(n)])
    return BundleResult(
        cameras=cams, Ks=np.array(Kc), dists=np.array(dc), boards=out_boards, residuals=full,
        rms_px=float(np.sqrt(d2.mean())), camera_rms_px=cam_rms, n_iterations=int(sol.nfev),
    )

"""Bundle adjustment of a rig: camera poses, board poses and intrinsics by robust least squares.

Levenberg-Marquardt on the sparse normal equations with an iteratively reweighted
robust loss (``soft_l1`` with a 1 px scale by default) and an analytic Jacobian from
``cv2.projectPoints``. The reference camera stays at its initial pose, which fixes the
gauge; the world frame is set afterwards (:mod:`calib.world`). Each camera refines only
the intrinsics its own views determine (``free_intrinsics``) and, with ``priors``, stays
near its single-camera estimate within that estimate's uncertainty. Sect. 4 (calibration).

Poses are world -> camera, ``X_cam = R @ X + t``, and board -> world ``X = R_b @ X_board + t_b``.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any, NamedTuple

import cv2
import numpy as np
from scipy.sparse import csr_matrix
from scipy.spatial.transform import Rotation

from toolkit.checks import check_int

from .boards import Board
from .detect import Detection

__all__ = ["INTRINSIC_NAMES", "BundleResult", "Observations", "bundle_adjust"]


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


def _sparse_lm(
    fun: Any, jac: Any, x0: np.ndarray, *, loss: str, f_scale: float, ftol: float, max_iter: int, n_linear: int = 0
) -> _Solution:
    """Levenberg-Marquardt with iteratively reweighted robust loss on the sparse normal equations.

    Written here because SciPy has no LM for sparse Jacobians: with some 10^3 unknowns
    the normal matrix ``J^T W J`` is small and sparse (board poses couple only through
    the cameras), and one sparse LU solve per step (``scipy.sparse.linalg.splu``, no
    threaded BLAS to fight over a busy machine's cores) beats the trust-region LSMR
    iterations by far.
    Marquardt's scaling ``lambda * diag(J^T W J)`` makes steps invariant to parameter units.
    The last ``n_linear`` residuals (priors) take no robust loss.
    """
    from scipy.sparse import diags
    from scipy.sparse.linalg import splu

    def weights_cost(r: np.ndarray) -> tuple[np.ndarray, float]:
        m = len(r) - n_linear
        rho, w = _robust(loss, (r[:m] / f_scale) ** 2)
        cost = 0.5 * f_scale**2 * rho.sum() + 0.5 * float(np.sum(r[m:] ** 2))
        return np.concatenate([w, np.ones(n_linear)]), float(cost)

    x = x0.copy()
    r = fun(x)
    cost = weights_cost(r)[1]
    lam = 1e-3
    nfev = 1
    for _ in range(max_iter):
        J = jac(x)
        w = weights_cost(r)[0]
        JW = J.multiply(w[:, None]).tocsr()
        A = (J.T @ JW).tocsc()
        g = JW.T @ r
        d = np.maximum(A.diagonal(), 1e-12)
        improved = False
        for _ in range(12):
            try:
                step = -splu((A + diags(lam * d)).tocsc()).solve(g)
            except RuntimeError:  # singular
                lam *= 10
                continue
            if not np.all(np.isfinite(step)):
                lam *= 10
                continue
            x_new = x + step
            r_new = fun(x_new)
            nfev += 1
            c_new = weights_cost(r_new)[1]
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


#: The intrinsic parameters, in the order of ``free_intrinsics`` and ``priors``.
INTRINSIC_NAMES = ("fx", "fy", "cx", "cy", "k1", "k2", "p1", "p2", "k3")
_INTR = INTRINSIC_NAMES


def _free_sets(
    n: int, free_intrinsics: Sequence[Sequence[str]] | None, refine: list[bool], fix_k3: bool, zero_tangent: bool,
    fix_aspect: bool,
) -> list[list[str]]:
    if free_intrinsics is not None:
        if len(free_intrinsics) != n:
            raise ValueError(f"free_intrinsics must name the free parameters of each of the {n} cameras, got {len(free_intrinsics)}")
        out = []
        for names in free_intrinsics:
            bad = sorted(set(names) - set(_INTR))
            if bad:
                raise ValueError(f"free_intrinsics names unknown parameters {bad} (known: {list(_INTR)})")
            if "fy" in names and "fx" not in names:
                raise ValueError("free_intrinsics: 'fy' free needs 'fx' free (a fixed aspect ratio ties fy to fx)")
            out.append([k for k in _INTR if k in names])
        return out
    drop = {"k3"} if fix_k3 else set()
    if zero_tangent:
        drop |= {"p1", "p2"}
    if fix_aspect:
        drop |= {"fy"}
    return [[k for k in _INTR if k not in drop] if refine[c] else [] for c in range(n)]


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
    free_intrinsics: Sequence[Sequence[str]] | None = None,
    priors: Sequence[dict[str, float] | None] | None = None,
    loss: str = "soft_l1",
    f_scale_px: float = 1.0,
    max_nfev: int = 100,
    ftol: float = 1e-5,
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
        Per camera (or for all): refine ``fx fy cx cy k1 k2 p1 p2 k3`` (less what the
        three flags below hold). Ignored when ``free_intrinsics`` is given.
    fix_k3, zero_tangent : bool
        Keep ``k3``, or ``p1`` and ``p2``, out of the refinement (at their initial values).
    fix_aspect : bool
        Refine one focal length, keeping ``fy / fx`` at its initial value.
    free_intrinsics : sequence of sequence of str, optional
        Per camera, the names (of :data:`INTRINSIC_NAMES`) refined; the others stay at
        their initial values. ``fx`` free without ``fy`` keeps ``fy / fx``.
    priors : sequence of (dict name -> sigma) or None, optional
        Per camera, a Gaussian prior on free intrinsics around their initial values:
        residual ``(value - initial) / sigma`` (no robust loss), so that a camera's
        intrinsics stay within what its own views support.
    ftol : float
        Relative cost change at which the solver stops.
    loss : {'linear', 'soft_l1', 'huber', 'cauchy'}
        Robust loss (``scipy.optimize.least_squares``' definitions), scale ``f_scale_px``.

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
    free = _free_sets(n, free_intrinsics, refine, fix_k3, zero_tangent, fix_aspect)
    if priors is not None and len(priors) != n:
        raise ValueError(f"priors must have one entry per camera ({n}), got {len(priors)}")
    keep = np.isin(obs.frame, list(boards)) & np.all(np.isfinite(cameras[obs.camera].reshape(len(obs.camera), -1)), axis=1)
    cam_o, fr_o, P_o, uv_o = obs.camera[keep], obs.frame[keep], obs.points[keep], obs.uv[keep]
    frames = np.array(sorted(set(boards) & set(fr_o.tolist())), dtype=np.int64)  # boards nobody sees drop out
    fidx = np.searchsorted(frames, fr_o)
    pose_cams = [c for c in range(n) if c != reference]
    intr_cams = [c for c in range(n) if free[c]]
    col = 0
    pose_col = {}
    for c in pose_cams:
        pose_col[c] = col
        col += 6
    intr_col = {}
    for c in intr_cams:
        intr_col[c] = col
        col += len(free[c])
    board_col0 = col
    n_par = col + 6 * len(frames)

    def intr_full(c: int) -> np.ndarray:
        K, d = np.asarray(Ks[c]), np.asarray(dists[c]).ravel()
        return np.array([K[0, 0], K[1, 1], K[0, 2], K[1, 2], *d[:5]])

    x0 = np.zeros(n_par)
    for c in pose_cams:
        x0[pose_col[c] : pose_col[c] + 3] = cv2.Rodrigues(cameras[c][:3, :3])[0].ravel()
        x0[pose_col[c] + 3 : pose_col[c] + 6] = cameras[c][:3, 3]
    for c in intr_cams:
        x0[intr_col[c] : intr_col[c] + len(free[c])] = intr_full(c)[[_INTR.index(k) for k in free[c]]]
    for i, f in enumerate(frames):
        x0[board_col0 + 6 * i : board_col0 + 6 * i + 3] = cv2.Rodrigues(boards[int(f)][:3, :3])[0].ravel()
        x0[board_col0 + 6 * i + 3 : board_col0 + 6 * i + 6] = boards[int(f)][:3, 3]
    by_cam = [np.flatnonzero(cam_o == c) for c in range(n)]
    # Prior rows: (column, initial value, sigma).
    prior_rows: list[tuple[int, float, float]] = []
    for c in intr_cams:
        pc = priors[c] if priors is not None else None
        for j, name in enumerate(free[c]):
            if pc and name in pc and np.isfinite(pc[name]) and pc[name] > 0:
                prior_rows.append((intr_col[c] + j, float(x0[intr_col[c] + j]), float(pc[name])))
    p_cols = np.array([r[0] for r in prior_rows], dtype=np.int64)
    p_mean = np.array([r[1] for r in prior_rows])
    p_sig = np.array([r[2] for r in prior_rows])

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
                vals = dict(zip(free[c], x[intr_col[c] : intr_col[c] + len(free[c])]))
                fx = vals.get("fx", K[0, 0])
                fy = vals["fy"] if "fy" in vals else fx * K[1, 1] / K[0, 0]
                K = np.array([[fx, K[0, 1], vals.get("cx", K[0, 2])], [0.0, fy, vals.get("cy", K[1, 2])], [0.0, 0.0, 1.0]])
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
        return np.concatenate([(project(x) - uv_o).ravel(), (x[p_cols] - p_mean) / p_sig])

    k = len(cam_o)
    r2 = np.stack([2 * np.arange(k), 2 * np.arange(k) + 1], axis=1)
    jcol = {"fx": 6, "fy": 7, "cx": 8, "cy": 9, "k1": 10, "k2": 11, "p1": 12, "p2": 13, "k3": 14}
    n_prior = len(prior_rows)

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
                vals_i = []
                for name in free[c]:
                    v = J[:, :, jcol[name]]
                    if name == "fx" and "fy" not in free[c]:
                        v = v + (Kc[c][1, 1] / Kc[c][0, 0]) * J[:, :, 7]
                    vals_i.append(v)
                put(idx, np.stack(vals_i, axis=2), intr_col[c] + np.arange(len(free[c])))
            dpdX = J[:, :, 3:6] @ Rc[c]
            bcols = board_col0 + 6 * fidx[idx][:, None] + np.arange(6)[None]
            put(idx, np.concatenate([np.einsum("nij,njk->nik", dpdX, dXdr[idx]), dpdX], axis=2), bcols)
        R_.append(2 * k + np.arange(n_prior))
        C_.append(p_cols)
        V_.append(1.0 / p_sig)
        return csr_matrix((np.concatenate(V_), (np.concatenate(R_), np.concatenate(C_))), shape=(2 * k + n_prior, n_par))

    if k == 0 or n_par == 0:
        raise ValueError("bundle_adjust needs observations of boards with an initial pose")
    sol = _sparse_lm(fun, jac, x0, loss=loss, f_scale=f_scale_px, ftol=ftol, max_iter=max_nfev, n_linear=n_prior)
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
    res = sol.fun[: 2 * k].reshape(-1, 2)
    full = np.full((len(obs.camera), 2), np.nan)
    full[keep] = res
    d2 = np.sum(res**2, axis=1)
    cam_rms = np.array([np.sqrt(d2[by_cam[c]].mean()) if len(by_cam[c]) else np.nan for c in range(n)])
    return BundleResult(
        cameras=cams, Ks=np.array(Kc), dists=np.array(dc), boards=out_boards, residuals=full,
        rms_px=float(np.sqrt(d2.mean())), camera_rms_px=cam_rms, n_iterations=int(sol.nfev),
    )

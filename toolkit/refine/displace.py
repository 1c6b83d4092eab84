"""The search for seed-vertex displacements along the normal (Sect. 7.2, Eq. 3).

The energy being minimized, Eq. 3 with its terms, is :class:`toolkit.refine.seed_energy.SeedEnergy`;
its options (one object for the whole refinement) are
:class:`toolkit.refine.options.RefineOptions`.

Minimization, per seed and within ``[-max_displacement_m, +max_displacement_m]``
(default +-15 mm, the scale of the dynamic detail the paper recovers; a wider range
mostly adds false colour matches): first a scan of ``n_scan`` evenly spaced
displacements (default 15, a 2 mm step; E_I as a function of
``r`` on a textured surface has many local minima, which a local method alone would
fall into), then nlopt's ``LD_LBFGS`` (the paper uses L-BFGS-B) with a central-difference
derivative inside one scan step around the best scan value. The energies of different
seeds are independent, so all seeds are polished in one bounded L-BFGS problem on the
sum of their energies; a seed keeps its polished value only where that lowers its own
energy.

The names this module held before the energy, the rim cameras and the signed
distance got their own modules (``DisplacementWeights``, ``EnergyTerms``,
``SeedEnergy``, ``RimCameras``, ``rim_cameras``, ``signed_distance``) are still
importable from here.
"""

from __future__ import annotations

import inspect
from typing import Any, NamedTuple

import numpy as np

from ..fit.optimize import InterruptGuard
from ..silhouette import signed_distance
from .options import DisplacementWeights, RefineOptions
from .rim import RimCameras, rim_cameras
from .seed_energy import EnergyTerms, SeedEnergy

__all__ = ["SeedDisplacements", "minimize_seed_energy", "seed_displacements"]

# the former contents of this module, importable from here as before
_MOVED = (DisplacementWeights, EnergyTerms, RimCameras, SeedEnergy, rim_cameras, signed_distance)


class SeedDisplacements(NamedTuple):
    """Result of :func:`seed_displacements`.

    Attributes
    ----------
    r : (s,) float64
        Displacement of each seed along its normal [m] (positive outwards).
    energy : (s,) float64
        E (Eq. 3) at ``r``.
    energy_zero : (s,) float64
        E at ``r = 0``.
    terms : EnergyTerms
        The terms at ``r``.
    n_evaluations : int
        Batched evaluations of the energy (each covers every seed).
    n_rim_cameras : (s,) int64
        Number of rim cameras of each seed (:attr:`SeedEnergy.rim_cameras`); a seed
        with at least one has its displacement measured against the silhouette
        outline, not by colour alone.
    """

    r: np.ndarray
    energy: np.ndarray
    energy_zero: np.ndarray
    terms: EnergyTerms
    n_evaluations: int
    n_rim_cameras: np.ndarray


def minimize_seed_energy(energy: SeedEnergy) -> SeedDisplacements:
    """The displacement along the normal of each seed vertex minimizing Eq. 3.

    Parameters
    ----------
    energy : SeedEnergy
        The energy of the seeds; the search reads its options
        (:attr:`SeedEnergy.options`): ``n_scan`` (the coarse scan over ``[-max, +max]``),
        ``polish`` (refine the scan's best value with nlopt ``LD_LBFGS`` within one scan
        step) and ``max_polish_evaluations`` (each evaluation covers every seed and is
        one batched energy evaluation of 3 displacements per seed, for the central
        difference). It cuts new sampling windows (:meth:`SeedEnergy.use_windows`).

    Returns
    -------
    SeedDisplacements
    """
    if not isinstance(energy, SeedEnergy):
        raise TypeError(f"energy must be a SeedEnergy, got {type(energy).__name__}")
    E = energy
    opt = E.options
    s = len(E.seeds)
    if s == 0:
        z = np.zeros(0)
        zi = np.zeros(0, dtype=np.int64)
        return SeedDisplacements(z, z, z, EnergyTerms(z, z, z, z, zi, zi, z), 0, zi)
    rmax = E.max_displacement_m
    grid = np.linspace(-rmax, rmax, opt.n_scan)
    zero = E.evaluate(np.zeros(s)).total
    scan = E.evaluate(np.tile(grid, s), which=np.repeat(np.arange(s), opt.n_scan)).total.reshape(s, opt.n_scan)
    best = np.argmin(scan, axis=1)
    r = grid[best]
    e = scan[np.arange(s), best]
    take_zero = zero <= e  # r = 0 is always a candidate
    r[take_zero], e[take_zero] = 0.0, zero[take_zero]
    if opt.polish:
        r, e = _polish(E, r, e, step=float(grid[1] - grid[0]), max_evaluations=opt.max_polish_evaluations)
    terms = E.evaluate(r)
    return SeedDisplacements(r=r, energy=terms.total, energy_zero=zero, terms=terms, n_evaluations=E.n_evaluations,
                             n_rim_cameras=E.rim_cameras.sum(axis=0).astype(np.int64))


def seed_displacements(*args: Any, **kwargs: Any) -> SeedDisplacements:
    """:func:`minimize_seed_energy` of ``SeedEnergy(*args, **kwargs)``.

    Parameters
    ----------
    *args, **kwargs
        As :class:`toolkit.refine.seed_energy.SeedEnergy`: ``V, F, seeds, images,
        cameras, fields`` and the keywords ``normals``, ``occlusion``, ``model_fields``,
        ``options`` and fields of :class:`RefineOptions` (the search's ``n_scan``,
        ``polish`` and ``max_polish_evaluations`` among them).

    Returns
    -------
    SeedDisplacements
    """
    return minimize_seed_energy(SeedEnergy(*args, **kwargs))


# the parameters are SeedEnergy's (for help() and inspect.signature)
seed_displacements.__signature__ = inspect.signature(SeedEnergy).replace(  # type: ignore[attr-defined]
    return_annotation="SeedDisplacements")


def _polish(E: SeedEnergy, r0: np.ndarray, e0: np.ndarray, *, step: float, max_evaluations: int) -> tuple[np.ndarray, np.ndarray]:
    """Bounded L-BFGS (nlopt) on the sum of the seeds' energies around the scan's best values."""
    import nlopt

    s = len(r0)
    rmax = E.max_displacement_m
    lo = np.maximum(r0 - step, -rmax)
    hi = np.minimum(r0 + step, rmax)
    E.use_windows((lo + hi) / 2, max(float((hi - lo).max()) / 2, 1e-6))
    h = step * 1e-2
    best: dict[str, Any] = {"x": r0.copy(), "f": float(e0.sum())}

    def objective(x: np.ndarray, grad: np.ndarray) -> float:
        x = np.clip(x, lo, hi)
        if grad.size:
            xp, xm = np.minimum(x + h, hi), np.maximum(x - h, lo)
            allv = E.evaluate(np.concatenate([x, xp, xm]), which=np.tile(np.arange(s), 3)).total
            dx = xp - xm
            grad[:] = (allv[s : 2 * s] - allv[2 * s :]) / np.where(dx > 0, dx, 1.0)
            f = float(allv[:s].sum())
        else:
            f = float(E.evaluate(x).total.sum())
        if f < best["f"]:
            best["x"], best["f"] = x.copy(), f
        return f

    opt = nlopt.opt(nlopt.LD_LBFGS, s)
    guard = InterruptGuard()  # LD_LBFGS swallows a Ctrl-C raised in the objective
    opt.set_lower_bounds(lo)
    opt.set_upper_bounds(hi)
    opt.set_min_objective(guard.objective(objective))
    opt.set_maxeval(max_evaluations)
    opt.set_xtol_abs(1e-4 * step)
    try:
        opt.optimize(r0.copy())
    except (nlopt.RoundoffLimited, nlopt.ForcedStop, nlopt.exception, RuntimeError, ValueError):
        pass  # a non-smooth energy can stop the line search; keep the best point seen
    guard.check()
    x = best["x"]
    ex = E.evaluate(x).total
    better = ex < e0
    return np.where(better, x, r0), np.where(better, ex, e0)

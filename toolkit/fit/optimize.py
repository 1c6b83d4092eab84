"""Bounded minimization through nlopt for the silhouette fits of Sect. 6.

The paper minimizes its silhouette-XOR energy with L-BFGS-B (and compares Powell's
method). Here the same two families come from nlopt: a quasi-Newton method
(``nlopt.LD_LBFGS``) fed with central-difference gradients, and derivative-free local
methods (``LN_BOBYQA``, ``LN_SBPLX``, ``LN_NELDERMEAD``). The XOR count is piecewise
constant in the parameters, so the finite-difference ``step`` must be about one
pixel's worth of motion (see :mod:`toolkit.fit.energy` for the smoothed energy used
with the gradient method); the derivative-free methods get the same ``step`` as their
initial trust-region radius.

:func:`minimize` is the project's one nlopt wrapper; with ``n_restarts`` it adds
restarts against local minima: it perturbs the best point found so far and keeps a
restart only if it lowers the energy.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any, NamedTuple

import nlopt
import numpy as np

from ..checks import check_array, check_choice, check_int, check_rng

__all__ = ["METHODS", "OptimizeResult", "central_gradient", "minimize", "InterruptGuard"]

#: Method names accepted by :func:`minimize`, and the nlopt algorithm behind each.
METHODS = {
    "lbfgs": nlopt.LD_LBFGS,
    "bobyqa": nlopt.LN_BOBYQA,
    "sbplx": nlopt.LN_SBPLX,
    "neldermead": nlopt.LN_NELDERMEAD,
}


class InterruptGuard:
    """Carry a Ctrl-C out of an nlopt run.

    A ``KeyboardInterrupt`` raised inside an objective does not always leave nlopt as
    raised: its gradient-based LD_LBFGS turns it into an ``nlopt`` runtime error, returns
    normally, or leaves Python's error indicator set (a ``SystemError`` later), so a run
    could go on after Ctrl-C or end in a traceback. ``guard.objective(f)`` wraps an nlopt
    objective ``f(x, grad)``: on Ctrl-C it ends the run the way nlopt provides for, by
    raising ``nlopt.ForcedStop`` (now and on every later call); after ``opt.optimize``
    (and whatever it raised), ``guard.check()`` raises the ``KeyboardInterrupt``.

    The guard holds no reference to the ``nlopt.opt`` (the optimizer holds the wrapped
    objective: a reference back would make a cycle through the optimizer that Python's
    collector cannot see, and every run would keep its objective's data alive).
    """

    def __init__(self) -> None:
        self.interrupted = False

    def objective(self, f: Callable[[np.ndarray, np.ndarray], float]) -> Callable[[np.ndarray, np.ndarray], float]:
        def run(x: np.ndarray, grad: np.ndarray) -> float:
            try:
                if not self.interrupted:
                    return f(x, grad)
            except KeyboardInterrupt:
                self.interrupted = True
            raise nlopt.ForcedStop

        return run

    def check(self) -> None:
        """Raise ``KeyboardInterrupt`` if the run was interrupted."""
        if self.interrupted:
            raise KeyboardInterrupt


class OptimizeResult(NamedTuple):
    """The outcome of a minimization.

    Attributes
    ----------
    x : (n,) float64
        The best point evaluated (within the bounds).
    fun : float
        The objective at ``x``.
    n_evals : int
        Number of objective evaluations, finite-difference ones included.
    status : str
        nlopt's stop reason, or the exception name it raised (the best point is kept).
    """

    x: np.ndarray
    fun: float
    n_evals: int
    status: str


def central_gradient(fun: Callable[[np.ndarray], float], x: Any, step: Any, *, lower: Any = None, upper: Any = None) -> np.ndarray:
    """Central-difference gradient of ``fun`` at ``x``, one-sided at an active bound.

    Parameters
    ----------
    fun : callable ``(n,) -> float``
    x : (n,) float
    step : (n,) float or float
        Difference step per coordinate (> 0), in the parameter's unit.
    lower, upper : (n,) float, optional
        Bounds; a step that would leave them is taken on the other side only.

    Returns
    -------
    (n,) float64
    """
    x = check_array(x, name="x", shape=(None,))
    n = len(x)
    h = np.broadcast_to(check_array(step, name="step"), (n,)).astype(float)
    if np.any(h <= 0):
        raise ValueError(f"step must be > 0, got min {h.min()}")
    lo = np.full(n, -np.inf) if lower is None else check_array(lower, name="lower", shape=(n,))
    hi = np.full(n, np.inf) if upper is None else check_array(upper, name="upper", shape=(n,))
    f0 = None
    g = np.zeros(n)
    for i in range(n):
        xp, xm = x.copy(), x.copy()
        up_ok, dn_ok = x[i] + h[i] <= hi[i], x[i] - h[i] >= lo[i]
        if up_ok and dn_ok:
            xp[i] += h[i]
            xm[i] -= h[i]
            g[i] = (fun(xp) - fun(xm)) / (2 * h[i])
        else:
            if f0 is None:
                f0 = fun(x)
            if up_ok:
                xp[i] += h[i]
                g[i] = (fun(xp) - f0) / h[i]
            elif dn_ok:
                xm[i] -= h[i]
                g[i] = (f0 - fun(xm)) / h[i]
    return g


def minimize(
    fun: Callable[[np.ndarray], float],
    x0: Any,
    *,
    lower: Any,
    upper: Any,
    step: Any,
    method: str = "bobyqa",
    max_evals: int = 200,
    stop_value: float | None = None,
    n_restarts: int = 0,
    perturbation: Any = None,
    rng: np.random.Generator | int | None = None,
) -> OptimizeResult:
    """Minimize ``fun`` over the box ``[lower, upper]`` from ``x0``, with optional restarts.

    The one nlopt wrapper of the project: a local search, then ``n_restarts`` more
    from random perturbations of the best point so far (each kept only if it lowers
    the objective).

    Parameters
    ----------
    fun : callable ``(n,) float -> float``
        The objective. It is never called outside the bounds.
    x0 : (n,) float
        Start; clipped into the bounds.
    lower, upper : (n,) float
        Box bounds (``lower <= upper``).
    step : (n,) float or float
        Per-coordinate scale (> 0): central-difference step for ``'lbfgs'``, initial
        step for the derivative-free methods. Match it to one pixel of image motion.
        The parameter tolerance is ``step / 8``.
    method : {'lbfgs', 'bobyqa', 'sbplx', 'neldermead'}
    max_evals : int
        Budget of objective evaluations per local search (finite differences count).
    stop_value : float, optional
        Stop as soon as the objective reaches this value (e.g. 0 XOR pixels); no
        restart runs once it is reached.
    n_restarts : int
        Extra local searches (each with ``max_evals``), from the best point so far
        displaced uniformly within ``+-perturbation``.
    perturbation : (n,) float or float, optional
        Restart displacement; default ``8 * step``.
    rng : Generator, int or None
        Source of the restart displacements (unused without restarts).

    Returns
    -------
    OptimizeResult
        The best over all runs; ``n_evals`` sums all runs.
    """
    n_restarts = check_int(n_restarts, name="n_restarts", minimum=0)
    gen = check_rng(rng) if n_restarts else None
    res = _local_search(fun, x0, lower=lower, upper=upper, step=step, method=method, max_evals=max_evals,
                        stop_value=stop_value)
    if gen is None:  # no restarts
        return res
    n = len(res.x)
    pert = np.broadcast_to(
        8 * np.broadcast_to(np.asarray(step, float), (n,)) if perturbation is None else check_array(perturbation, name="perturbation"),
        (n,),
    )
    lo = np.asarray(lower, float)
    hi = np.asarray(upper, float)
    total = res.n_evals
    for _ in range(n_restarts):
        if stop_value is not None and res.fun <= stop_value:
            break
        start = np.clip(res.x + gen.uniform(-1, 1, n) * pert, lo, hi)
        r = _local_search(fun, start, lower=lo, upper=hi, step=step, method=method, max_evals=max_evals,
                          stop_value=stop_value)
        total += r.n_evals
        if r.fun < res.fun:
            res = r
    return res._replace(n_evals=total)


def _local_search(
    fun: Callable[[np.ndarray], float],
    x0: Any,
    *,
    lower: Any,
    upper: Any,
    step: Any,
    method: str,
    max_evals: int,
    stop_value: float | None,
) -> OptimizeResult:
    """One nlopt run of :func:`minimize` (arguments checked here)."""
    method = check_choice(method, tuple(METHODS), name="method")
    x0 = check_array(x0, name="x0", shape=(None,))
    n = len(x0)
    if n == 0:
        raise ValueError("x0 must not be empty")
    lo = check_array(lower, name="lower", shape=(n,))
    hi = check_array(upper, name="upper", shape=(n,))
    if np.any(lo > hi):
        raise ValueError("lower must be <= upper in every coordinate")
    h = np.broadcast_to(check_array(step, name="step"), (n,)).astype(float).copy()
    if np.any(h <= 0):
        raise ValueError(f"step must be > 0 in every coordinate, got min {h.min()}")
    max_evals = check_int(max_evals, name="max_evals", minimum=1)
    tol = h / 8
    x0 = np.clip(x0, lo, hi)

    best = {"x": x0.copy(), "f": np.inf}
    count = [0]
    failure: list[BaseException] = []

    class _Budget(Exception):
        pass

    def f_counted(x: np.ndarray) -> float:
        if count[0] >= max_evals:
            raise _Budget
        count[0] += 1
        try:
            v = float(fun(np.clip(x, lo, hi)))
        except Exception as exc:  # noqa: BLE001 - handed back to the caller after nlopt unwinds
            failure.append(exc)
            raise _Budget from None
        if v < best["f"]:
            best["f"], best["x"] = v, np.clip(x, lo, hi).copy()
        if stop_value is not None and v <= stop_value:
            raise _Budget
        return v

    if method == "lbfgs":

        def objective(x: np.ndarray, grad: np.ndarray) -> float:
            v = f_counted(x)
            if grad.size:
                grad[:] = central_gradient(f_counted, x, h, lower=lo, upper=hi)
            return v

    else:

        def objective(x: np.ndarray, grad: np.ndarray) -> float:
            return f_counted(x)

    opt = nlopt.opt(METHODS[method], n)
    guard = InterruptGuard()
    opt.set_min_objective(guard.objective(objective))
    # nlopt treats lower == upper as a fixed coordinate for the bounded methods.
    opt.set_lower_bounds(lo)
    opt.set_upper_bounds(hi)
    opt.set_maxeval(max_evals + 1)
    opt.set_xtol_abs(tol)
    if method != "lbfgs":
        span = np.maximum(hi - lo, 1e-12)
        opt.set_initial_step(np.minimum(h, span / 2))
    status = "ok"
    try:
        opt.optimize(x0)
        status = {1: "success", 2: "stopval", 3: "ftol", 4: "xtol", 5: "maxeval", 6: "maxtime"}.get(opt.last_optimize_result(), "ok")
    except _Budget:
        status = "budget"
    except Exception as exc:  # noqa: BLE001 - nlopt's own failures; errors of fun re-raised below
        # Piecewise-constant energies regularly end the line search in round-off or an
        # nlopt "failure"; the best point evaluated is still the answer.
        status = type(exc).__name__
    guard.check()
    if failure:
        raise failure[0]
    if not np.isfinite(best["f"]):
        best["f"] = float(fun(x0))
        count[0] += 1
    return OptimizeResult(x=best["x"], fun=float(best["f"]), n_evals=count[0], status=status)

"""Tests of toolkit.fit.optimize: the nlopt wrapper with numerical gradients and restarts."""

import numpy as np
import pytest

from toolkit.fit.optimize import (
    METHODS,
    central_gradient,
    minimize,
)

TARGET = np.array([0.3, -0.2, 0.1])


def quadratic(x):
    return float(np.sum((x - TARGET[: len(x)]) ** 2))


def test_central_gradient_exact_on_a_quadratic():
    # d/dx (x - a)^2 = 2 (x - a); central differences are exact on quadratics.
    g = central_gradient(quadratic, np.zeros(3), 0.1)
    np.testing.assert_allclose(g, -2 * TARGET, atol=1e-12)


def test_central_gradient_one_sided_at_a_bound():
    # At x = 1 with upper bound 1 the step goes down only: (f(1) - f(0.9)) / 0.1 of x^2 = 1.9.
    g = central_gradient(lambda x: float(x[0] ** 2), [1.0], 0.1, lower=[-1.0], upper=[1.0])
    assert g[0] == pytest.approx(1.9)


def test_central_gradient_rejects_a_bad_step():
    with pytest.raises(ValueError, match="step must be > 0"):
        central_gradient(quadratic, np.zeros(3), 0.0)


@pytest.mark.parametrize("method", sorted(METHODS))
@pytest.mark.parametrize("n", [1, 3])
def test_minimize_finds_the_minimum_of_a_quadratic(method, n):
    r = minimize(quadratic, np.zeros(n), lower=-np.ones(n), upper=np.ones(n), step=0.01, method=method, max_evals=400)
    np.testing.assert_allclose(r.x, TARGET[:n], atol=2e-3)
    assert r.fun == pytest.approx(quadratic(r.x))
    assert 0 < r.n_evals <= 400


def test_minimize_respects_bounds_and_never_evaluates_outside():
    seen = []

    def f(x):
        seen.append(x.copy())
        return float(np.sum((x - 5.0) ** 2))

    r = minimize(f, np.zeros(2), lower=[-1, -1], upper=[1, 0.5], step=0.05, method="lbfgs", max_evals=200)
    np.testing.assert_allclose(r.x, [1.0, 0.5], atol=1e-6)
    S = np.array(seen)
    assert np.all(S >= [-1, -1]) and np.all(S <= [1, 0.5])


def test_minimize_keeps_the_budget():
    r = minimize(quadratic, np.zeros(3), lower=-np.ones(3), upper=np.ones(3), step=1e-4, method="neldermead", max_evals=7)
    assert r.n_evals <= 7
    assert r.fun <= quadratic(np.zeros(3))


def test_minimize_stops_at_stop_value():
    r = minimize(quadratic, np.zeros(3), lower=-np.ones(3), upper=np.ones(3), step=0.01, method="bobyqa", max_evals=500, stop_value=0.01)
    assert r.fun <= 0.01 and r.status == "budget"


def test_piecewise_constant_energy_with_pixel_step():
    # A staircase (like an XOR count) with 0.1-wide steps: a step of one "pixel" lets BOBYQA descend.
    f = lambda x: float(np.floor(np.abs(x[0] - 0.43) / 0.1) + np.floor(np.abs(x[1] + 0.2) / 0.1))
    r = minimize(f, np.zeros(2), lower=[-1, -1], upper=[1, 1], step=0.1, method="bobyqa", max_evals=200)
    assert r.fun == 0.0


def test_restarts_escape_a_local_minimum():
    # Two wells: a shallow one at 0 (value 1) and the global one at 2 (value 0).
    f = lambda x: float(min((x[0]) ** 2 + 1.0, 4 * (x[0] - 2.0) ** 2))
    single = minimize(f, [0.0], lower=[-3], upper=[3], step=0.01, method="bobyqa", max_evals=100)
    assert single.fun == pytest.approx(1.0, abs=1e-3)
    r = minimize(f, [0.0], lower=[-3], upper=[3], step=0.01, method="bobyqa", max_evals=100,
                 n_restarts=20, perturbation=3.0, rng=0)
    assert r.fun < 1e-4
    assert r.n_evals > single.n_evals


def test_restarts_are_reproducible_with_a_seed():
    f = lambda x: float(np.sin(5 * x[0]) + 0.1 * x[0] ** 2)
    a = minimize(f, [0.0], lower=[-3], upper=[3], step=0.05, n_restarts=3, rng=1)
    b = minimize(f, [0.0], lower=[-3], upper=[3], step=0.05, n_restarts=3, rng=1)
    assert a.x == pytest.approx(b.x) and a.n_evals == b.n_evals


@pytest.mark.parametrize(
    "kwargs, err, match",
    [
        (dict(method="powell"), ValueError, "method must be one of"),
        (dict(lower=[1, 1, 1], upper=[0, 0, 0]), ValueError, "lower must be <= upper"),
        (dict(step=[0.1, 0.0, 0.1]), ValueError, "step must be > 0"),
        (dict(max_evals=0), ValueError, "max_evals must be >= 1"),
        (dict(lower=[0, 0]), ValueError, r"lower must have shape \(3,\)"),
    ],
)
def test_minimize_bad_input(kwargs, err, match):
    base = dict(lower=-np.ones(3), upper=np.ones(3), step=0.1)
    base.update(kwargs)
    with pytest.raises(err, match=match):
        minimize(quadratic, np.zeros(3), **base)


def test_minimize_rejects_empty_x0():
    with pytest.raises(ValueError, match="x0 must not be empty"):
        minimize(quadratic, [], lower=[], upper=[], step=0.1)


def test_errors_of_the_objective_propagate():
    def bad(x):
        raise RuntimeError("boom in the energy")

    for method in ("bobyqa", "lbfgs"):
        with pytest.raises(RuntimeError, match="boom in the energy"):
            minimize(bad, np.zeros(2), lower=-np.ones(2), upper=np.ones(2), step=0.1, method=method)


def test_ctrl_c_inside_the_gradient_method_is_a_keyboard_interrupt():
    # nlopt's LD_LBFGS turned a Ctrl-C landing in the objective into a SystemError (or lost it):
    # seen in 3 of 6 such runs in a row before InterruptGuard
    import os
    import signal
    import threading
    import time

    def fun(x):
        s = 0.0
        for _ in range(2000):  # Python and NumPy work: the signal lands anywhere in it
            s += float(np.sum((x - 0.3) ** 2))
        return s / 2000 + 1e-3 * float(np.sin(50 * x).sum())

    # Python's own Ctrl-C handler, whatever the runner installed (an xdist worker or a shell's
    # background job may ignore SIGINT)
    previous = signal.signal(signal.SIGINT, signal.default_int_handler)
    try:
        for trial in range(6):
            threading.Timer(0.05 + 0.03 * trial, lambda: os.kill(os.getpid(), signal.SIGINT)).start()
            with pytest.raises(KeyboardInterrupt):
                minimize(fun, np.zeros(6), lower=-np.ones(6), upper=np.ones(6), step=0.1, method="lbfgs",
                         max_evals=100000)
                time.sleep(5)  # had the run ended first, the signal lands here
    finally:
        signal.signal(signal.SIGINT, previous)


@pytest.mark.parametrize("method", ["lbfgs", "bobyqa"])
def test_a_finished_run_keeps_nothing_of_its_objective_alive(method):
    # a reference from the Ctrl-C guard back to the nlopt optimizer made a cycle the collector
    # cannot see through nlopt: every run kept its objective's data (the demo grew to 4.5 GB)
    import gc
    import weakref

    class Data:
        pass

    data = Data()
    alive = weakref.ref(data)

    def fun(x, data=data):
        return float(np.sum((x - 0.3) ** 2))

    minimize(fun, np.zeros(3), lower=-np.ones(3), upper=np.ones(3), step=0.1, method=method, max_evals=30)
    del fun, data
    gc.collect()
    assert alive() is None

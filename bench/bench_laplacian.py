"""Benchmark: Laplacian builds on a ~100k-vertex mesh and Laplace interpolation of a 10k-vertex region.

Prints medians over repeats [s]. Run: ``.venv/bin/python bench/bench_laplacian.py``.
"""

from __future__ import annotations

import time

import numpy as np

from toolkit.laplacian import LaplaceInterpolator, cotangent_laplacian, umbrella_laplacian
from toolkit.mesh import icosphere


def median_time(fn, repeats):
    ts = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        out = fn()
        ts.append(time.perf_counter() - t0)
    return float(np.median(ts)), out


def main(repeats: int = 5) -> None:
    V, F = icosphere(7)  # 163,842 vertices
    # a ~100k-vertex mesh: the sphere's cap above z = -0.22 re-indexed
    keep = V[:, 2] > -0.22
    fk = keep[F].all(axis=1)
    new = -np.ones(len(V), np.int64)
    new[keep] = np.arange(keep.sum())
    V100, F100 = V[keep], new[F[fk]]
    print(f"mesh: {len(V100)} vertices, {len(F100)} triangles")
    t, _ = median_time(lambda: umbrella_laplacian(F100, len(V100)), repeats)
    print(f"umbrella_laplacian build: median {t:.3f} s")
    t, _ = median_time(lambda: cotangent_laplacian(V100, F100), repeats)
    print(f"cotangent_laplacian build: median {t:.3f} s")

    Vs, Fs = icosphere(6)  # 40,962 vertices; a cap of ~10k vertices is the region
    z = np.sort(Vs[:, 2])[::-1]
    region = Vs[:, 2] >= z[9999]
    rng = np.random.default_rng(0)
    seeds = rng.choice(np.flatnonzero(region), size=1000, replace=False)
    r = 0.01 * Vs[np.sort(seeds)]
    for kind in ("umbrella", "cotangent"):
        for hard in (False, True):
            t_fac, solver = median_time(lambda: LaplaceInterpolator(Vs, Fs, region, seeds, laplacian=kind, hard=hard), repeats)
            t_sol, _ = median_time(lambda: solver.solve(r), repeats)
            label = "hard (igl.min_quad_with_fixed)" if hard else "soft (splu)"
            print(
                f"Laplace interpolation, {int(region.sum())}-vertex region, 1000 seeds, {kind}, {label}: "
                f"factor median {t_fac:.3f} s, solve (3 coordinates) median {t_sol * 1e3:.1f} ms"
            )


if __name__ == "__main__":
    main()

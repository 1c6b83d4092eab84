"""Benchmark: 8-view silhouette rendering plus XOR energy, and per-vertex visibility.

Run:  .venv/bin/python bench/bench_render.py [--repeats 7] [--seconds 1.0]

A body-sized ellipsoid (0.5 x 0.3 x 1.75 m, icosphere of 20480 triangles) seen by a
ring of 8 cameras at 3.5 m, filling about 80 % of the image height. One evaluation =
render the 8 silhouettes + XOR each against a fixed target (Sect. 6's E_F), as the
fitting does per energy evaluation. Prints the median over repeats of evaluations per
second, for the ray-cast path (SilhouetteRenderer.render, full and with band_px),
the raster path (SilhouetteRenderer.rasterize, with and without back-face culling),
at 256x256 and 1004x1004; then vertex visibility.
Goals (issue 2, on 2 cores): >= 100 evaluations/s at 256x256, >= 10/s at 1004x1004.
"""

from __future__ import annotations

import argparse
import math
import os
import statistics
import time

import numpy as np

from toolkit.camera import look_at
from toolkit.mesh import icosphere, per_vertex_normals
from toolkit.render import SilhouetteRenderer, rasterize_silhouette, vertex_visibility
from toolkit.silhouette import xor_energy


def body_like_mesh() -> tuple[np.ndarray, np.ndarray]:
    V, F = icosphere(5, 1.0)
    return V * [0.25, 0.15, 0.875] + [0.0, 0.0, 0.9], F


def ring(size: int, n: int = 8):
    return [
        look_at(
            f"c{k}",
            [3.5 * math.cos(a), 3.5 * math.sin(a), 1.2],
            [0.0, 0.0, 0.9],
            size=(size, size),
            focal_px=1.6 * size,
            dist=(-0.12, 0.03, 0.0005, -0.0005, 0.0),
        )
        for k, a in enumerate(np.linspace(0, 2 * math.pi, n, endpoint=False))
    ]


def rate(fn, *, seconds: float, repeats: int) -> tuple[float, list[float], float]:
    """Median evaluations per second over ``repeats`` runs of about ``seconds`` each.

    Returns the median wall-clock rate, the rates of the runs, and the median rate per
    CPU-second of this process (all its threads): on a machine shared with other
    work, the latter is what the code does with the CPU it actually gets.
    """
    fn()  # warm-up (numba compile, caches)
    rates, cpu_rates = [], []
    for _ in range(repeats):
        n, t0, c0 = 0, time.perf_counter(), time.process_time()
        while True:
            fn()
            n += 1
            dt = time.perf_counter() - t0
            if dt >= seconds:
                break
        rates.append(n / dt)
        cpu_rates.append(n / max(time.process_time() - c0, 1e-9))
    return statistics.median(rates), rates, statistics.median(cpu_rates)


def show(label: str, result: tuple[float, list[float], float]) -> None:
    med, runs, cpu = result
    print(f"  {label:<28s}: {med:7.1f} evaluations/s wall, {cpu:7.1f} per CPU-second  (runs {[round(r, 1) for r in runs]})")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=7)
    ap.add_argument("--seconds", type=float, default=1.0)
    args = ap.parse_args()

    V, F = body_like_mesh()
    V_target = V + [0.03, -0.02, 0.01]
    print(f"mesh: {len(V)} vertices, {len(F)} triangles; 8 cameras; cpu_count={os.cpu_count()}, "
          f"load average {os.getloadavg()[0]:.2f}")
    for size in (256, 1004):
        cams = ring(size)
        t0 = time.perf_counter()
        renderer = SilhouetteRenderer(cams)
        t_setup = time.perf_counter() - t0
        targets = renderer.render(V_target, F)
        cover = np.mean([m.mean() for m in targets])
        ray = renderer.render(V, F)
        ras = renderer.rasterize(V, F)
        iou = np.mean([(a & b).sum() / (a | b).sum() for a, b in zip(ray, ras)])
        print(f"\n{size}x{size}: silhouette covers {100 * cover:.1f}% of the image; "
              f"renderer set-up {1e3 * t_setup:.0f} ms; mean IoU ray vs raster {iou:.5f}")
        show("ray cast + XOR", rate(lambda: xor_energy(renderer.render(V, F), targets), seconds=args.seconds, repeats=args.repeats))
        banded = SilhouetteRenderer(cams, band_px=1.5)
        assert all((a == b).all() for a, b in zip(banded.render(V, F), ray)), "band cast differs from full cast"
        show("ray cast band_px=1.5 + XOR", rate(lambda: xor_energy(banded.render(V, F), targets), seconds=args.seconds, repeats=args.repeats))
        show("raster + XOR", rate(lambda: xor_energy(renderer.rasterize(V, F), targets), seconds=args.seconds, repeats=args.repeats))
        show(
            "raster culled + XOR",
            rate(lambda: xor_energy(renderer.rasterize(V, F, cull_back_faces=True), targets), seconds=args.seconds, repeats=args.repeats),
        )
        show("raster only (no XOR)", rate(lambda: [rasterize_silhouette(V, F, c) for c in cams], seconds=args.seconds, repeats=args.repeats))

    cams = ring(1004)
    N = per_vertex_normals(V, F)
    vis = vertex_visibility(V, F, cams, normals=N)
    med, _, cpu = rate(lambda: vertex_visibility(V, F, cams, normals=N), seconds=args.seconds, repeats=args.repeats)
    print(f"\nvertex visibility, 8 cameras, {len(V)} vertices: {1e3 / med:.1f} ms per call wall (median), "
          f"{1e3 / cpu:.1f} CPU-ms; {vis.sum(axis=0).mean():.2f} cameras per vertex on average")
    print(f"load average at the end {os.getloadavg()[0]:.2f}")


if __name__ == "__main__":
    main()

"""Benchmark: one evaluation (FFD, kinematics, rigid transforms) of the default body model.

Prints medians over repeats [ms], wall-clock and CPU time; the budget (issue 3) is 2 ms
for a full evaluation of the default body. Run: ``.venv/bin/python bench/bench_body.py [repeats]``.
"""

from __future__ import annotations

import sys
import time

import numpy as np

from toolkit.body import PARAM_BOUNDS, BodyModel, BodyShape, forward_kinematics


def median_ms(fn, repeats: int) -> tuple[float, float]:
    """Median wall-clock and CPU time (this process, all threads) of one call [ms].

    On a machine shared with other work the CPU time is what the code costs; the wall
    time is what it costs there and then.
    """
    fn()  # warm-up
    ts, cs = [], []
    for _ in range(repeats):
        t0, c0 = time.perf_counter(), time.process_time()
        fn()
        ts.append(time.perf_counter() - t0)
        cs.append(time.process_time() - c0)
    return 1e3 * float(np.median(ts)), 1e3 * float(np.median(cs))


def ms(t: tuple[float, float]) -> str:
    return f"{t[0]:.3f} ms wall, {t[1]:.3f} CPU-ms"


def main(repeats: int = 300) -> None:
    t0 = time.perf_counter()
    model = BodyModel()
    build_ms = 1e3 * (time.perf_counter() - t0)
    print(f"default body: {model.n_vertices} vertices, {len(model.faces)} triangles; build {build_ms:.1f} ms")
    rng = np.random.default_rng(0)
    pose = rng.uniform(PARAM_BOUNDS[:, 0], PARAM_BOUNDS[:, 1])
    shaped = BodyShape(rng.uniform(0.9, 1.1, 16), rng.uniform(0.8, 1.2, (16, 4, 4)), rng.uniform(-0.01, 0.01, model.n_vertices))
    ident = BodyShape.identity(model)
    print(f"evaluate, identity shape:                      median {ms(median_ms(lambda: model.evaluate(ident, pose), repeats))}")
    full = median_ms(lambda: model.evaluate(shaped, pose), repeats)
    print(f"evaluate, full shape (scales, FFD, displ.):    median {ms(full)}  (budget 2 ms: {'met' if full[0] <= 2 else 'NOT met'})")
    no_disp = shaped._replace(displacements=None)
    print(f"evaluate, scales + FFD:                        median {ms(median_ms(lambda: model.evaluate(no_disp, pose), repeats))}")
    print(f"evaluate, segments=['thigh_r']:                median {ms(median_ms(lambda: model.evaluate(shaped, pose, segments=['thigh_r']), repeats))}")
    print(f"evaluate, segments=pelvis+abdomen+thorax:      median {ms(median_ms(lambda: model.evaluate(shaped, pose, segments=['pelvis', 'abdomen', 'thorax']), repeats))}")
    print(f"forward_kinematics alone:                      median {ms(median_ms(lambda: forward_kinematics(model.skeleton, pose, bone_scales=shaped.bone_scales), repeats))}")
    print(f"joint_positions:                               median {ms(median_ms(lambda: model.joint_positions(shaped, pose), repeats))}")


if __name__ == "__main__":
    main(int(sys.argv[1]) if len(sys.argv) > 1 else 300)

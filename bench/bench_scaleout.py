"""Scale-out: the refinement of a take serially and on 2 Dask workers, side by side, and
the predicted wall time of a 7,500-frame take on 8, 64 and 512 workers.

Usage::

    .venv/bin/python bench/bench_scaleout.py [--session SIM] [--frames 24] [--size 512]

Part 1 simulates a session (or uses ``--session``), takes its true surfaces without the
detail as the silhouette fit (``meshes_stc``), and refines ``--frames`` frames with
:func:`studiocap.scaleout.refine_frames` twice in one run: serially and on a
``LocalCluster`` of 2 worker processes. It prints both wall times, the speed-up and the
largest mesh difference.

Part 2 is a simulation on paper of the scale this machine cannot show: the task graph of
a 7,500-frame take (silhouettes per frame; the shape fit once over K key frames, which
every later task waits for; tracking in chunks of 100 frames, each chunk started from the
keypoints of its first frame and so independent, plus a 10-frame overlap; refinement,
rendering and export per frame), its critical path, and list-scheduled wall times on W
workers, from per-task times measured here (refinement) and the README's figures for
the rest. What stays serial is named.
"""

from __future__ import annotations

import argparse
import heapq
import os
import platform
import shutil
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))


def refine_side_by_side(sim: Path, frames: list[int]) -> float:
    import numpy as np

    from studiocap.scaleout import open_runner, refine_frames

    root = Path(tempfile.mkdtemp(prefix="bench_scaleout_"))
    try:
        outs = {}
        for name in ("serial", "dask"):
            outs[name] = root / name
            shutil.copytree(sim / "truth" / "meshes_nodetail", outs[name] / "meshes_stc")
        t0 = time.perf_counter()
        a = refine_frames(sim / "take", outs["serial"], frames)
        t_serial = time.perf_counter() - t0
        with open_runner(workers=2) as runner:
            t0 = time.perf_counter()
            b = refine_frames(sim / "take", outs["dask"], frames, runner=runner)
            t_dask = time.perf_counter() - t0
        diff = float(np.abs(a.displacement - b.displacement).max())
        print(f"refinement of {len(frames)} frames: serial {t_serial:.1f} s, 2 workers {t_dask:.1f} s "
              f"(cluster start excluded): {t_serial / t_dask:.2f}x; largest displacement difference {diff:.1e} m")
        return t_serial / len(frames)
    finally:
        shutil.rmtree(root, ignore_errors=True)


def list_schedule(durations: list[float], deps: list[list[int]], workers: int) -> float:
    """Makespan of a task graph on ``workers`` identical workers: greedy list scheduling,
    a free worker takes the ready task listed first (tasks are in topological order)."""
    n = len(durations)
    indeg = [len(d) for d in deps]
    children: list[list[int]] = [[] for _ in range(n)]
    for i, ds in enumerate(deps):
        for d in ds:
            children[d].append(i)
    ready = [i for i in range(n) if indeg[i] == 0]
    heapq.heapify(ready)
    events: list[tuple[float, int]] = []
    now, free = 0.0, workers
    while ready or events:
        while ready and free:
            i = heapq.heappop(ready)
            heapq.heappush(events, (now + durations[i], i))
            free -= 1
        now, j = heapq.heappop(events)
        free += 1
        for c in children[j]:
            indeg[c] -= 1
            if indeg[c] == 0:
                heapq.heappush(ready, c)
    return now


def critical_path(durations: list[float], deps: list[list[int]]) -> float:
    finish = [0.0] * len(durations)
    for i in range(len(durations)):  # tasks are listed in a topological order
        finish[i] = durations[i] + max((finish[d] for d in deps[i]), default=0.0)
    return max(finish)


def take_graph(n_frames: int, t: dict[str, float], *, chunk: int = 100, overlap: int = 10) -> tuple[list[float], list[list[int]], list[str]]:
    durations: list[float] = []
    deps: list[list[int]] = []
    names: list[str] = []

    def add(name: str, d: float, dep: list[int]) -> int:
        durations.append(d)
        deps.append(dep)
        names.append(name)
        return len(durations) - 1

    sil = [add("silhouettes", t["silhouettes"], []) for _ in range(n_frames)]
    kp = [add("keypoints", t["keypoints"], []) for _ in range(n_frames)]
    key = sil[: t["key_frames"]]
    shape = add("shape fit (skeleton adaptation + spatio-temporal FFD)", t["shape"], key + kp[:1])
    chunks = []
    for start in range(0, n_frames, chunk):
        stop = min(n_frames, start + chunk + overlap)
        need = sil[start:stop] + [kp[start], shape]
        chunks.append(add("tracking chunk", t["pose"] * (stop - start), need))
    for f in range(n_frames):
        c = chunks[f // chunk]
        r = add("refinement", t["refine"], [c, sil[f]])
        v = add("render", t["render"], [r])
        add("export", t["export"], [v])
    return durations, deps, names


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--session", type=Path, default=None)
    ap.add_argument("--frames", type=int, default=24)
    ap.add_argument("--size", type=int, default=512)
    ap.add_argument("--skip-measure", action="store_true", help="part 2 only, with --refine-s")
    ap.add_argument("--refine-s", type=float, default=1.75, help="refinement per frame when not measured [s]")
    args = ap.parse_args()
    print(f"machine: {platform.machine()}, {os.cpu_count()} cores, Python {platform.python_version()}")

    refine_s = args.refine_s
    if not args.skip_measure:
        sim = args.session
        tmp = None
        if sim is None:
            from studiocap.simulate.session import simulate_session

            tmp = Path(tempfile.mkdtemp(prefix="bench_scaleout_sim_"))
            sim = tmp / "sim"
            simulate_session(sim, n_frames=args.frames, size=(args.size, args.size), init_frames=1,
                             calibration_frames=0, hidden_cameras=0)
        try:
            refine_s = refine_side_by_side(sim, list(range(args.frames)))
        finally:
            if tmp is not None:
                shutil.rmtree(tmp, ignore_errors=True)

    # per-task times [s]: the refinement as measured above, the rest the README's figures at
    # 1004 px on this machine (pose per frame, skeleton adaptation rounds, spatio-temporal FFD,
    # background subtraction) and the keypoint and render budgets
    t = {"silhouettes": 1.6, "keypoints": 8 * 0.065, "shape": 4 * 2.3 + 53.0, "pose": 1.55,
         "refine": refine_s, "render": 0.5, "export": 0.05, "key_frames": 5}
    n = 7500
    durations, deps, names = take_graph(n, t)
    total = sum(durations)
    cp = critical_path(durations, deps)
    print(f"7,500-frame take: {len(durations)} tasks, {total / 3600:.1f} h of work, critical path {cp / 60:.1f} min")
    print("  per-task times [s]: " + ", ".join(f"{k} {v:g}" for k, v in t.items()))
    for w in (8, 64, 512):
        span = list_schedule(durations, deps, w)
        print(f"  {w:4d} workers: predicted wall time {span / 60:7.1f} min (speed-up {total / span:6.1f}x)")
    print("  serial by construction: the shape fit (skeleton adaptation and the spatio-temporal FFD "
          "over the key frames, once, before any tracking) and the tracking within each 110-frame chunk; "
          "the temporal filter of the refinement (milliseconds per frame) runs on the client")
    return 0


if __name__ == "__main__":
    sys.exit(main())

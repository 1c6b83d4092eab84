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


def _spin(n: int) -> int:
    """A pure-Python CPU-bound loop (the control: what 2 processes gain right now)."""
    x = 0
    for i in range(n):
        x = (x * 31 + i) % 1000003
    return x


def _stream(n: int) -> float:
    """A memory-bound NumPy loop (the second control): ``n`` passes over 64 MB arrays, far
    beyond the caches, as the refinement's image and vertex arrays are."""
    import numpy as np

    a = np.ones(8 << 20)
    b = np.empty_like(a)
    for _ in range(n):
        np.multiply(a, 1.0000001, out=b)
        np.add(b, 1e-9, out=a)
    return float(a[0])


def _cpu_now() -> float:
    return time.process_time()


def _children_cpu() -> float:
    """CPU seconds (user + system) of this process's children so far: the worker
    processes of a local Dask cluster or of a process pool."""
    import psutil

    total = 0.0
    for c in psutil.Process().children(recursive=True):
        try:
            t = c.cpu_times()
            total += t.user + t.system
        except psutil.Error:
            pass
    return total


def _pool_set_up() -> None:
    from studiocap.scaleout import limit_threads, warm_up

    limit_threads()
    warm_up()


class PoolRunner:
    """The control runner: :func:`studiocap.scaleout.refine_frames`' tasks on a plain
    :class:`concurrent.futures.ProcessPoolExecutor` (the same task functions, no Dask)."""

    def __init__(self, pool, workers: int) -> None:
        self.pool, self.workers = pool, workers

    def map(self, fn, items, *args, key: str = "task"):
        from concurrent.futures import as_completed

        futures = {self.pool.submit(fn, item, *args): item for item in items}
        for fut in as_completed(futures):
            yield futures[fut], fut.result()


def _controls(submit_one, submit_two, rows: dict, spin: int, passes: int) -> None:
    """The same work once in one process, then split over two processes side by side."""
    for name, fn, n in (("spin", _spin, spin), ("stream", _stream, passes)):
        t0 = time.perf_counter()
        submit_one(fn, 2 * n)
        rows[f"{name}1"].append(time.perf_counter() - t0)
        t0 = time.perf_counter()
        submit_two(fn, n)
        rows[f"{name}2"].append(time.perf_counter() - t0)


def refine_side_by_side(sim: Path, frames: list[int], *, repeats: int = 3, modes: tuple[str, ...] = ("serial", "dask", "pool")) -> dict:
    """Serial refinement of ``frames`` against 2 Dask workers and 2 plain processes,
    interleaved ``repeats`` times (the order rotating), with two controls measured in
    the same 2 pool processes in between: a pure-Python loop (what 2 processes gain on
    2 cores at that moment) and a memory-bound NumPy loop (what they gain when both
    stream memory, as the refinement does).

    Returns the medians: wall and CPU seconds of each mode, the speed-ups.
    """
    import multiprocessing as mp
    import statistics
    from concurrent.futures import ProcessPoolExecutor

    import numpy as np

    from studiocap.scaleout import open_runner, refine_frames

    root = Path(tempfile.mkdtemp(prefix="bench_scaleout_", dir=os.environ.get("BENCH_TMP")))
    keys = [*modes, *(f"{m}_cpu" for m in modes), "spin1", "spin2", "stream1", "stream2"]
    rows: dict[str, list[float]] = {k: [] for k in keys}
    spin, passes = 6_000_000, 60
    diff = 0.0
    try:
        with open_runner(workers=2) as runner, \
                ProcessPoolExecutor(2, mp_context=mp.get_context("spawn"), initializer=_pool_set_up) as pool:
            client = runner.client
            client.wait_for_workers(2)
            list(pool.map(_spin, [1, 1]))  # both pool processes started and set up
            pool_runner = PoolRunner(pool, 2)
            for rep in range(repeats):
                k = rep % len(modes)
                order = modes[k:] + modes[:k]
                results = {}
                for name in order:
                    out = root / f"{name}{rep}"
                    shutil.copytree(sim / "truth" / "meshes_nodetail", out / "meshes_stc")
                    run = {"serial": None, "dask": runner, "pool": pool_runner}[name]
                    c0 = time.process_time() if name == "serial" else _children_cpu()
                    t0 = time.perf_counter()
                    results[name] = refine_frames(sim / "take", out, frames, runner=run)
                    rows[name].append(time.perf_counter() - t0)
                    rows[f"{name}_cpu"].append((time.process_time() if name == "serial" else _children_cpu()) - c0)
                    shutil.rmtree(out, ignore_errors=True)
                base = results[modes[0]].displacement
                diff = max([diff, *(float(np.abs(r.displacement - base).max()) for r in results.values())])
                _controls(lambda fn, n: pool.submit(fn, n).result(), lambda fn, n: list(pool.map(fn, [n, n])),
                          rows, spin, passes)
                line = ", ".join(f"{m} {rows[m][-1]:.1f} s (CPU {rows[f'{m}_cpu'][-1]:.1f} s)" for m in modes)
                sp = ", ".join(f"{m} {rows['serial'][-1] / rows[m][-1]:.2f}x" for m in modes if m != "serial")
                print(f"  repeat {rep + 1}: {line}: {sp}; controls: pure Python {rows['spin1'][-1] / rows['spin2'][-1]:.2f}x, "
                      f"memory-bound {rows['stream1'][-1] / rows['stream2'][-1]:.2f}x; load {os.getloadavg()[0]:.1f}",
                      flush=True)
    finally:
        shutil.rmtree(root, ignore_errors=True)
    med = {k: statistics.median(v) for k, v in rows.items()}
    speed = {m: statistics.median(s / d for s, d in zip(rows["serial"], rows[m])) for m in modes if m != "serial"}
    control = {c: statistics.median(a / b for a, b in zip(rows[f"{c}1"], rows[f"{c}2"])) for c in ("spin", "stream")}
    parts = [f"{m} {med[m]:.1f} s (CPU {med[f'{m}_cpu']:.1f} s: {med[f'{m}_cpu'] / med[m]:.2f} cores"
             + (f", {speed[m]:.2f}x)" if m in speed else ")") for m in modes]
    print(f"refinement of {len(frames)} frames, medians of {repeats} interleaved runs: " + "; ".join(parts)
          + f" (cluster and pool start excluded); controls on the same 2 processes: pure Python {control['spin']:.2f}x, "
          f"memory-bound NumPy {control['stream']:.2f}x; largest displacement difference {diff:.1e} m")
    # per frame: the serial run's CPU time (what a frame costs one core, whatever else loads the machine)
    return {"refine_s": med["serial_cpu"] / len(frames), "speedup": speed.get("dask"), "control": control, **med}


def tracking_side_by_side(sim: Path, *, length: int, overlap: int, noise_m: float = 0.015, seed: int = 0,
                          fit: Path | None = None) -> dict:
    """Serial tracking against chunked tracking on 2 workers, on a simulated session.

    The true shape and the true pose of frame 0 stand in for the fitted ones (the shape
    is fitted once either way; what differs is how the poses are tracked); with ``fit``
    (a ``studiocap reconstruct`` output of the session: an actor the body model cannot
    represent exactly, ``--actor base-mesh``) its fitted shape and its pose of the
    tracking start frame do. Four runs: serial (:func:`toolkit.fit.tracking.track_from`,
    as ``reconstruct`` does), chunks as a chain (each started from the previous chunk's
    track, a Dask future dependency: continuing it, and for comparison restarted from
    the pose of its first frame alone) and chunks started from keypoints (a perfect detector's joints with ``noise_m`` Gaussian
    noise per coordinate, through :func:`toolkit.fit.keypoint_start.pose_from_keypoints`
    with the shape's bone scales), independent. Prints each run's mean joint error
    against the truth (:func:`studiocap.evaluate.joint_errors`, the 13 joints of
    ``studiocap evaluate``), its mean joint distance to the serial run, and the overlap
    disagreement.
    """
    import numpy as np

    from ingest.take import Take
    from studiocap.chunks import KeptSilhouetteEnergy, silhouette_frames, track_chunked
    from studiocap.evaluate import REQUIRED_JOINTS, joint_errors
    from studiocap.fit_stages import fit_levels
    from studiocap.reconstruct import FitConfig
    from studiocap.scaleout import open_runner
    from toolkit.body.model import read_body_json, read_poses_json
    from toolkit.body.skeleton import JOINT_NAMES
    from toolkit.fit.keypoint_start import pose_from_keypoints
    from toolkit.fit.landmarks import KEYPOINT_JOINTS
    from toolkit.fit.tracking import track_from

    take = Take.open(sim / "take")
    truth = read_poses_json(sim / "truth" / "poses.json")
    if fit is None:
        model, shape = read_body_json(sim / "truth" / "body.json")
        start_frame = 0
        start_pose = np.asarray(truth["frames"][0]["values"], dtype=float)
    else:
        import json

        model, shape = read_body_json(fit / "body.json")
        start_frame = int(json.loads((fit / "report.json").read_text())["tracking_start_frame"])
        fitted = read_poses_json(fit / "poses.json")
        start_pose = next(np.asarray(fr["values"], dtype=float) for fr in fitted["frames"] if fr["frame"] == start_frame)
    true_joints = {int(fr["frame"]): np.asarray(fr["positions"], dtype=float) for fr in truth["frames"]}
    T = take.frames
    cfg = FitConfig()
    lv = fit_levels(take, cfg)
    levels = lv.levels[:-1] if cfg.track_coarse_only and len(lv.levels) > 1 else lv.levels
    options = cfg.pose_options(cfg.track_sweeps)
    rng = np.random.default_rng(seed)
    have = all(j in truth["joints"] for j in KEYPOINT_JOINTS)
    kp_index = [truth["joints"].index(j) for j in KEYPOINT_JOINTS] if have else []
    noisy = {f: true_joints[f][kp_index] + rng.normal(0.0, noise_m, (len(kp_index), 3)) for f in range(T)}

    def from_keypoints(f: int):
        return pose_from_keypoints(model.skeleton, noisy[f], bone_scales=shape.bone_scales).pose

    root = Path(tempfile.mkdtemp(prefix="bench_scaleout_track_", dir=os.environ.get("BENCH_TMP")))
    runs: dict[str, tuple[np.ndarray, float, list]] = {}
    try:
        out = root / "out"
        with open_runner(workers=2) as runner:
            t0 = time.perf_counter()
            silhouette_frames(take, out, range(T), runner=runner)
            t_sil = time.perf_counter() - t0
            energy = KeptSilhouetteEnergy(str(take.path), str(out), lv.n_levels)
            t0 = time.perf_counter()
            ser = track_from(model, shape, energy, start_pose, start_frame=start_frame, span=(0, T), levels=levels,
                             options=options, rng=np.random.default_rng(seed))
            runs["serial"] = (ser.poses, time.perf_counter() - t0, [])
            variants = [("chunks, chain", None, True), ("chunks, chain restarted", None, False)]
            if have:
                variants.append(("chunks, keypoint starts", from_keypoints, True))
            for name, start_of, cont in variants:
                t0 = time.perf_counter()
                ch = track_chunked(energy, model.resolution, shape, start_pose, start_frame=start_frame, span=(0, T),
                                   length=length, overlap=overlap, levels=levels, options=options, seed=seed,
                                   start_pose_of=start_of, runner=runner, continue_track=cont)
                runs[name] = (ch.track.poses, time.perf_counter() - t0, ch.overlap_report())
    finally:
        shutil.rmtree(root, ignore_errors=True)
    names = list(JOINT_NAMES)
    ji = [names.index(j) for j in REQUIRED_JOINTS]

    def doc(P):
        return {"joints": names, "frames": [{"frame": f, "positions": model.evaluate(shape, p).joints.tolist()}
                                            for f, p in enumerate(P)]}

    ser_joints = np.array([model.evaluate(shape, p).joints[ji] for p in runs["serial"][0]])
    print(f"tracking {T} frames of {sim} (levels {levels}; silhouettes as {T} tasks on 2 workers: {t_sil:.1f} s), "
          f"chunks of {length} + {overlap} overlap:")
    figures = {}
    for name, (P, wall, report) in runs.items():
        err = joint_errors(doc(P), truth)
        mean_err = float(np.mean([e.mean() for e in err.values()]))
        J = np.array([model.evaluate(shape, p).joints[ji] for p in P])
        to_serial = float(np.linalg.norm(J - ser_joints, axis=2).mean())
        figures[name] = (mean_err, to_serial)
        ov = "; ".join(f"frames {r['frames'][0]}-{r['frames'][-1]}: mean {1000 * r['mean_disagreement_m']:.1f} mm, "
                       f"at the switch {1000 * r['switch_disagreement_m']:.1f} mm" for r in report)
        d_err = mean_err - figures["serial"][0]
        print(f"  {name:24s} {wall:6.1f} s  mean joint error {1000 * mean_err:5.1f} mm ({1000 * d_err:+5.1f} mm against "
              f"the serial run's), to the serial run {1000 * to_serial:5.1f} mm" + (f"; overlaps: {ov}" if ov else ""))
    return figures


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


def take_graph(n_frames: int, t: dict[str, float], *, chunk: int = 100, overlap: int = 10,
               starts: str = "keypoints") -> tuple[list[float], list[list[int]], list[str]]:
    """The task graph of a take (tasks in a topological order).

    Silhouettes and keypoints per frame; the shape fit once (skeleton adaptation and the
    spatio-temporal FFD over the key frames) before any tracking; tracking chunks of
    ``chunk`` frames plus ``overlap`` (:func:`toolkit.fit.chunks.plan_chunks`), each
    started from the keypoints of its first frame (``starts='keypoints'``: independent)
    or from the previous chunk's pose (``'chain'``: each waits for the one before it);
    then refinement, rendering and export per frame.
    """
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
    key = sil[: int(t["key_frames"])]
    shape = add("shape fit (skeleton adaptation + spatio-temporal FFD)", t["shape"], key + kp[:1])
    chunks: list[int] = []
    for start in range(0, n_frames, chunk):
        stop = min(n_frames, start + chunk + overlap)
        need = sil[start:stop] + [shape]
        if starts == "keypoints":
            need.append(kp[start])
        elif chunks:
            need.append(chunks[-1])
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
    ap.add_argument("--tracking", type=Path, default=None, metavar="SIM",
                    help="also compare serial and chunked tracking on this simulated session")
    ap.add_argument("--fit", type=Path, default=None, metavar="OUT",
                    help="with --tracking: the shape and start pose from this reconstruction of SIM (not the truth)")
    ap.add_argument("--chunk", type=int, default=8, help="frames per tracking chunk (with --tracking)")
    ap.add_argument("--overlap", type=int, default=3, help="frames shared by consecutive chunks (with --tracking)")
    ap.add_argument("--repeats", type=int, default=3, help="interleaved serial / 2-worker runs (medians)")
    ap.add_argument("--modes", default="serial,dask,pool",
                    help="refinement runs to compare, the first the reference (serial, dask, pool)")
    ap.add_argument("--skip-measure", action="store_true", help="part 2 only, with --refine-s")
    ap.add_argument("--refine-s", type=float, default=4.65,
                    help="refinement per frame when not measured [s] (default: 111.6 s for 24 frames at 512 px, serial)")
    args = ap.parse_args()
    print(f"machine: {platform.machine()}, {os.cpu_count()} cores, Python {platform.python_version()}; "
          f"load average {' '.join(f'{x:.2f}' for x in os.getloadavg())} at the start")

    refine_s = args.refine_s
    if not args.skip_measure:
        sim = args.session
        tmp = None
        if sim is None:
            from studiocap.simulate.session import simulate_session

            tmp = Path(tempfile.mkdtemp(prefix="bench_scaleout_sim_"))
            sim = tmp / "sim"
            simulate_session(sim, actor="template", n_frames=args.frames, size=(args.size, args.size), init_frames=1,
                             calibration_frames=0, hidden_cameras=0)
        try:
            refine_s = refine_side_by_side(sim, list(range(args.frames)), repeats=args.repeats,
                                           modes=tuple(args.modes.split(",")))["refine_s"]
        finally:
            if tmp is not None:
                shutil.rmtree(tmp, ignore_errors=True)

    if args.tracking is not None:
        tracking_side_by_side(args.tracking, length=args.chunk, overlap=args.overlap, fit=args.fit)

    # per-task times [s]: the refinement as measured above (serial, per frame), the rest the
    # README's figures at 1004 px on this machine (pose per frame, skeleton adaptation
    # rounds, spatio-temporal FFD, background subtraction) and the keypoint and render budgets
    t = {"silhouettes": 1.6, "keypoints": 8 * 0.065, "shape": 4 * 2.3 + 53.0, "pose": 1.55,
         "refine": refine_s, "render": 0.5, "export": 0.05, "key_frames": 5}
    n = 7500
    print("  per-task times [s]: " + ", ".join(f"{k} {v:g}" for k, v in t.items()))
    for starts, how in (("keypoints", "chunks started from keypoints (independent)"),
                        ("chain", "chunks started from the previous chunk's pose (a chain)")):
        durations, deps, names = take_graph(n, t, starts=starts)
        total = sum(durations)
        cp = critical_path(durations, deps)
        print(f"7,500-frame take, {how}: {len(durations)} tasks, {total / 3600:.1f} h of work, "
              f"critical path {cp / 60:.1f} min")
        for w in (8, 64, 512):
            span = list_schedule(durations, deps, w)
            print(f"  {w:4d} workers: predicted wall time {span / 60:7.1f} min (speed-up {total / span:6.1f}x)")
    print("  serial by construction: the shape fit (skeleton adaptation and the spatio-temporal FFD "
          "over the key frames, once, before any tracking, broadcast to the workers), the tracking within "
          "each 110-frame chunk, and without keypoints the chain of chunks itself; the temporal filter of "
          "the refinement (milliseconds per frame) and the stitching run on the client")
    return 0


if __name__ == "__main__":
    sys.exit(main())

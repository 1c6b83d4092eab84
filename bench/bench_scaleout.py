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


def _cpu_now() -> float:
    return time.process_time()


def _cpu_of_workers(client) -> float:
    return float(sum(client.run(_cpu_now).values()))


def refine_side_by_side(sim: Path, frames: list[int], *, repeats: int = 3) -> dict:
    """Serial and 2-worker refinement of ``frames``, interleaved ``repeats`` times (the
    order alternating), with a CPU-bound control measured the same way in between: on a
    machine other jobs load, the control says what 2 processes could gain at that moment.

    Returns the medians: wall and CPU seconds of each mode, the speed-ups.
    """
    import statistics

    import numpy as np

    from studiocap.scaleout import open_runner, refine_frames

    root = Path(tempfile.mkdtemp(prefix="bench_scaleout_", dir=os.environ.get("BENCH_TMP")))
    rows: dict[str, list[float]] = {k: [] for k in ("serial", "dask", "serial_cpu", "dask_cpu", "ctl1", "ctl2")}
    spin = 6_000_000
    diff = 0.0
    try:
        with open_runner(workers=2) as runner:
            client = runner.client
            client.wait_for_workers(2)
            for rep in range(repeats):
                order = ("serial", "dask") if rep % 2 == 0 else ("dask", "serial")
                for name in order:
                    out = root / f"{name}{rep}"
                    shutil.copytree(sim / "truth" / "meshes_nodetail", out / "meshes_stc")
                    if name == "serial":
                        t0, c0 = time.perf_counter(), time.process_time()
                        a = refine_frames(sim / "take", out, frames)
                        rows["serial"].append(time.perf_counter() - t0)
                        rows["serial_cpu"].append(time.process_time() - c0)
                    else:
                        c0 = _cpu_of_workers(client)
                        t0 = time.perf_counter()
                        b = refine_frames(sim / "take", out, frames, runner=runner)
                        rows["dask"].append(time.perf_counter() - t0)
                        rows["dask_cpu"].append(_cpu_of_workers(client) - c0)
                    shutil.rmtree(out, ignore_errors=True)
                diff = max(diff, float(np.abs(a.displacement - b.displacement).max()))
                # the control: the same pure-Python work once in this process, then split over the 2 workers
                t0 = time.perf_counter()
                _spin(2 * spin)
                rows["ctl1"].append(time.perf_counter() - t0)
                t0 = time.perf_counter()
                client.gather(client.map(_spin, [spin, spin], pure=False))
                rows["ctl2"].append(time.perf_counter() - t0)
                print(f"  repeat {rep + 1}: serial {rows['serial'][-1]:.1f} s (CPU {rows['serial_cpu'][-1]:.1f} s), "
                      f"2 workers {rows['dask'][-1]:.1f} s (CPU {rows['dask_cpu'][-1]:.1f} s): "
                      f"{rows['serial'][-1] / rows['dask'][-1]:.2f}x; control {rows['ctl1'][-1] / rows['ctl2'][-1]:.2f}x; "
                      f"load {os.getloadavg()[0]:.1f}", flush=True)
    finally:
        shutil.rmtree(root, ignore_errors=True)
    med = {k: statistics.median(v) for k, v in rows.items()}
    speed = statistics.median(s / d for s, d in zip(rows["serial"], rows["dask"]))
    control = statistics.median(a / b for a, b in zip(rows["ctl1"], rows["ctl2"]))
    print(f"refinement of {len(frames)} frames, medians of {repeats} interleaved runs: serial {med['serial']:.1f} s "
          f"(CPU {med['serial_cpu']:.1f} s: {med['serial_cpu'] / med['serial']:.2f} cores), 2 workers {med['dask']:.1f} s "
          f"(workers' CPU {med['dask_cpu']:.1f} s: {med['dask_cpu'] / med['dask']:.2f} cores): {speed:.2f}x "
          f"(cluster start excluded); pure-Python control on the same 2 processes {control:.2f}x; "
          f"largest displacement difference {diff:.1e} m")
    # per frame: the serial run's CPU time (what a frame costs one core, whatever else loads the machine)
    return {"refine_s": med["serial_cpu"] / len(frames), "speedup": speed, "control": control, **med}


def tracking_side_by_side(sim: Path, *, length: int, overlap: int, noise_m: float = 0.015, seed: int = 0) -> dict:
    """Serial tracking against chunked tracking on 2 workers, on a simulated session.

    The true shape and the true pose of frame 0 stand in for the fitted ones (the shape
    is fitted once either way; what differs is how the poses are tracked). Three runs:
    serial (:func:`toolkit.fit.tracking.track_from`, as ``reconstruct`` does), chunks as
    a chain (each started from the previous chunk's pose, a Dask future dependency) and
    chunks started from keypoints (a perfect detector's joints with ``noise_m`` Gaussian
    noise per coordinate, through :func:`toolkit.fit.keypoint_pose.pose_from_keypoints`
    with the shape's bone scales), independent. Prints each run's mean joint error
    against the truth (:func:`studiocap.evaluate.joint_errors`, the 13 joints of
    ``studiocap evaluate``), its mean joint distance to the serial run, and the overlap
    disagreement.
    """
    import numpy as np

    from ingest.take import Take
    from studiocap.chunks import KeptSilhouetteEnergy, silhouette_frames, track_chunked
    from studiocap.evaluate import REQUIRED_JOINTS, joint_errors
    from studiocap.reconstruct import FitConfig, fit_levels
    from studiocap.scaleout import open_runner
    from toolkit.body.model import read_body_json, read_poses_json
    from toolkit.body.skeleton import JOINT_NAMES
    from toolkit.fit.keypoint_pose import KEYPOINT_JOINTS, pose_from_keypoints
    from toolkit.fit.tracking import track_from

    take = Take.open(sim / "take")
    model, shape = read_body_json(sim / "truth" / "body.json")
    truth = read_poses_json(sim / "truth" / "poses.json")
    true_pose = {int(fr["frame"]): np.asarray(fr["values"], dtype=float) for fr in truth["frames"]}
    true_joints = {int(fr["frame"]): np.asarray(fr["positions"], dtype=float) for fr in truth["frames"]}
    T = take.frames
    cfg = FitConfig()
    lv = fit_levels(take, cfg)
    levels = lv.levels[:-1] if cfg.track_coarse_only and len(lv.levels) > 1 else lv.levels
    options = cfg.pose_options(cfg.track_sweeps)
    rng = np.random.default_rng(seed)
    kp_index = [truth["joints"].index(j) for j in KEYPOINT_JOINTS]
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
            ser = track_from(model, shape, energy, true_pose[0], start_frame=0, span=(0, T), levels=levels,
                             options=options, rng=np.random.default_rng(seed))
            runs["serial"] = (ser.poses, time.perf_counter() - t0, [])
            for name, start_of in (("chunks, chain", None), ("chunks, keypoint starts", from_keypoints)):
                t0 = time.perf_counter()
                ch = track_chunked(energy, model.resolution, shape, true_pose[0], start_frame=0, span=(0, T),
                                   length=length, overlap=overlap, levels=levels, options=options, seed=seed,
                                   start_pose_of=start_of, runner=runner)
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
        print(f"  {name:24s} {wall:6.1f} s  mean joint error {1000 * mean_err:5.1f} mm, "
              f"to the serial run {1000 * to_serial:5.1f} mm" + (f"; overlaps: {ov}" if ov else ""))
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
    ap.add_argument("--chunk", type=int, default=8, help="frames per tracking chunk (with --tracking)")
    ap.add_argument("--overlap", type=int, default=3, help="frames shared by consecutive chunks (with --tracking)")
    ap.add_argument("--repeats", type=int, default=3, help="interleaved serial / 2-worker runs (medians)")
    ap.add_argument("--skip-measure", action="store_true", help="part 2 only, with --refine-s")
    ap.add_argument("--refine-s", type=float, default=4.65,
                    help="refinement per frame when not measured [s] (default: 111.6 s for 24 frames at 512 px, serial)")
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
            simulate_session(sim, actor="template", n_frames=args.frames, size=(args.size, args.size), init_frames=1,
                             calibration_frames=0, hidden_cameras=0)
        try:
            refine_s = refine_side_by_side(sim, list(range(args.frames)), repeats=args.repeats)["refine_s"]
        finally:
            if tmp is not None:
                shutil.rmtree(tmp, ignore_errors=True)

    if args.tracking is not None:
        tracking_side_by_side(args.tracking, length=args.chunk, overlap=args.overlap)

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

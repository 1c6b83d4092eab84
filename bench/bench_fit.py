"""Benchmark of the silhouette fit (issue 7, Sect. 6) on the simulated studio.

The measured options behind ``FitConfig``'s defaults are in ``docs/EXPERIMENTS.md``;
``--set NAME=VALUE`` reruns any of them.

Simulates a session (or uses ``--session DIR`` from ``studiocap simulate``), runs
``studiocap reconstruct --no-refine`` on its take and prints, beside the paper's 2005
figures and the issue's targets:

- time per skeleton-adaptation iteration, of the spatio-temporal FFD (K = 5), and per
  frame of pose estimation (the final per-frame fit; the first, coarse tracking pass is
  printed too);
- accuracy against the truth (``studiocap.evaluate``): silhouette IoU per camera (mean
  over frames, at the cameras' full resolution), mean joint position error over the 13
  FORMATS.md joints, mean surface distance before refinement: from every true vertex
  to the fitted surface and from every fitted vertex to the true surface (Open3D
  ``RaycastingScene.compute_distance``).

Run: ``.venv/bin/python bench/bench_fit.py [--size 512] [--frames 24] [--session DIR]``.
Times are wall-clock on whatever machine runs it; say which when quoting them.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from studiocap.evaluate import evaluate_output
from studiocap.reconstruct import FitConfig, reconstruct_take


def _parse(default: object, value: str) -> object:
    """``value`` read as the type of the FitConfig field's default."""
    if isinstance(default, bool):
        if value.lower() not in ("true", "false", "1", "0"):
            raise SystemExit(f"bench_fit: expected true or false, got {value!r}")
        return value.lower() in ("true", "1")
    return type(default)(value)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--size", type=int, default=512, help="image width = height [px] of the simulated cameras")
    ap.add_argument("--frames", type=int, default=24, help="frames of the simulated take")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--session", type=Path, default=None, help="an existing simulated session (take/ and truth/)")
    ap.add_argument("--out", type=Path, default=None, help="where to write the reconstruction (default: a temp dir)")
    ap.add_argument("--resolution", type=int, default=None, help="body model resolution of the fit")
    ap.add_argument("--set", action="append", default=[], metavar="NAME=VALUE",
                    help="override a FitConfig field (repeatable), e.g. --set twist_weight=0")
    args = ap.parse_args(argv)

    work = Path(tempfile.mkdtemp(prefix="bench_fit_"))
    session = args.session
    if session is None:
        from studiocap.simulate.session import simulate_session

        session = work / "session"
        t = time.perf_counter()
        simulate_session(session, actor="template", n_frames=args.frames, size=(args.size, args.size), seed=args.seed,
                         calibration_frames=0)
        print(f"simulated {args.frames} frames at {args.size}x{args.size} in {time.perf_counter() - t:.1f} s")
    out = args.out or (work / "out")
    over: dict[str, object] = {} if args.resolution is None else {"resolution": args.resolution}
    fields = FitConfig.__dataclass_fields__
    for item in args.set:
        name, sep, value = item.partition("=")
        if not sep or name not in fields:
            ap.error(f"--set {item!r}: expected NAME=VALUE with NAME one of {', '.join(fields)}")
        over[name] = _parse(getattr(FitConfig(), name), value)
    cfg = FitConfig(**over)
    t = time.perf_counter()
    res = reconstruct_take(session / "take", out, refine=False, config=cfg, progress=None)
    total = time.perf_counter() - t
    rep = json.loads((out / "report.json").read_text())
    tim = rep["timings_s"]
    n = len(res.frames)
    ev = evaluate_output(out, session / "truth")

    print(f"\nmachine: {os.cpu_count()} cores (load average {os.getloadavg()[0]:.1f}); take {session / 'take'}, {n} frames")
    cpu = rep.get("timings_cpu_s", {})
    print("times: wall-clock [s], and in brackets this process's CPU time [s] (what the same run takes on an")
    print("otherwise idle core; the fit is single-threaded)")
    print(f"{'figure':44s} {'studiocap':>16s} {'target':>10s} {'paper 2005':>12s}")
    row = lambda name, v, target, paper: print(f"{name:44s} {v:>16s} {target:>10s} {paper:>12s}")
    both = lambda key, div: f"{tim[key] / div:.2f} ({cpu.get(key, float('nan')) / div:.2f})"
    row("skeleton adaptation per iteration [s]", both("skeleton_adaptation", cfg.skeleton_iterations), "<= 20", "~60")
    row(f"spatio-temporal FFD, K = {cfg.k}, {cfg.stc_iterations} it. [s]", both("stc", 1), "<= 90", "~900")
    row("pose estimation per frame (final fit) [s]", both("pose_final", n), "<= 2", "-")
    row("  first tracking pass per frame [s]", both("pose_tracking", n), "", "")
    if "silhouettes" in tim:
        row("  silhouette extraction per frame [s]", both("silhouettes", n), "", "")
    ious = {c: float(np.mean([f["silhouette_iou"][c] for f in rep["frames"] if c in f["silhouette_iou"]]))
            for c in rep["frames"][0]["silhouette_iou"]}
    row("silhouette IoU per camera, min over cameras", f"{min(ious.values()):.4f}", ">= 0.97", "-")
    row("  mean over cameras", f"{np.mean(list(ious.values())):.4f}", "", "")
    row("mean joint position error [mm]", f"{1000 * ev.joint_error_mean_m:.1f}", "<= 20", "-")
    st = ev.surface.get("stc", {})
    row("mean surface distance, true -> fit [mm]", f"{1000 * st.get('mean', float('nan')):.2f}", "<= 8", "-")
    row("mean surface distance, fit -> true [mm]", f"{1000 * st.get('recon_to_truth', float('nan')):.2f}", "", "")
    print("\nIoU per camera: " + ", ".join(f"{c} {v:.4f}" for c, v in ious.items()))
    print("joint error per joint [mm]: " + ", ".join(f"{j} {1000 * v:.1f}" for j, v in ev.joint_error_per_joint_m.items()))
    print("stage timings [s]: " + ", ".join(f"{k} {v:.1f}" for k, v in tim.items()) + f"; total {total:.1f}")
    if over:
        print("config overrides: " + ", ".join(f"{k}={v}" for k, v in over.items()))
    print(f"output: {out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())

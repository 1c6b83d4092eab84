"""``studiocap reconstruct --workers N`` from Python: the same output as the serial run.

Usage::

    .venv/bin/python examples/scaleout_reconstruct.py --out DIR [--workers 2] [--frames 3]

Simulates a tiny studio session (4 cameras at 64 px, a coarse model), reconstructs it in
this process, then again with the per-frame stages (silhouettes, refinement) as tasks on a
``LocalCluster`` of ``--workers`` processes (:func:`studiocap.scaleout.open_runner`;
``--workers 0``: the same tasks one after the other in this process), printing the
progress lines, which count the run's tasks in one total, and whether the two outputs'
poses are the same.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", type=Path, required=True)
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--frames", type=int, default=3)
    args = ap.parse_args(argv)

    from studiocap.reconstruct import FitConfig, reconstruct_take
    from studiocap.scaleout import SerialRunner, open_runner
    from studiocap.simulate.session import simulate_session
    from toolkit.fit.spatio_temporal import SpatioTemporalBudgets

    sim = args.out / "sim"
    if not (sim / "take").is_dir():
        simulate_session(sim, actor="template", n_frames=args.frames, size=(64, 64), n_cameras=4, init_frames=1,
                         calibration_frames=0, hidden_cameras=0, resolution=12, seed=4)
    # a small fit (the point is the scale-out, not the accuracy)
    cfg = FitConfig(resolution=12, fit_px=64, coarse_levels=1, n_init_frames=1, skeleton_iterations=1, k=2,
                    stc_iterations=1, pose_evals=15, ffd_evals=10, final_sweeps=1, skeleton_evals=30,
                    spatio_temporal_budgets=SpatioTemporalBudgets(scale_evals=10, offset_evals=10, surface_rounds=1,
                                                                  pose_evals=15, pose_sweeps=1))
    reconstruct_take(sim / "take", args.out / "serial", config=cfg, keypoints=False)

    def say(msg: str) -> None:
        if "tasks of the run" in msg:
            print(f"  {msg}")

    if args.workers > 0:
        with open_runner(workers=args.workers) as runner:
            reconstruct_take(sim / "take", args.out / "tasks", config=cfg, keypoints=False, runner=runner, progress=say)
    else:
        reconstruct_take(sim / "take", args.out / "tasks", config=cfg, keypoints=False, runner=SerialRunner(),
                         progress=say)
    same = (args.out / "serial" / "poses.json").read_bytes() == (args.out / "tasks" / "poses.json").read_bytes()
    print(f"poses.json of the serial run and of the task run: {'the same' if same else 'DIFFERENT'}")
    return 0 if same else 1


if __name__ == "__main__":
    sys.exit(main())

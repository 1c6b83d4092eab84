"""Reconstruct a take that does not start in the init pose, from 2D body keypoints (issue 14).

Runs :func:`studiocap.reconstruct.reconstruct_take` with keypoints: read from a folder in
the OpenPose layout (``--keypoints DIR``: from ``studiocap keypoints``, Pose2Sim or
EasyMocap) or detected with MediaPipe Pose when the ``keypoints`` extra is installed.
Prints what the fit used, whether the take's init frames show the init pose, where
tracking started, the frames re-initialized from their keypoints, the warnings, and per
frame the fitted facing (root yaw) and the RMS distance of the model's joints to the
keypoints in each camera.

Run: ``.venv/bin/python examples/reconstruct_from_any_pose.py TAKE --out OUT [--keypoints DIR] [--frames A:B] [--quick]``.
"""

from __future__ import annotations

import argparse
import json
import math
from pathlib import Path

from studiocap.reconstruct import FitConfig, reconstruct_take
from toolkit.fit.spatio_temporal import SpatioTemporalBudgets

#: A fast configuration for a first look (a coarse model, few iterations).
QUICK = FitConfig(resolution=16, fit_px=128, coarse_levels=1, n_init_frames=1, skeleton_iterations=1, k=2,
                  stc_iterations=1, pose_evals=30, ffd_evals=30, final_sweeps=1,
                  spatio_temporal_budgets=SpatioTemporalBudgets(scale_evals=10, offset_evals=10, surface_rounds=1,
                                                                pose_evals=15, pose_sweeps=1))


def main(argv: list[str] | None = None) -> dict:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("take")
    ap.add_argument("--out", required=True)
    ap.add_argument("--keypoints", default="auto", help="keypoint folder (default: MediaPipe if installed)")
    ap.add_argument("--frames", default=None, metavar="A:B")
    ap.add_argument("--quick", action="store_true", help="a fast, coarse fit")
    args = ap.parse_args(argv)
    rng = None if args.frames is None else tuple(int(x) if x else None for x in args.frames.split(":"))
    res = reconstruct_take(args.take, args.out, frame_range=rng, refine=False, overlays=True,
                           config=QUICK if args.quick else None, keypoints=args.keypoints)
    rep = json.loads((Path(args.out) / "report.json").read_text())
    print(f"fitted to {res.fit_to}")
    print(f"init pose shown in the init frames: {rep['init_pose_detected']}; tracking started at frame "
          f"{rep['tracking_start_frame']}; re-initialized frames: {rep['tracking_reinitialized_frames']}")
    for w in res.warnings:
        print(f"warning: {w}")
    for f, pose, row in zip(res.frames, res.poses, rep["frames"]):
        kp = row.get("keypoint_model_px", {})
        print(f"frame {f}: yaw {math.degrees(pose[5]):6.1f} deg, model vs keypoints "
              + " ".join(f"{c} {v:.1f}" for c, v in kp.items()) + " px")
    return rep


if __name__ == "__main__":
    main()

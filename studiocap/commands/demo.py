"""``studiocap demo --out DIR [--quick]``: the whole pipeline on the embedded default."""

from __future__ import annotations

import argparse
import sys
from dataclasses import replace

__all__ = ["add_parser", "run"]


def add_parser(sub: argparse._SubParsersAction) -> argparse.ArgumentParser:
    p = sub.add_parser(
        "demo",
        help="simulate a session, calibrate, ingest, reconstruct, report",
        description=(
            "Simulate a studio session (board footage and a take of a moving actor, 8 cameras), calibrate the "
            "rig, ingest the footage with background subtraction, fit the body model to the silhouettes, refine "
            "the surface by colour consistency and write DIR/report.html with pictures and the accuracy against "
            "the simulation's ground truth. About 15 minutes on 2 cores; --quick about 2."
        ),
    )
    p.add_argument("--out", required=True, help="output folder")
    p.add_argument("--quick", action="store_true", help="smaller images and fewer frames (about 2 minutes)")
    p.add_argument("--seed", type=int, default=0, help="seed of the simulated session (default 0)")
    p.add_argument("--frames", type=int, default=None, help="frames of the simulated take")
    return p


def run(args: argparse.Namespace) -> int:
    from studiocap.demo import DemoConfig, run_demo

    cfg = DemoConfig.quick() if args.quick else DemoConfig.default()
    cfg = replace(cfg, seed=args.seed)
    if args.frames is not None:
        from .simulate import MAX_FRAMES

        if not 9 <= args.frames <= MAX_FRAMES:
            raise ValueError(f"--frames must lie in [9, {MAX_FRAMES}] (8 initialization frames and one more), "
                             f"got {args.frames}")
        cfg = replace(cfg, frames=args.frames)
    run_demo(args.out, config=cfg, progress=lambda msg: print(msg, file=sys.stderr, flush=True))
    return 0

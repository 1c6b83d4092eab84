"""Calibrate a camera rig from board footage, with the layers users compose in scripts.

Without ``--images`` the script first simulates footage of the default studio (8
cameras, ChArUco board with a colour chart, per-camera colour responses, noise), so it
runs anywhere; with ``--images DIR --board board.toml`` it calibrates your footage.
It then detects the board (``calib.detect``), solves intrinsics, extrinsics and the
world frame (``calib.solve``), the colour transforms (``calib.color``, through
``calib.pipeline``), writes ``rig.toml``, EasyMocap files and the report, and, for
simulated footage, prints the errors against the true rig.

    .venv/bin/python examples/calibrate_rig.py --out /tmp/rig_example
    .venv/bin/python examples/calibrate_rig.py --images take/calibration --board take/calibration/board.toml --out /tmp/rig
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence
from pathlib import Path


def main(argv: Sequence[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", required=True, help="output folder")
    ap.add_argument("--images", help="footage folder (IMAGES/<cam>/...); default: simulate one")
    ap.add_argument("--board", help="board.toml of the footage")
    ap.add_argument("--cameras", type=int, default=8, help="simulate the first N cameras of the 8-camera studio")
    ap.add_argument("--size", type=int, default=640, help="simulated image size [px]")
    ap.add_argument("--frames", type=int, default=80)
    args = ap.parse_args(argv)

    from calib.boards import read_board
    from calib.compare import compare_rigs
    from calib.easymocap import write_easymocap
    from calib.pipeline import calibrate_images
    from calib.report import write_report
    from toolkit.rig_file import write_rig

    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    truth = None
    if args.images is None:
        from studiocap.simulate.boards import write_calibration_footage
        from studiocap.simulate.rig import color_responses, studio_rig

        # neighbours on the studio's circle share views; cameras 120 deg apart would not
        truth = studio_rig(size=(args.size, args.size))
        truth = truth.subset(truth.names[: args.cameras])
        images = out / "footage"
        print(f"simulating {args.cameras} cameras x {args.frames} frames at {args.size} px into {images}")
        footage = write_calibration_footage(images, truth, n_frames=args.frames, color_responses=color_responses(len(truth)), rng=0)
        board = footage.board
    else:
        if args.board is None:
            ap.error("--images needs --board")
        images = Path(args.images)
        board = read_board(args.board)

    result = calibrate_images(images, board, progress=print, fix_k3=True, zero_tangent=True, fix_aspect=True)
    write_rig(result.rig, out / "rig.toml")
    write_easymocap(result.rig, out / "easymocap")
    index = write_report(out / "report", result.calibration, result.color)
    print(f"rig: {out / 'rig.toml'}  report: {index}")
    if truth is not None:
        e = compare_rigs(result.rig, truth)
        print(f"against the true rig: {e.summary()}")
    return 0


if __name__ == "__main__":
    sys.exit(main())

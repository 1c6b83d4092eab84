"""Calibrate in two steps: intrinsics alone from per-camera photos, then the rig with them held.

The usual studio routine: each camera's intrinsics from its own board photos (taken at
any time, not synchronized: ``calib.pipeline.calibrate_intrinsics_images``, what
``studiocap calibrate --intrinsics-only`` does), then the extrinsics from synchronized
footage with those intrinsics held (``known=``, what ``--intrinsics RIG`` does). Each
step prints what it estimated, held and why. Without ``--images`` it simulates both
sessions (the default studio's first cameras), so it runs anywhere.

    .venv/bin/python examples/calibrate_in_two_steps.py --out /tmp/two_steps
    .venv/bin/python examples/calibrate_in_two_steps.py --out /tmp/rig --board board.toml \
        --intrinsics-images photos/ --images footage/
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence
from pathlib import Path


def main(argv: Sequence[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", required=True, help="output folder")
    ap.add_argument("--board", help="board.toml (with --images)")
    ap.add_argument("--intrinsics-images", help="per-camera photos for the intrinsics (IMAGES/<cam>/*.jpg)")
    ap.add_argument("--images", help="synchronized footage for the extrinsics (IMAGES/<cam>/ or <cam>.mp4)")
    ap.add_argument("--cameras", type=int, default=3)
    ap.add_argument("--size", type=int, default=480)
    ap.add_argument("--frames", type=int, default=40)
    args = ap.parse_args(argv)

    from calib.boards import read_board
    from calib.compare import compare_rigs
    from calib.pipeline import calibrate_images, calibrate_intrinsics_images
    from toolkit.rig_file import write_rig

    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    truth = None
    if args.images is None:
        from studiocap.simulate.boards import write_calibration_footage
        from studiocap.simulate.rig import studio_rig

        truth = studio_rig(size=(args.size, args.size))
        truth = truth.subset(truth.names[: args.cameras])
        # two sessions: different board motions (seeds) stand for "photos" and "footage"
        photos = write_calibration_footage(out / "photos", truth, n_frames=args.frames, rng=3).board
        write_calibration_footage(out / "footage", truth, n_frames=args.frames, rng=4)
        board, intr_dir, ext_dir = photos, out / "photos", out / "footage"
    else:
        if args.board is None or args.intrinsics_images is None:
            ap.error("--images needs --board and --intrinsics-images")
        board, intr_dir, ext_dir = read_board(args.board), Path(args.intrinsics_images), Path(args.images)

    print("step 1: intrinsics of each camera on its own")
    intr = calibrate_intrinsics_images(intr_dir, board, progress=print)
    write_rig(intr.rig, out / "intrinsics.toml")
    print("step 2: extrinsics with those intrinsics held")
    known = {c.name: c for c in intr.rig}
    res = calibrate_images(ext_dir, board, progress=print, known=known, color=False)
    write_rig(res.rig, out / "rig.toml")
    print(f"wrote {out / 'intrinsics.toml'} and {out / 'rig.toml'} (RMS {res.rig.error_px:.3f} px)")
    if truth is not None:
        e = compare_rigs(res.rig, truth)
        print(f"against the true rig: {e.summary()}")
    return 0


if __name__ == "__main__":
    sys.exit(main())

"""Benchmark of ``studiocap calibrate`` on the simulated studio (issue 6 figures).

Renders 8 cameras x 120 frames of ChArUco footage with noise at 1004 x 1004 (default
rig and colour responses of :mod:`studiocap.simulate.rig`), calibrates it as the
command does (:func:`calib.pipeline.calibrate_images`) and prints: render time,
detection time, solve time, colour time, the RMS reprojection error, and the errors
against the true rig after aligning the world frames by a similarity transform on the
camera centres (:func:`calib.compare.compare_rigs`): focal length [%], camera centre
[mm], rotation [deg]; and the colour difference between cameras before / after.

Run: ``.venv/bin/python bench/bench_calibrate.py [--frames 120] [--size 1004] [--out DIR]
[--model full|studio|auto|both|all]``. Figures to reach: focal < 0.5 %, centre < 5 mm, rotation
< 0.1 deg, RMS < 0.3 px, colour difference reduced by >= 80 %, the calibration
(detection + solve + colour) <= 60 s on 2 cores.
"""

from __future__ import annotations

import argparse
import os
import tempfile
import time

import numpy as np


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--frames", type=int, default=120)
    ap.add_argument("--size", type=int, default=1004)
    ap.add_argument("--cameras", type=int, default=8)
    ap.add_argument("--out", default=None, help="footage folder (default: a temporary folder); reused if it exists")
    ap.add_argument("--model", choices=("full", "studio", "auto", "both", "all"), default="both",
                    help="'full' and 'studio' as given (the README figures), 'auto' chosen per camera by held-out "
                         "error (calibrate's default), 'both' = full + studio, 'all' = the three")
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--reuse", action="store_true", help="calibrate footage already rendered into --out with the same options")
    args = ap.parse_args()

    from calib.compare import compare_rigs
    from calib.pipeline import calibrate_images
    from studiocap.simulate.boards import write_calibration_footage
    from studiocap.simulate.rig import color_responses, studio_rig

    rig = studio_rig(n_cameras=args.cameras, size=(args.size, args.size))
    tmp = None
    out = args.out
    if out is None:
        tmp = tempfile.TemporaryDirectory(prefix="bench_calibrate_")
        out = tmp.name
    print(f"machine: {os.cpu_count()} cores, load average {os.getloadavg()[0]:.1f} at start")
    t = time.perf_counter()
    if args.reuse and os.path.isfile(os.path.join(out, "board.toml")):
        from calib.boards import read_board

        board = read_board(os.path.join(out, "board.toml"))
        print(f"reusing the footage in {out}")
    else:
        fo = write_calibration_footage(out, rig, n_frames=args.frames, color_responses=color_responses(args.cameras), rng=args.seed)
        board = fo.board
        print(f"render: {args.cameras} cameras x {args.frames} frames at {args.size}x{args.size}: {time.perf_counter() - t:.1f} s")
    models = {"full": dict(intrinsics_model="given"),
              "studio": dict(fix_k3=True, zero_tangent=True, fix_aspect=True, intrinsics_model="given"), "auto": {}}
    chosen = {"both": ("full", "studio"), "all": ("full", "studio", "auto")}.get(args.model, (args.model,))
    for name in chosen:
        t = time.perf_counter()
        res = calibrate_images(out, board, **models[name])
        total = time.perf_counter() - t
        e = compare_rigs(res.rig, rig)
        tm = res.timings_s
        print(f"[model {name}] detection {tm['detect']:.1f} s, solve {tm['solve']:.1f} s, colour {tm['color']:.1f} s, "
              f"total {total:.1f} s (load average now {os.getloadavg()[0]:.1f})")
        print(f"  views per camera: {[d.n_detected for d in res.detections]}")
        print(f"  RMS {res.rig.error_px:.3f} px; per camera {np.round(res.calibration.bundle.camera_rms_px, 3).tolist()}")
        print(f"  focal error max {100 * e.focal_rel.max():.3f} % (mean {100 * e.focal_rel.mean():.3f} %)")
        print(f"  centre error max {1000 * e.centre_m.max():.2f} mm (mean {1000 * e.centre_m.mean():.2f} mm)")
        print(f"  rotation error max {e.rotation_deg.max():.3f} deg (mean {e.rotation_deg.mean():.3f} deg)")
        print(f"  alignment: scale {e.scale:.5f}, up axis off by {e.up_deg:.3f} deg before alignment")
        if res.color is not None:
            c = res.color
            print(f"  colour difference {c.before:.2f} -> {c.after:.2f} levels ({100 * c.reduction:.1f} % less)")
    if tmp is not None:
        tmp.cleanup()


if __name__ == "__main__":
    main()

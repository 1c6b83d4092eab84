"""``studiocap calibrate IMAGES --board board.toml --out rig.toml``: a rig from board footage.

IMAGES holds one folder per camera (``IMAGES/<cam>/...`` images, or ``IMAGES/<cam>.mp4``)
of the board seen by the synchronized cameras; the n-th file of every camera is the
same instant (FORMATS.md). Progress goes to the terminal (stderr); the rig is written
to ``--out`` and a report folder (``index.html``, PNGs, ``summary.json``) next to it.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

__all__ = ["add_parser", "run"]


def add_parser(sub: argparse._SubParsersAction) -> argparse.ArgumentParser:
    p = sub.add_parser(
        "calibrate",
        help="calibrate a rig (intrinsics, extrinsics, colour) from board footage",
        description="Calibrate a camera rig from synchronized footage of a chessboard or ChArUco board: "
        "per-camera intrinsics, all cameras in one world frame (+Z up, metres, floor at z = 0) and a colour "
        "transform per camera into the reference camera's colours.",
        epilog="World frame: by default the floor is the plane of the boards seen lying flat on the floor "
        "(z = 0, +Z up out of it), the origin the floor point below the centroid of the cameras and +X points "
        "towards the reference camera; with --floor-frame N the board lying on the floor in frame N is the frame "
        "(origin at its origin corner, +X along its x, +Z out of its printed side). Poses in rig.toml are world -> "
        "camera, X_cam = R X + t (OpenCV). Inverted prints are detected without a flag.",
    )
    p.add_argument("images", metavar="IMAGES", help="folder with IMAGES/<cam>/ image folders or IMAGES/<cam>.mp4 videos")
    p.add_argument("--board", required=True, metavar="BOARD_TOML", help="the board description (board.toml)")
    p.add_argument("--out", required=True, metavar="RIG_TOML", help="where to write the rig (rig.toml)")
    p.add_argument("--report", metavar="DIR", help="report folder (default: <out stem>_report next to the rig)")
    p.add_argument("--no-report", action="store_true", help="write no report")
    p.add_argument("--reference", metavar="CAM", help="reference camera (default: the first): +X and colour reference")
    p.add_argument("--floor-frame", type=int, metavar="N",
                   help="define the world frame by the board lying on the floor in frame N "
                        "(default: the floor plane of all boards lying flat)")
    p.add_argument("--intrinsics", metavar="RIG_TOML", help="lock the intrinsics of the cameras found in this rig file")
    p.add_argument("--intrinsics-only", action="store_true",
                   help="calibrate each camera's intrinsics on its own from photos not taken at the same instants; "
                        "the rig written (poses unknown, identity) then serves --intrinsics")
    p.add_argument("--points", metavar="POINTS_TOML",
                   help="clicked pixels of known world points (FORMATS.md studiocap-points/1): cameras named there that "
                        "detect no board are posed from them, intrinsics held from --intrinsics")
    p.add_argument("--fix-k3", action="store_true", help="hold the distortion coefficient k3 at 0")
    p.add_argument("--model", choices=("auto", "full", "studio"), default="auto",
                   help="camera model: 'auto' (default: per camera, the simplest model whose held-out reprojection "
                        "error is within 3 %% of the best, from square pixels with the principal point at the image "
                        "centre and k1 k2 up to OpenCV's full model; degenerate views are refused), 'full' (fx fy cx "
                        "cy, k1 k2 p1 p2 k3, OpenCV's) or 'studio' (square pixels, radial k1 k2 only, as "
                        "machine-vision studio lenses)")
    p.add_argument("--no-color", "--no-colour", dest="no_color", action="store_true", help="skip the colour calibration")
    p.add_argument("--easymocap", metavar="DIR", help="also write EasyMocap intri.yml / extri.yml into DIR")
    p.add_argument("--workers", type=int, default=None, metavar="N", help="threads for detection (default 2)")
    p.add_argument("--quiet", action="store_true", help="print only errors")
    return p


def run(args: argparse.Namespace) -> int:
    from calib.boards import read_board
    from calib.easymocap import write_easymocap
    from calib.pipeline import calibrate_images
    from calib.report import write_report
    from toolkit.rig_file import read_rig, write_rig
    from toolkit.fileio import check_output_location

    def say(line: str) -> None:
        if not args.quiet:
            print(line, file=sys.stderr, flush=True)

    board = read_board(args.board)
    out = Path(args.out)
    if out.parent.exists() and not out.parent.is_dir():
        raise ValueError(f"{out}: {out.parent} is not a folder")
    report = None if args.no_report else (Path(args.report) if args.report else out.with_name(out.stem + "_report"))
    if report is not None:  # a report (PNGs) among the footage would be read as a camera by the next calibration
        check_output_location(report, {"calibration images": args.images})
    out.parent.mkdir(parents=True, exist_ok=True)
    if args.workers is not None and args.workers < 1:
        raise ValueError(f"--workers must be >= 1, got {args.workers}")
    known = None
    if args.intrinsics:
        from calib.detect import list_camera_sources

        present = set(list_camera_sources(args.images))
        known = {c.name: c for c in read_rig(args.intrinsics) if c.name in present}
        if not known:
            raise ValueError(f"{args.intrinsics}: names none of the cameras in {args.images}")
    studio = args.model == "studio"
    if args.intrinsics_only:
        from calib.pipeline import calibrate_intrinsics_images

        if args.intrinsics:
            raise ValueError("--intrinsics-only and --intrinsics exclude each other")
        res = calibrate_intrinsics_images(args.images, board, fix_k3=args.fix_k3 or studio, zero_tangent=studio,
                                          fix_aspect=studio, workers=args.workers, progress=say)
        write_rig(res.rig, out)
        say(f"wrote {out} ({len(res.rig)} cameras, intrinsics only: poses unknown; use it with --intrinsics)")
        return 0
    opts: dict = {"fix_k3": args.fix_k3 or studio, "zero_tangent": studio, "fix_aspect": studio,
                  "intrinsics_model": "auto" if args.model == "auto" else "given"}
    if args.reference:
        opts["reference"] = args.reference
    if args.floor_frame is not None:
        opts["world"] = ("board", args.floor_frame)
    if known:
        opts["known"] = known
    points = None
    if args.points:
        from calib.points import read_points

        points = read_points(args.points)
    result = calibrate_images(args.images, board, color=not args.no_color, workers=args.workers, progress=say,
                              points=points, **opts)
    write_rig(result.rig, out)
    say(f"wrote {out} ({len(result.rig)} cameras, RMS {result.rig.error_px:.3f} px)")
    if args.easymocap:
        pi, pe = write_easymocap(result.rig, args.easymocap)
        say(f"wrote {pi} and {pe}")
    if report is not None and result.calibration is not None:
        index = write_report(report, result.calibration, result.color)
        say(f"wrote the report {index}")
    t = result.timings_s
    say(f"time: detection {t['detect']:.1f} s, solve {t['solve']:.1f} s, colour {t['color']:.1f} s")
    return 0

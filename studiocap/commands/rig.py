"""``studiocap rig convert IN OUT [--from FMT] [--to FMT]``, ``studiocap rig check RIG`` and
``studiocap rig refine TAKE --keypoints DIR --out RIG``.

Rig files of other tools in and out through :mod:`calib.formats` (formats and their
conventions: docs/FORMATS.md, "Rig formats"). Both commands check the rig's units and
axes (:func:`calib.formats.check_rig_axes`) and print one warning line per doubt
(millimetres, +Z down, +Z not up); ``rig check`` exits 1 when there is one. ``rig refine``
moves the principal points of a take's rig by its cameras' constant keypoint offsets
(:func:`studiocap.rig_refine.refine_principal_points`) and prints the reprojection error
before and after on frames the offsets were not estimated on.
"""

from __future__ import annotations

import argparse
import sys

from ._common import parse_frames

__all__ = ["add_parser", "run"]


def add_parser(sub: argparse._SubParsersAction) -> argparse.ArgumentParser:
    from calib.formats import FORMATS

    names = list(FORMATS)
    listing = "; ".join(f"{f.name}: {f.description}" for f in FORMATS.values())
    p = sub.add_parser("rig", help="convert rig files between formats, check a rig's units and axes",
                       description="Rig files of other tools: " + listing + ".")
    rsub = p.add_subparsers(dest="rig_command", metavar="ACTION")
    rsub.required = True
    c = rsub.add_parser("convert", help="read a rig in one format and write it in another",
                        description="Read IN and write OUT; each format is guessed from the file (IN: name and "
                        "content, OUT: name) when not given. Formats: " + listing + ".",
                        epilog="Poses are world -> camera (X_cam = R X + t, OpenCV camera frame), metres. "
                        "A warning is printed when the rig looks like millimetres or its +Z is not up. "
                        "OptiTrack (Motive) calibrations are not read: write the cameras as a calibration.toml, "
                        "as Pose2Sim advises (docs/FORMATS.md).")
    c.add_argument("input", metavar="IN", help="rig file or folder to read")
    c.add_argument("output", metavar="OUT", help="rig file or folder to write")
    c.add_argument("--from", dest="from_fmt", choices=names, metavar="FMT", help=f"format of IN ({', '.join(names)})")
    c.add_argument("--to", dest="to_fmt", choices=names, metavar="FMT", help=f"format of OUT ({', '.join(names)})")
    c.add_argument("--sizes-from", metavar="FOOTAGE_DIR", default=None,
                   help="set each camera's image size to that of its footage in FOOTAGE_DIR (<cam>/ images or "
                        "<cam>.mp4), keeping its intrinsics (the footage's window taken to start at the "
                        "calibration window's top-left corner); a warning per camera changed")
    c.add_argument("--quiet", action="store_true", help="print only errors and warnings")
    k = rsub.add_parser("check", help="read a rig and report doubtful units or axes (exit 1 if any)",
                        description="Read RIG in any format and check that it is in metres with +Z up.")
    k.add_argument("input", metavar="RIG", help="rig file or folder")
    k.add_argument("--from", dest="from_fmt", choices=names, metavar="FMT", help="format of RIG")
    r = rsub.add_parser("refine", help="move a take's principal points by the offsets its person's keypoints show",
                        description="Estimate per camera the constant offset between its 2D keypoints and the "
                        "points triangulated from the other cameras (a principal point or video window that "
                        "disagrees with the calibration), on the first half of the take; write the take's rig "
                        "with the principal points moved to OUT and print each camera's RMS reprojection error "
                        "before and after on the second half. The cameras must be synchronized (studiocap "
                        "keypoints says when they are not).")
    r.add_argument("take", metavar="TAKE", help="the take (its rig.toml is the rig refined)")
    r.add_argument("--keypoints", required=True, metavar="DIR", help="its 2D keypoints (studiocap keypoints TAKE --out DIR)")
    r.add_argument("--out", required=True, metavar="RIG", help="rig file to write (format from the name, or --to)")
    r.add_argument("--to", dest="to_fmt", choices=names, metavar="FMT", help="format of RIG")
    r.add_argument("--fit-frames", type=parse_frames, default=None, metavar="A:B",
                   help="frames the offsets are estimated on (default: the first half)")
    r.add_argument("--check-frames", type=parse_frames, default=None, metavar="A:B",
                   help="frames scored before and after (default: the second half)")
    return p


def _sizes_from(rig, footage: str):
    """``rig`` with each camera's size set to its footage's (a warning line per change)."""
    from dataclasses import replace

    from ingest.importer import footage_sizes
    from toolkit.camera import Rig

    sizes = footage_sizes(footage, rig.names)
    cams = []
    for c in rig:
        w, h = sizes[c.name]
        if (w, h) != tuple(c.size):
            print(f"studiocap rig: warning: camera {c.name}: image size {c.width}x{c.height} -> {w}x{h} from its "
                  f"footage in {footage}; intrinsics kept (the footage's window is taken to start at the "
                  f"calibration window's top-left corner: check with 'studiocap rig refine')", file=sys.stderr)
        cams.append(replace(c, size=(w, h)))
    return Rig(tuple(cams), error_px=rig.error_px, metadata=dict(rig.metadata))


def _refine(args: argparse.Namespace) -> int:
    from calib.formats import guess_output_format, write_rig_any
    from ingest.keypoints import OpenPoseFolder
    from ingest.take import Take
    from studiocap.rig_refine import refine_principal_points

    take = Take.open(args.take)
    span = lambda fr: None if fr is None else list(range(take.frames)[slice(*fr)])  # noqa: E731
    res = refine_principal_points(take, OpenPoseFolder(args.keypoints), fit_frames=span(args.fit_frames),
                                  check_frames=span(args.check_frames))
    out = write_rig_any(res.rig, args.out, args.to_fmt or guess_output_format(args.out))
    fr = lambda f: f"{f[0]}-{f[-1]}"  # noqa: E731
    print(f"principal points from the keypoints of frames {fr(res.fit_frames)}, "
          f"RMS reprojection on frames {fr(res.check_frames)}:")
    for c in take.rig.names:
        du, dv = res.shift_px[c]
        print(f"  {c}: shifted ({du:+.1f}, {dv:+.1f}) px, RMS {res.rms_before_px[c]:.2f} -> {res.rms_after_px[c]:.2f} px")
    print(f"wrote {out}")
    return 0


def _read(args: argparse.Namespace):
    from calib.formats import guess_format, read_rig_any

    fmt = args.from_fmt or guess_format(args.input)
    return read_rig_any(args.input, fmt), fmt  # a reader's warnings: one line each (studiocap.cli)


def _warn_axes(rig, path: str) -> int:
    from calib.formats import check_rig_axes

    problems = check_rig_axes(rig)
    for pr in problems:
        print(f"studiocap rig: warning: {path}: {pr.message}", file=sys.stderr)
    return len(problems)


def run(args: argparse.Namespace) -> int:
    from calib.formats import guess_output_format, write_rig_any

    if args.rig_command == "refine":
        return _refine(args)
    rig, fmt_in = _read(args)
    if args.rig_command == "check":
        n = _warn_axes(rig, args.input)
        print(f"{args.input}: {fmt_in}, {len(rig)} cameras ({', '.join(rig.names)}): "
              + ("metres, +Z up" if n == 0 else f"{n} problem(s)"))
        return 1 if n else 0
    fmt_out = args.to_fmt or guess_output_format(args.output)
    _warn_axes(rig, args.input)
    if args.sizes_from is not None:
        rig = _sizes_from(rig, args.sizes_from)
    out = write_rig_any(rig, args.output, fmt_out)
    if not args.quiet:
        print(f"wrote {out} ({fmt_out}, {len(rig)} cameras) from {args.input} ({fmt_in})")
    return 0

"""``studiocap record SOURCE --out TAKE --seconds S [--fps F] [--size WxH]``: record a take.

SOURCE is ``sim:N`` (N simulated cameras on a hardware trigger line),
``aravis:ID[,ID...]`` (Aravis cameras; ``fake:NAME`` for an in-process fake),
``gentl:CTI_PATH`` (every device of a GenTL producer), ``v4l2:/dev/videoN[,...]`` or
``files:DIR``. See :func:`ingest.record.record`. Without ``--rig`` the take gets a
placeholder rig (cameras on a circle, not a calibration; the rig's metadata says so).
``--fps`` must lie in [0.1, 1000] and ``--size`` within 16384 px a side and 64 Mpx, checked
before anything is allocated. Ctrl-C (SIGINT) or SIGTERM at any moment ends the take
like the end of ``--seconds`` and says how many frame sets it kept (exit status 130).
"""

from __future__ import annotations

import argparse
import sys

from ._common import check_fps_option, parse_size

__all__ = ["add_parser", "run", "MAX_SECONDS"]

#: The longest take ``record`` starts [s]: 24 hours (Ctrl-C ends a take at any moment).
MAX_SECONDS = 86400.0


def add_parser(sub: argparse._SubParsersAction) -> argparse.ArgumentParser:
    p = sub.add_parser(
        "record",
        help="record synchronized cameras into a take",
        description="Record synchronized cameras into a take folder (images/, take.toml with a [sync] summary, "
                    "sync.csv, sync.png). Every dropped frame is recorded: it has no file and is counted in "
                    "take.toml's [sync] dropped.",
    )
    p.add_argument("source", metavar="SOURCE",
                   help="sim:N | aravis:ID[,ID...] (fake:NAME for a fake camera) | gentl:CTI_PATH | "
                        "v4l2:/dev/videoN[,...] | files:DIR")
    p.add_argument("--out", required=True, metavar="TAKE", help="take folder to write")
    p.add_argument("--seconds", required=True, type=float, metavar="S", help="length of the take [s]")
    p.add_argument("--fps", type=float, default=None, metavar="F", help="frame rate [1/s] (default: the device's; sim 25)")
    p.add_argument("--size", type=parse_size, default=None, metavar="WxH", help="image size [px] (default: the device's; sim 1004x1004)")
    p.add_argument("--rig", default=None, metavar="RIG_TOML", help="the studio's rig.toml (default: a placeholder rig, cameras on a 3 m circle "
                        "looking at the centre: not a calibration)")
    p.add_argument("--format", choices=("jpg", "png"), default="jpg",
                   help="image files: jpg (default; ~3 ms per 1004x1004 RGB frame, what 8 cameras in real time need) "
                        "or png (lossless, 15-50 ms per frame at that size)")
    p.add_argument("--quality", type=int, default=95, help="JPEG quality 0..100 (default 95)")
    p.add_argument("--sync", choices=("frame_id", "timestamp"), default="frame_id",
                   help="group frames into sets by trigger / frame id (default) or by timestamp")
    p.add_argument("--tolerance", type=float, default=0.25, help="matching tolerance [frame periods] (default 0.25)")
    p.add_argument("--writers", type=int, default=2, help="writer threads (default 2)")
    p.add_argument("--software-trigger", action="store_true", help="software-trigger every camera once per period")
    p.add_argument("--drop-single-frames", action="store_true",
                   help="when the writers fall behind, drop single frames (default: drop whole frame sets, so that "
                        "the sets kept are complete)")
    p.add_argument("--overwrite", action="store_true", help="replace an existing take at --out")
    p.add_argument("--quiet", action="store_true", help="no progress line")
    return p


def run(args: argparse.Namespace) -> int:
    try:  # a Ctrl-C before the recording starts (loading, checking, opening the source): nothing written
        from ingest.record import RecordInterrupted, open_source, record
        from ingest.sources import check_image_size, parse_source
        from toolkit.rig_file import read_rig

        if not 0 < args.seconds <= MAX_SECONDS:  # NaN too
            raise ValueError(f"--seconds must lie in (0, {MAX_SECONDS:g}] (24 hours), got {args.seconds:g}")
        check_fps_option(args.fps)
        if args.size is not None:
            try:
                check_image_size(args.size)
            except (TypeError, ValueError) as exc:
                raise ValueError(f"--size: {exc}") from None
        rig = read_rig(args.rig) if args.rig else None
        kind, where = parse_source(args.source)
        if kind == "files":
            from toolkit.fileio import check_output_location

            # --overwrite swaps the whole take folder in: it must not hold the footage it reads
            check_output_location(args.out, {"source footage": where[0]}, replaces=True)
        devices = open_source(args.source, fps=args.fps, size=args.size, software_trigger=args.software_trigger)
    except KeyboardInterrupt:
        print(f"studiocap record: interrupted before the recording started; nothing was written to {args.out}",
              file=sys.stderr)
        return 130
    try:  # from here on the recorder handles SIGINT and SIGTERM itself (RecordInterrupted)
        r = record(devices, args.out, seconds=args.seconds, fps=args.fps, rig=rig, by=args.sync,
                   tolerance=args.tolerance, image_ext="." + args.format, jpeg_quality=args.quality,
                   n_writers=args.writers, software_trigger=args.software_trigger, overwrite=args.overwrite,
                   progress=not args.quiet, shed_sets=not args.drop_single_frames)
    except RecordInterrupted as stop:
        r = stop.result
        print(f"studiocap record: interrupted: {args.out} finished with the {r.frames} frame sets recorded so far "
              f"({r.written} images written, {sum(r.dropped.values())} dropped)", file=sys.stderr)
        return 130
    dropped = sum(r.dropped.values())
    print(f"studiocap record: {args.out}: {r.frames} frame sets x {len(r.dropped)} cameras, {r.written} images written, "
          f"{dropped} dropped ({', '.join(f'{c} {n}' for c, n in r.dropped.items() if n) or 'none'}), "
          f"max skew {r.sync.max_skew_ms:.3f} ms", file=sys.stdout)
    return 0

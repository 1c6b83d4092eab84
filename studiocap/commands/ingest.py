"""``studiocap ingest``: footage (image folders or videos per camera) into a take, with masks.

``studiocap ingest SOURCE_DIR --rig rig.toml --out TAKE``; see
:func:`ingest.importer.import_footage`.
"""

from __future__ import annotations

import argparse

from ._common import check_fps_option

__all__ = ["add_parser", "run", "parse_init_frames"]


def parse_init_frames(text: str) -> list[int]:
    """``'A:B'`` (half-open range) or ``'0,1,2'`` to frame indices; an ``argparse`` type."""
    try:
        if ":" in text:
            a, b = text.split(":", 1)
            return list(range(int(a or 0), int(b)))
        return [int(x) for x in text.split(",") if x.strip()]
    except ValueError:
        raise argparse.ArgumentTypeError(f"init frames must be A:B or a comma list, got {text!r}") from None


def add_parser(sub: argparse._SubParsersAction) -> argparse.ArgumentParser:
    p = sub.add_parser(
        "ingest",
        help="import footage into a take, with silhouettes by background subtraction",
        description="Import SOURCE_DIR into the take TAKE. SOURCE_DIR holds <cam>/ (images, matched by the "
        "number in the file name) or <cam>.mp4 for every camera of the rig, and background/<cam>.png, "
        "background/<cam>/ images or a background/<cam>.mp4 video of the empty studio (whose median is "
        "taken) for the clean plates. A frame that cannot be read is reported and written as dropped. "
        "Masks are cleaned to the person (--person).",
    )
    p.add_argument("source", metavar="SOURCE_DIR", help="footage folder")
    p.add_argument("--rig", required=True, metavar="rig.toml", help="the cameras (names, sizes, geometry)")
    p.add_argument("--out", required=True, metavar="TAKE", help="take folder to write")
    p.add_argument("--apply-color", action="store_true",
                   help="map the images through the rig's colour transforms (the take's rig then has none)")
    p.add_argument("--no-masks", action="store_true", help="do not extract silhouettes")
    p.add_argument("--fps", type=float, default=None,
                   help="frame rate of the footage [1/s], 0.1 to 1000 (default: the videos' own, 25 for image folders; "
                   "a rate that differs from the videos' is warned of)")
    p.add_argument("--frames", default=None, metavar="A:B",
                   help="import only source frames A to B-1 (take frames 0..B-A-1; either end may be left out)")
    p.add_argument("--frame-offsets", type=_offsets, default=None, metavar="CAM=D,...",
                   help="per camera, by how many frames its footage is late (its frame n+D shows the instant the "
                        "others show at n; negative: early), e.g. cam03=3; 'studiocap keypoints' estimates them "
                        "from the person's motion")
    p.add_argument("--background", choices=("plate", "take", "segment"), default="plate",
                   help="silhouettes from the clean plates (default), from a plate estimated from the take where "
                   "background/ has none (the person must move), or from MediaPipe's person segmentation "
                   "(keypoints extra)")
    p.add_argument("--person", choices=("auto", "hull", "largest", "keypoints", "none"), default="auto",
                   help="clean masks to the person: components consistent across the cameras through the rig "
                   "(hull; auto with 2+ cameras), the largest component and those near it, the components at "
                   "MediaPipe keypoints, or none")
    p.add_argument("--init-frames", type=parse_init_frames, default=[], metavar="A:B",
                   help="frames that show the initialization pose, e.g. 0:8 (default none)")
    p.add_argument("--noise-sigma", type=float, default=2.5, metavar="S",
                   help="sensor noise of the footage [grey levels] for background subtraction (default 2.5)")
    p.add_argument("--shadow-alpha", type=float, default=0.45, metavar="A",
                   help="darkest brightness ratio a cast shadow can cause (default 0.45)")
    p.add_argument("--no-mask-fusion", action="store_true",
                   help="each frame's silhouette on its own; by default those of lossy footage (video, JPEG) are "
                   "averaged with the neighbouring frames' along the optical flow")
    p.add_argument("--overwrite", action="store_true", help="replace an existing take at TAKE")
    p.add_argument("--quiet", action="store_true", help="no progress lines")
    return p


def _offsets(text: str) -> dict[str, int]:
    from ingest.importer import parse_frame_offsets

    try:
        return parse_frame_offsets(text)
    except ValueError as e:
        raise argparse.ArgumentTypeError(str(e)) from None


def run(args: argparse.Namespace) -> int:
    import sys

    from ingest.importer import import_footage, parse_frame_range

    from pathlib import Path

    check_fps_option(args.fps)
    had_take = args.overwrite and (Path(args.out) / "take.toml").is_file()
    try:
        s = import_footage(
            args.source, args.rig, args.out, apply_color=args.apply_color, masks=not args.no_masks, fps=args.fps,
            frames=None if args.frames is None else parse_frame_range(args.frames), frame_offsets=args.frame_offsets,
            init_frames=args.init_frames, overwrite=args.overwrite, background=args.background, person=args.person,
            background_options={"noise_sigma": args.noise_sigma, "shadow_alpha": args.shadow_alpha},
            fuse_masks=not args.no_mask_fusion, progress=not args.quiet,
        )
    except KeyboardInterrupt:  # Ctrl-C or SIGTERM: say what is left at TAKE
        from ingest.take import interrupted_take_note, trim_to_complete_frames

        if not had_take:  # earlier cameras hold frames later ones never reached
            trim_to_complete_frames(args.out)
        print(f"studiocap ingest: interrupted: {interrupted_take_note(args.out, had_take=had_take)}", file=sys.stderr)
        return 130
    n_drop = sum(map(len, s.dropped.values()))
    print(f"wrote {s.take}: {s.frames} frames at {s.fps:g} fps, {len(s.cameras)} cameras, {n_drop} dropped, "
          f"{s.masks} masks")
    for line in s.warnings:
        print(f"studiocap ingest: warning: {line}", file=sys.stderr)
    if s.problems:
        print(f"studiocap ingest: {len(s.problems)} frame(s) could not be imported (written as dropped):",
              file=sys.stderr)
        for line in s.problems:
            print(f"  {line}", file=sys.stderr)
    return 0

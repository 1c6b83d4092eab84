"""``studiocap reconstruct TAKE --out OUT [--frames A:B] [--no-refine]``.

Shape and motion of the actor of a take by silhouette fitting (Sect. 6), then the
dynamic refinement (Sect. 7) unless ``--no-refine``; writes the reconstruction output
folder of FORMATS.md (``body.json``, ``poses.json``, ``meshes_stc/``, ``meshes/``,
``report.json``). With ``--no-refine`` ``meshes/`` holds the silhouette-fit (STC)
meshes, the same as ``meshes_stc/``, and ``report.json`` says so.

2D body keypoints (issue 14): with ``--keypoints DIR`` (OpenPose-style JSON, e.g. from
``studiocap keypoints``, Pose2Sim or EasyMocap) or, by default, MediaPipe Pose when the
``keypoints`` extra is installed, the fit also uses keypoints (start from any pose, the
facing kept right, ``keypoints3d.json``); ``--no-keypoints`` fits silhouettes alone. The
first progress line and ``report.json`` (``fit_to``) say which.
"""

from __future__ import annotations

import argparse

from ._common import add_cluster_options, open_cluster, parse_frames

__all__ = ["add_parser", "run"]


def add_parser(sub: argparse._SubParsersAction) -> argparse.ArgumentParser:
    p = sub.add_parser(
        "reconstruct",
        help="shape and motion of the actor of a take (silhouette fit, then refinement)",
        description=(
            "Reconstruct the actor of a take: skeleton adaptation on the init frames, pose per "
            "frame, spatio-temporal FFD on K key frames (Sect. 6), dynamic refinement (Sect. 7). "
            "Writes body.json, poses.json, meshes_stc/, meshes/ and report.json under OUT."
        ),
    )
    p.add_argument("take", metavar="TAKE", help="the take folder (take.toml, rig.toml, images/, masks/ or background/)")
    p.add_argument("--out", required=True, metavar="OUT", help="output folder (created)")
    p.add_argument("--frames", type=parse_frames, default=None, metavar="A:B",
                   help="half-open range of frames to write (default: all)")
    p.add_argument("--no-refine", action="store_true",
                   help="skip the dynamic refinement; meshes/ then holds the silhouette-fit meshes")
    p.add_argument("--overlays", action="store_true",
                   help="write OUT/overlays/<cam>/<frame>.png: fitted silhouette over the image, XOR pixels coloured")
    p.add_argument("--resolution", type=int, default=None, help="body model resolution (default 32)")
    p.add_argument("--fit-px", type=int, default=None,
                   help="finest fitting level: the first pyramid level at most this wide (default 512)")
    p.add_argument("--key-frames", type=int, default=None, metavar="K", help="key frames of the spatio-temporal FFD (default 5)")
    p.add_argument("--stc-iterations", type=int, default=None, help="rounds of FFD fit and re-posing (default 2)")
    p.add_argument("--skeleton-iterations", type=int, default=None, help="rounds of the skeleton adaptation (default 4)")
    p.add_argument("--method", choices=("bobyqa", "sbplx", "neldermead", "lbfgs"), default=None,
                   help="optimizer (default bobyqa; lbfgs uses numerical gradients of the distance-weighted XOR)")
    add_cluster_options(p, what="the per-frame stages (silhouettes, keypoints, refinement)")
    kp = p.add_mutually_exclusive_group()
    kp.add_argument("--keypoints", default=None, metavar="DIR",
                    help="2D keypoints to fit to as well: DIR/<cam>/<frame>.json, OpenPose style (default: MediaPipe "
                         "Pose over the take when the keypoints extra is installed, else silhouettes alone)")
    kp.add_argument("--no-keypoints", action="store_true", help="fit the silhouettes alone")
    p.add_argument("--keypoint-markers", action=argparse.BooleanOptionalAction, default=None,
                   help="with keypoints: after the skeleton adaptation, estimate where each keypoint sits on this "
                        "actor's bone (virtual markers) and fit the keypoints to those points instead of the joint "
                        "centres (default: off)")
    p.add_argument("--resume", action="store_true",
                   help="continue an interrupted run in OUT (same take, frames and options)")
    p.add_argument("--quiet", action="store_true", help="no progress lines")
    return p


def run(args: argparse.Namespace) -> int:
    import sys
    from dataclasses import replace

    try:  # the pipeline's imports take seconds: a Ctrl-C in them has written nothing yet
        from ..reconstruct import FitConfig, reconstruct_take
    except KeyboardInterrupt:
        print(f"studiocap reconstruct: interrupted while loading; nothing was written to {args.out}", file=sys.stderr)
        return 130

    cfg = FitConfig()
    numbers = (
        ("--resolution", "resolution", args.resolution),
        ("--fit-px", "fit_px", args.fit_px),
        ("--key-frames", "k", args.key_frames),
        ("--stc-iterations", "stc_iterations", args.stc_iterations),
        ("--skeleton-iterations", "skeleton_iterations", args.skeleton_iterations),
    )
    for flag, key, v in numbers:
        if v is not None:
            if v < 1:
                raise ValueError(f"{flag} must be >= 1, got {v}")
            cfg = replace(cfg, **{key: v})
    if args.method is not None:
        cfg = replace(cfg, method=args.method)
    if args.keypoint_markers is not None:
        cfg = replace(cfg, keypoint_markers=args.keypoint_markers)
    progress = None if args.quiet else (lambda msg: print(f"[reconstruct] {msg}", file=sys.stderr, flush=True))

    from toolkit.fileio import OutputLock

    try:  # one run per output folder: a second one into OUT refuses while this one runs
        with OutputLock(args.out, what="reconstruction output"), open_cluster(args) as runner:
            res = reconstruct_take(args.take, args.out, frame_range=args.frames, refine=not args.no_refine,
                                   overlays=args.overlays, config=cfg, progress=progress, runner=runner,
                                   resume=args.resume,
                                   keypoints=False if args.no_keypoints else (args.keypoints or "auto"))
    except KeyboardInterrupt:
        import os

        def count(sub: str, suffix: str) -> int:
            d = os.path.join(args.out, *sub.split("/"))
            return sum(f.endswith(suffix) for f in os.listdir(d)) if os.path.isdir(d) else 0

        kept = [f"{n} {what}" for n, what in ((count("meshes", ".ply"), "mesh(es) in meshes/"),
                                             (count(".work/refine", ".npz"), "refined frame(s) in .work/refine/")) if n]
        print(f"studiocap reconstruct: interrupted: {args.out} keeps what was finished "
              f"({', '.join(kept) if kept else 'no finished frame yet'}); "
              f"continue with the same command and --resume", file=sys.stderr)
        return 130
    if args.quiet:  # warnings are said even without progress lines
        for w in res.warnings:
            print(f"studiocap reconstruct: warning: {w}", file=sys.stderr)
    n = len(res.frames)
    print(f"studiocap reconstruct: wrote {n} frame{'' if n == 1 else 's'} to {res.out} ({res.fit_to})")
    return 0

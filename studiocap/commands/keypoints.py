"""``studiocap keypoints TAKE --out DIR``: the 2D body keypoints of a take (issue 14).

Runs MediaPipe Pose (the optional extra ``keypoints``; its models are inside the wheel,
nothing is downloaded) over every image of the take and writes the OpenPose-style folder
of docs/FORMATS.md: ``DIR/<cam>/<frame>.json`` and ``DIR/names.json``. Pose2Sim and
EasyMocap read the same layout; :class:`ingest.keypoints.OpenPoseFolder` reads it back.
"""

from __future__ import annotations

import argparse
from typing import Any

from ._common import parse_frames

__all__ = ["add_parser", "run"]


def add_parser(sub: argparse._SubParsersAction) -> argparse.ArgumentParser:
    p = sub.add_parser(
        "keypoints",
        help="2D body keypoints of a take (MediaPipe Pose) as OpenPose-style JSON",
        description=(
            "Detect the 33 MediaPipe Pose landmarks in every image of a take and write "
            "DIR/<cam>/<frame>.json ({\"people\": [{\"pose_keypoints_2d\": [x, y, c, ...]}]}, pixels, "
            "(0, 0) the centre of the top-left pixel) and DIR/names.json. Needs the keypoints extra."
        ),
    )
    p.add_argument("take", metavar="TAKE", help="the take folder")
    p.add_argument("--out", required=True, metavar="DIR", help="keypoint folder to write (created)")
    p.add_argument("--frames", type=parse_frames, default=None, metavar="A:B", help="half-open range of frames (default: all)")
    p.add_argument("--cameras", default=None, metavar="C0,C1", help="comma-separated cameras (default: all)")
    p.add_argument("--tracking", action="store_true",
                   help="track the person from frame to frame within each camera (faster) instead of detecting in every image")
    p.add_argument("--max-side", type=int, default=512, metavar="PX",
                   help="downscale images to this longer side before detection (default 512)")
    p.add_argument("--quiet", action="store_true", help="no progress lines")
    return p


def run(args: argparse.Namespace) -> int:
    import sys

    from ingest.keypoints import MediaPipePose, detect_take
    from ingest.take import Take

    take = Take.open(args.take)
    frames = None
    if args.frames is not None:
        a, b = args.frames
        frames = range(take.frames)[slice(a, b)]
        if not frames:
            raise ValueError(f"--frames {'' if a is None else a}:{'' if b is None else b} selects no frame of "
                             f"{take.path} (0:{take.frames})")
    cams = None if args.cameras is None else [c for c in args.cameras.split(",") if c]
    progress = None if args.quiet else (lambda msg: print(f"[keypoints] {msg}", file=sys.stderr, flush=True))
    with MediaPipePose(tracking=args.tracking, max_side_px=args.max_side) as det:
        s = detect_take(take, det, args.out, cameras=cams, frames=frames, progress=progress)
    found = sum(s.found.values())
    print(f"studiocap keypoints: a person in {found} of {s.images} images "
          f"({s.seconds_per_image:.3f} s per image); wrote {s.out}")
    if cams is None:
        _say_triangulation(take, s.out, list(range(take.frames)) if frames is None else list(frames))
    return 0


def _say_triangulation(take: Any, folder: Any, frames: list[int]) -> None:
    """Print how well the keypoints triangulate through the take's rig, and whether the
    person's motion shows the cameras out of sync (and the fix)."""
    import sys

    from ingest.keypoints import OpenPoseFolder
    from studiocap.take_keypoints import estimate_take_sync, gather_keypoints

    kps = gather_keypoints(take, OpenPoseFolder(folder), frames)
    per_cam = ", ".join(f"{c} {r:.2f}" for c, r in zip(kps.camera_names, kps.camera_rms()))
    rejected = ", ".join(f"{c} {100 * f:.0f} %" for c, f in zip(kps.camera_names, kps.outlier_fraction))
    every = ", ".join(f"{c} {r:.2f}" for c, r in zip(kps.camera_names, kps.camera_rms(inliers_only=False)))
    print(f"studiocap keypoints: through the take's rig the 13 joints triangulate with {kps.rms():.2f} px RMS "
          f"reprojection over {kps.detections()} detections ({per_cam}); rejected as outliers: {rejected}; "
          f"over all {kps.detections(inliers_only=False)} detections, the rejected included: "
          f"{kps.rms(inliers_only=False):.2f} px ({every})")
    sync = estimate_take_sync(kps, list(take.rig))
    if sync is None:
        print("studiocap keypoints: sync not checked (it needs 3 or more cameras and 21 or more consecutive frames)")
        return
    said = sync.sentence()
    if said:
        print(f"studiocap keypoints: warning: {said}", file=sys.stderr)
    else:
        print("studiocap keypoints: the person's motion shows the cameras in sync (no camera late by 1 to 5 frames)")

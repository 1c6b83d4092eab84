"""Check a take's cameras against each other through the person: sync, then principal points.

A real rig (imported from Qualisys, a lab calibration) and real footage (cameras started by
hand) rarely agree to the pixel and the frame. The person filmed by every camera shows both:
a late camera's keypoints trail the other cameras' points, an offset principal point puts
them a constant few pixels away. This script, on a take and its 2D keypoints
(``studiocap keypoints TAKE --out KP``, or any OpenPose-style folder):

1. triangulates the keypoints and prints each camera's RMS reprojection error;
2. estimates frame offsets from the person's motion (a late camera is re-imported with
   ``studiocap ingest --frame-offsets``);
3. if the cameras are in sync, refines the principal points on the first half of the take,
   scores the rig on the second half and writes it to OUT.

    .venv/bin/python examples/sync_and_refine.py TAKE KP --out refined_rig.toml
"""

from __future__ import annotations

import argparse
from collections.abc import Sequence


def main(argv: Sequence[str] | None = None) -> int:
    from ingest.keypoints import OpenPoseFolder
    from ingest.take import Take
    from studiocap.rig_refine import refine_principal_points
    from studiocap.take_keypoints import estimate_take_sync, gather_keypoints
    from toolkit.rig_file import write_rig

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("take", help="take folder")
    ap.add_argument("keypoints", help="its 2D keypoints (OpenPose-style folder)")
    ap.add_argument("--out", required=True, help="refined rig.toml to write")
    args = ap.parse_args(argv)

    take, source = Take.open(args.take), OpenPoseFolder(args.keypoints)
    kps = gather_keypoints(take, source, range(take.frames))
    print("RMS reprojection [px]:", {c: round(float(r), 2) for c, r in zip(kps.camera_names, kps.camera_rms())})
    sync = estimate_take_sync(kps, list(take.rig))
    if sync is not None and sync.late():
        print(sync.sentence())
        return 1
    print("in sync" if sync is not None else "sync not checked (too few cameras or frames)")
    res = refine_principal_points(take, source)
    for c in take.rig.names:
        print(f"{c}: principal point moved by {res.shift_px[c]} px, "
              f"RMS on held-out frames {res.rms_before_px[c]:.2f} -> {res.rms_after_px[c]:.2f} px")
    write_rig(res.rig, args.out)
    print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

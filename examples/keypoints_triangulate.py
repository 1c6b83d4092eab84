"""3D body keypoints and a first body pose from a take's images (issue 14).

Detects MediaPipe Pose landmarks in every camera (or reads them from a keypoint folder
written by ``studiocap keypoints`` or by another tool in the OpenPose layout),
triangulates them through the take's rig with outlier cameras rejected, writes
``OUT/keypoints3d.json`` and prints, per frame, the RMS reprojection error per camera
and the actor's position and facing from :func:`toolkit.fit.keypoint_start.pose_from_keypoints`.

Run: ``.venv/bin/python examples/keypoints_triangulate.py TAKE --out OUT [--keypoints DIR] [--frames N]``
(needs the ``keypoints`` extra unless ``--keypoints`` is given).
"""

from __future__ import annotations

import argparse
import math
from pathlib import Path

import numpy as np

from ingest.keypoints import DetectingSource, MediaPipePose, OpenPoseFolder, keypoint_arrays
from ingest.take import Take
from toolkit.body.skeleton import Skeleton
from toolkit.fit.keypoint_start import bone_scales_from_keypoints, pose_from_keypoints
from toolkit.fit.keypoints3d_file import Keypoints3DFrame, write_keypoints3d
from toolkit.fit.landmarks import KEYPOINT_JOINTS, joints_from_landmarks, mirror_pairs
from toolkit.fit.triangulate import reprojection_rms, triangulate_keypoints


def main(argv: list[str] | None = None) -> list[dict]:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("take")
    ap.add_argument("--out", required=True)
    ap.add_argument("--keypoints", default=None, help="a keypoint folder to read instead of detecting")
    ap.add_argument("--frames", type=int, default=None, help="the first N frames only")
    args = ap.parse_args(argv)

    take = Take.open(args.take)
    cams = list(take.rig)
    frames = list(range(take.frames if args.frames is None else min(args.frames, take.frames)))
    if args.keypoints:
        source = OpenPoseFolder(args.keypoints)
        uv, conf = keypoint_arrays(source, take.cameras, frames)
    else:
        with MediaPipePose() as det:
            source = DetectingSource(take, det)
            uv, conf = keypoint_arrays(source, take.cameras, frames)
    names = source.names

    # Triangulate the landmarks, then map them to the 13 joints of the body model.
    # (left and right exchanged in a camera that sees the person from behind are mirrored back)
    pairs = mirror_pairs(names)
    tris = [triangulate_keypoints(cams, uv[i], conf[i], mirror=pairs) for i in range(len(frames))]
    L = np.array([t.points for t in tris])
    joints, jconf = joints_from_landmarks(L, np.array([t.confidence for t in tris]), names)
    skeleton = Skeleton.default()
    scales = bone_scales_from_keypoints(skeleton, joints, jconf)  # one set for the take

    records, out_frames = [], []
    for i, f in enumerate(frames):
        rms = dict(zip(take.cameras, reprojection_rms(tris[i]).tolist()))
        out_frames.append(Keypoints3DFrame(f, joints[i], jconf[i], rms))
        rec = {"frame": f, "reprojection_px": rms}
        try:
            kp = pose_from_keypoints(skeleton, joints[i], jconf[i], bone_scales=scales)
            rec.update(position_m=kp.pose[:3].tolist(), heading_deg=math.degrees(kp.heading_rad),
                       facing_agreement=kp.facing_agreement)
        except ValueError as exc:  # too few keypoints in this frame
            rec.update(warning=str(exc))
        records.append(rec)
        worst = max((v for v in rms.values() if np.isfinite(v)), default=float("nan"))
        print(f"frame {f}: worst camera RMS {worst:.1f} px" +
              (f", actor at {np.round(rec['position_m'], 2).tolist()} m facing {rec['heading_deg']:.0f} deg"
               if "position_m" in rec else f", {rec['warning']}"))
    path = write_keypoints3d(Path(args.out) / "keypoints3d.json", KEYPOINT_JOINTS, out_frames)
    print(f"wrote {path}")
    return records


if __name__ == "__main__":
    main()

"""MediaPipe keypoints on the real Pose2Sim demo, triangulated through its Qualisys calibration.

A regression check of the whole keypoint branch on real footage (two frames; the figure over
50 frames is bench/bench_keypoints.py --part real). Skips without the data or the extra.
"""

from pathlib import Path

import numpy as np
import pytest

from ingest.keypoints import MEDIAPIPE_NAMES, MediaPipePose
from ingest.keypoints.mediapipe_pose import mediapipe_available

DEMO = Path(__file__).resolve().parents[3].parent / "shared" / "data" / "pose2sim-demo"

pytestmark = [
    pytest.mark.skipif(not DEMO.is_dir(), reason=f"the Pose2Sim demo footage is absent ({DEMO})"),
    pytest.mark.skipif("not mediapipe_available()", reason="mediapipe (the keypoints extra) is not installed"),
]


def test_keypoints_of_the_demo_agree_across_cameras():
    from calib.formats import read_rig_any
    from toolkit.fileio import read_video_frame
    from toolkit.fit.landmarks import mirror_pairs
    from toolkit.fit.triangulate import reprojection_rms, triangulate_keypoints

    rig = read_rig_any(DEMO / "calibration" / "Calib.qca.txt")
    body = [MEDIAPIPE_NAMES.index(n) for n in ("left_shoulder", "right_shoulder", "left_elbow", "right_elbow",
                                                "left_hip", "right_hip", "left_knee", "right_knee",
                                                "left_ankle", "right_ankle")]
    pairs = mirror_pairs([MEDIAPIPE_NAMES[i] for i in body])
    with MediaPipePose() as det:
        for frame in (10, 60):
            kps = [det.detect(read_video_frame(DEMO / "videos" / f"{cam.name}.mp4", frame)) for cam in rig]
            uv = np.stack([k.uv[body] for k in kps])
            conf = np.stack([k.confidence[body] for k in kps])
            tri = triangulate_keypoints(list(rig), uv, conf, mirror=pairs)
            assert np.isfinite(tri.points).all()
            # the person stands in the capture volume, above the floor
            assert 0.0 < tri.points[:, 2].min() and tri.points[:, 2].max() < 2.0
            assert np.nanmax(reprojection_rms(tri)) < 20.0

"""The Pose2Sim demo's real footage through the commands alone (issues 14 and 15).

``rig convert`` of the Qualisys calibration with the sizes from the footage, ``ingest`` of
three frames of the four videos with silhouettes from MediaPipe's person segmentation
cleaned to the person at the keypoints (the demo has no clean plate), then ``keypoints``,
which reports how the joints triangulate through the imported rig. The figure over the
whole take (100 frames) is in the README; three frames keep the test short. Skips without
the data or the keypoints extra.
"""

import re
from pathlib import Path

import numpy as np
import pytest

from ingest.keypoints.mediapipe_pose import mediapipe_available
from ingest.take import Take
from studiocap.cli import main

DEMO = Path(__file__).resolve().parents[2].parent / "shared" / "data" / "pose2sim-demo"

pytestmark = [
    pytest.mark.slow,  # a long file (the real footage's masks and keypoints): scheduled first (tests/conftest.py)
    pytest.mark.skipif(not DEMO.is_dir(), reason=f"the Pose2Sim demo footage is absent ({DEMO})"),
    pytest.mark.skipif("not mediapipe_available()", reason="mediapipe (the keypoints extra) is not installed"),
]


@pytest.fixture(scope="module")
def demo_take(tmp_path_factory):
    root = tmp_path_factory.mktemp("pose2sim")
    assert main(["rig", "convert", str(DEMO / "calibration" / "Calib.qca.txt"), str(root / "rig.toml"),
                 "--sizes-from", str(DEMO / "videos")]) == 0
    assert main(["ingest", str(DEMO / "videos"), "--rig", str(root / "rig.toml"), "--out", str(root / "take"),
                 "--frames", "30:33", "--background", "segment", "--person", "keypoints", "--quiet"]) == 0
    return root


def test_segmented_masks_cleaned_at_the_keypoints_hold_one_person(demo_take):
    take = Take.open(demo_take / "take")
    assert take.frames == 3 and list(take.cameras) == ["cam01", "cam02", "cam03", "cam04"]
    for cam in take.cameras:
        m = take.mask(cam, 1)
        assert m is not None
        share = float(np.count_nonzero(m)) / m.size
        # one standing person in a portrait 1080/1088 x 1920 view: a few per cent of the image
        assert 0.01 < share < 0.25, (cam, share)
        rows = np.flatnonzero(m.any(axis=1))
        assert rows[-1] - rows[0] > 0.3 * m.shape[0], cam  # head to feet, not a fragment


def test_keypoints_report_the_reprojection_through_the_imported_rig(demo_take, capsys):
    assert main(["keypoints", str(demo_take / "take"), "--out", str(demo_take / "kp"), "--quiet"]) == 0
    out = capsys.readouterr().out
    hit = re.search(r"triangulate with ([0-9.]+) px RMS reprojection over (\d+) detections \(([^)]*)\)", out)
    assert hit, out
    rms, n = float(hit.group(1)), int(hit.group(2))
    per_cam = dict(part.rsplit(" ", 1) for part in hit.group(3).split(", "))
    assert sorted(per_cam) == ["cam01", "cam02", "cam03", "cam04"]
    # 100 frames give 9.8 px (README); three frames vary by a pixel or two around it
    assert 3.0 < rms < 13.0 and n > 3 * 13 * 2
    assert "sync not checked" in out  # three frames are too few to judge the sync

"""examples/keypoints_triangulate.py on a small simulated take, from a keypoint folder made of
the truth (always) and from MediaPipe (when the keypoints extra is installed)."""

import importlib.util
import json
from pathlib import Path

import numpy as np
import pytest

from ingest.keypoints import COCO_NAMES, Keypoints2D, frame_path, write_names, write_openpose_frame
from ingest.keypoints.mediapipe_pose import mediapipe_available

ROOT = Path(__file__).resolve().parents[2]


def _example():
    spec = importlib.util.spec_from_file_location("keypoints_triangulate", ROOT / "examples" / "keypoints_triangulate.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


@pytest.fixture(scope="module")
def session(keypoint_session):
    return keypoint_session  # tests/conftest.py: the template actor, 8 cameras at 384 px, 2 frames


def test_example_from_a_keypoint_folder(session, tmp_path):
    from ingest.take import Take

    take = Take.open(session / "take")
    truth = json.loads((session / "truth" / "poses.json").read_text())
    J = truth["joints"]
    coco_joint = {"left_shoulder": "shoulder_l", "right_shoulder": "shoulder_r", "left_elbow": "elbow_l",
                  "right_elbow": "elbow_r", "left_wrist": "wrist_l", "right_wrist": "wrist_r", "left_hip": "hip_l",
                  "right_hip": "hip_r", "left_knee": "knee_l", "right_knee": "knee_r", "left_ankle": "ankle_l",
                  "right_ankle": "ankle_r", "left_ear": "head", "right_ear": "head", "nose": "head",
                  "left_eye": "head", "right_eye": "head"}
    kdir = tmp_path / "kp"
    write_names(kdir, COCO_NAMES)
    for fr in truth["frames"][:2]:
        P = np.asarray(fr["positions"])[[J.index(coco_joint[n]) for n in COCO_NAMES]]
        for cam in take.rig:
            write_openpose_frame(frame_path(kdir, cam.name, fr["frame"]), [Keypoints2D(cam.project(P), np.ones(17))])
    out = tmp_path / "out"
    recs = _example().main([str(session / "take"), "--out", str(out), "--keypoints", str(kdir)])
    assert len(recs) == 2
    assert max(recs[0]["reprojection_px"].values()) < 0.5
    true_root = np.asarray(truth["frames"][0]["positions"])[0]
    assert np.linalg.norm(np.asarray(recs[0]["position_m"][:2]) - true_root[:2]) < 0.05
    doc = json.loads((out / "keypoints3d.json").read_text())
    assert doc["format"] == "studiocap-keypoints3d/1" and len(doc["frames"]) == 2


@pytest.mark.skipif("not mediapipe_available()", reason="mediapipe (the keypoints extra) is not installed")
def test_example_with_mediapipe(session, tmp_path):
    recs = _example().main([str(session / "take"), "--out", str(tmp_path / "out"), "--frames", "1"])
    assert len(recs) == 1 and "position_m" in recs[0]
    assert max(recs[0]["reprojection_px"].values()) < 15.0

"""``reconstruct`` with 2D keypoints (issue 14) on a tiny synthetic take: keypoints read from
an OpenPose-style folder, keypoints3d.json, the init pose detected, the pictures, the warnings."""

import json

import numpy as np
import pytest

from ingest.keypoints import COCO_NAMES, Keypoints2D, write_names, write_openpose_frame
from ingest.keypoints.openpose import frame_path
from ingest.take import Take
from studiocap.reconstruct import reconstruct_take
from studiocap.take_keypoints import gather_keypoints, keypoint_warnings
from ingest.keypoints import OpenPoseFolder
from toolkit.body.skeleton import JOINT_NAMES
from toolkit.fit.keypoints3d_file import read_keypoints3d

from .test_reconstruct import TINY, write_take

pytestmark = pytest.mark.slow  # a long end-to-end file: scheduled first (tests/conftest.py)

_COCO_JOINT = {"left_shoulder": "shoulder_l", "right_shoulder": "shoulder_r", "left_elbow": "elbow_l",
               "right_elbow": "elbow_r", "left_wrist": "wrist_l", "right_wrist": "wrist_r", "left_hip": "hip_l",
               "right_hip": "hip_r", "left_knee": "knee_l", "right_knee": "knee_r", "left_ankle": "ankle_l",
               "right_ankle": "ankle_r"}


def write_keypoints(folder, take_dir, model, shape, poses, *, bad_camera=None):
    """COCO keypoints projected from the true joints (ears, eyes, nose at the head centre)."""
    tk = Take.open(take_dir)
    write_names(folder, COCO_NAMES)
    for i, p in enumerate(poses):
        J = model.evaluate(shape, p).joints
        X = np.array([J[JOINT_NAMES.index(_COCO_JOINT.get(n, "head"))] for n in COCO_NAMES])
        for c in tk.rig:
            uv = c.project(X)
            if c.name == bad_camera:
                uv = uv + 40.0
            write_openpose_frame(frame_path(folder, c.name, i), [Keypoints2D(uv, np.full(len(uv), 0.9))])


@pytest.fixture(scope="module")
def kp_take(keypoint_take_run):
    """The 3-frame take with keypoints from its true joints (tests/conftest.py), and its
    reconstruction from them (``out/``, no refinement, overlays) with the quick fit of
    examples/reconstruct_from_any_pose.py (that example's run, once for the suite)."""
    root, model, shape, poses, _ = keypoint_take_run
    return root, model, shape, poses


def test_reconstruct_with_keypoints_writes_keypoints3d_and_detects_the_init_pose(keypoint_take_run):
    root, model, shape, poses, stdout = keypoint_take_run
    out = root / "out"
    fit_to = next(line for line in stdout.splitlines() if line.startswith("fitted to "))  # res.fit_to
    assert "keypoints read from" in fit_to
    doc = read_keypoints3d(out / "keypoints3d.json")
    assert [f.frame for f in doc.frames] == [0, 1, 2] and len(doc.names) == 13
    truth = np.array([model.evaluate(shape, p).joints for p in poses])
    head = JOINT_NAMES.index("shoulder_l")
    assert np.linalg.norm(doc.frames[0].points[1] - truth[0, head]) < 0.01
    rep = json.loads((out / "report.json").read_text())
    assert rep["keypoints_used"] and rep["init_pose_detected"] is True
    assert rep["init_frames_used"] == [0]
    assert rep["frames"][0]["keypoint_model_px"]["c0"] < 10
    assert (out / "overlays" / "keypoints" / "c0" / "000000.png").is_file()
    html = (out / "report.html").read_text()
    assert "overlays/keypoints/c0/000000.png" in html and "keypoints read from" in html
    fitted = json.loads((out / "poses.json").read_text())
    P = np.array([f["positions"] for f in fitted["frames"]])
    assert np.mean(np.linalg.norm(P - truth, axis=2)) < 0.05


def test_silhouettes_alone_say_so_and_warn_without_init_frames(tmp_path):
    res = reconstruct_take(_no_init_take(tmp_path), tmp_path / "out", refine=False, config=TINY, frame_range=(0, 1))
    assert res.fit_to.startswith("silhouettes alone")
    assert any("no init frames" in w for w in res.warnings)
    assert not (tmp_path / "out" / "keypoints3d.json").exists()


def _no_init_take(tmp_path):
    d = tmp_path / "take"
    write_take(d, n=1)
    t = d / "take.toml"
    text = t.read_text()
    a = text.index("init_frames")
    t.write_text(text[:a] + "init_frames = []\n" + text[text.index("]", a) + 1:].lstrip("\n"))
    return d


def test_a_camera_whose_keypoints_disagree_is_named(tmp_path, kp_take):
    root, model, shape, poses = kp_take
    write_keypoints(tmp_path / "kp", root / "take", model, shape, poses, bad_camera="c3")
    tk = Take.open(root / "take")
    kps = gather_keypoints(tk, OpenPoseFolder(tmp_path / "kp"), [0, 1, 2])
    warn = keypoint_warnings(kps)
    assert any(w.startswith("camera c3:") for w in warn), warn
    assert not any(w.startswith("camera c0:") for w in warn)
    assert kps.n_joints(0) == 13 and np.all(kps.conf[:, 3] == 0)


def test_a_camera_with_many_rejected_but_agreeing_detections_is_not_blamed_on_its_calibration():
    from types import SimpleNamespace

    n = 4
    kps = SimpleNamespace(camera_names=[f"c{i}" for i in range(n)], detected_uv=np.full((3, n, 13, 2), np.nan),
                          frames=np.arange(3), n_joints=lambda f: 13,
                          outlier_fraction=np.array([0.05, 0.04, 0.30, 0.05]),
                          reprojection_px=np.array([[3.0, 3.2, 2.5, 3.4]] * 3))
    (w,) = keypoint_warnings(kps)
    assert w.startswith("camera c2: 30 % of its keypoint detections were rejected") and "reproject as well" in w
    assert "the detector may lose the person in this view" in w
    kps.reprojection_px = np.array([[3.0, 3.2, 9.5, 3.4]] * 3)
    (w,) = keypoint_warnings(kps)
    assert "its keypoints disagree with the other cameras" in w and "calibration" in w

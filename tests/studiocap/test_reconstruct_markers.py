"""``reconstruct --keypoint-markers`` (issue 14): a detector whose hips sit above the joints
on a tiny synthetic take; the offsets estimated after the skeleton adaptation reach the report."""

import dataclasses
import json

import numpy as np
import pytest

from ingest.keypoints import COCO_NAMES, Keypoints2D, write_names, write_openpose_frame
from ingest.keypoints.openpose import frame_path
from ingest.take import Take
from studiocap.cli import build_parser
from studiocap.reconstruct import reconstruct_take
from toolkit.body.skeleton import JOINT_NAMES
from toolkit.fit.landmarks import KEYPOINT_JOINTS

from .test_reconstruct import TINY, write_take

pytestmark = pytest.mark.slow  # an end-to-end fit: scheduled first (tests/conftest.py)

_COCO_JOINT = {"left_shoulder": "shoulder_l", "right_shoulder": "shoulder_r", "left_elbow": "elbow_l",
               "right_elbow": "elbow_r", "left_wrist": "wrist_l", "right_wrist": "wrist_r", "left_hip": "hip_l",
               "right_hip": "hip_r", "left_knee": "knee_l", "right_knee": "knee_r", "left_ankle": "ankle_l",
               "right_ankle": "ankle_r"}
HIP_UP_M = 0.04  # the detector's hips 4 cm above the joints (the actor stands upright)


def test_the_markers_find_a_detector_s_high_hips_and_reach_the_report(tmp_path):
    model, shape, poses = write_take(tmp_path / "take")
    tk = Take.open(tmp_path / "take")
    write_names(tmp_path / "kp", COCO_NAMES)
    for i, p in enumerate(poses):
        J = model.evaluate(shape, p).joints
        X = np.array([J[JOINT_NAMES.index(_COCO_JOINT.get(n, "head"))] for n in COCO_NAMES])
        X[[COCO_NAMES.index("left_hip"), COCO_NAMES.index("right_hip")], 2] += HIP_UP_M
        for c in tk.rig:
            write_openpose_frame(frame_path(tmp_path / "kp", c.name, i), [Keypoints2D(c.project(X), np.full(len(X), 0.9))])
    cfg = dataclasses.replace(TINY, keypoint_markers=True)
    # The offsets come from the skeleton adaptation's frames (the take's init frame 0, before
    # any tracking), so fitting frame 0 alone gives the same offsets as fitting all 3 frames
    # (measured: equal to the 0.1 mm the report keeps) for about half the CPU.
    reconstruct_take(tmp_path / "take", tmp_path / "out", refine=False, config=cfg, keypoints=tmp_path / "kp",
                     frame_range=(0, 1))
    rep = json.loads((tmp_path / "out" / "report.json").read_text())
    o = np.array(rep["keypoint_marker_offsets_mm"])
    assert o.shape == (13, 3) and rep["config"]["keypoint_markers"] is True
    hips = [KEYPOINT_JOINTS.index("hip_l"), KEYPOINT_JOINTS.index("hip_r")]
    knees = [KEYPOINT_JOINTS.index("knee_l"), KEYPOINT_JOINTS.index("knee_r")]
    # At 96 px the fit itself places the body a pixel or so off (here the legs' joints
    # 1-2 cm high, pulled by the hips' keypoints): the hips' markers sit clearly above
    # the knees' all the same; the mirror images agree.
    assert np.all(o[hips, 2] - o[knees, 2] > 0.3 * 1000 * HIP_UP_M)
    assert np.all(np.abs(o) < 1000 * HIP_UP_M)
    np.testing.assert_allclose(o[hips[0]], o[hips[1]] * [-1, 1, 1])

def test_without_the_option_no_offsets_are_estimated_and_the_flag_parses():
    args = build_parser().parse_args(["reconstruct", "t", "--out", "o", "--keypoint-markers"])
    assert args.keypoint_markers is True
    assert build_parser().parse_args(["reconstruct", "t", "--out", "o", "--no-keypoint-markers"]).keypoint_markers is False
    assert build_parser().parse_args(["reconstruct", "t", "--out", "o"]).keypoint_markers is None
    assert TINY.keypoint_markers is False

"""Tests of studiocap.export.keypoints3d: EasyMocap-style per-frame 3D keypoints."""

from __future__ import annotations

import json

import numpy as np
import pytest

from studiocap.export.keypoints3d import BODY25_NAMES, read_keypoints3d, write_keypoints3d
from toolkit.body import JOINT_NAMES

from .conftest import FRAMES


def test_round_trip_and_body25_mapping(perf, tmp_path):
    write_keypoints3d(perf, tmp_path / "kp")
    frames, P = read_keypoints3d(tmp_path / "kp")
    assert frames.tolist() == list(range(FRAMES)) and P.shape == (FRAMES, 25, 4)
    J = perf.joints
    for b25, ours in (("right_shoulder", "shoulder_r"), ("left_knee", "knee_l"), ("left_wrist", "wrist_l"), ("right_ankle", "ankle_r")):
        assert np.abs(P[:, BODY25_NAMES.index(b25), :3] - J[:, JOINT_NAMES.index(ours)]).max() < 1e-6
    mid = 0.5 * (J[:, JOINT_NAMES.index("hip_l")] + J[:, JOINT_NAMES.index("hip_r")])
    assert np.abs(P[:, BODY25_NAMES.index("mid_hip"), :3] - mid).max() < 1e-6
    conf = P[0, :, 3]
    assert conf.sum() == 14  # 12 limb joints + MidHip + Neck; the head centre is no BODY_25 point
    assert np.all(P[:, BODY25_NAMES.index("nose")] == 0)


def test_easymocap_layout(perf, tmp_path):
    write_keypoints3d(perf, tmp_path / "kp")
    doc = json.loads((tmp_path / "kp" / "000000.json").read_text())
    assert isinstance(doc, list) and doc[0]["id"] == 0 and len(doc[0]["keypoints3d"]) == 25


def test_empty_and_bad_folder(tmp_path):
    with pytest.raises(ValueError, match="no keypoints3d JSON files"):
        read_keypoints3d(tmp_path)
    (tmp_path / "000000.json").write_text("{}")
    with pytest.raises(ValueError, match="not an EasyMocap keypoints3d file"):
        read_keypoints3d(tmp_path)

"""``studiocap keypoints TAKE --out DIR``: OpenPose-style folder, names.json, errors in one line."""

import json

import pytest

from ingest.keypoints import MEDIAPIPE_NAMES, OpenPoseFolder
from ingest.keypoints.mediapipe_pose import mediapipe_available
from studiocap.cli import COMMANDS, main


def test_registered():
    assert "keypoints" in COMMANDS


def test_bad_take_is_one_line_exit_2(tmp_path, capsys):
    assert main(["keypoints", str(tmp_path / "nope"), "--out", str(tmp_path / "k")]) == 2
    err = capsys.readouterr().err
    assert "Traceback" not in err
    assert len(err.strip().splitlines()) == 1 and "nope" in err


@pytest.mark.skipif("not mediapipe_available()", reason="mediapipe (the keypoints extra) is not installed")
def test_writes_the_keypoint_folder(keypoint_session, tmp_path, capsys):
    sim = keypoint_session  # tests/conftest.py: the template actor, 8 cameras at 384 px, 2 frames
    out = tmp_path / "kp"
    assert main(["keypoints", str(sim / "take"), "--out", str(out), "--cameras", "c0,c1", "--frames", "0:2", "--tracking"]) == 0
    assert "a person in" in capsys.readouterr().out
    assert json.loads((out / "names.json").read_text())["names"] == list(MEDIAPIPE_NAMES)
    src = OpenPoseFolder(out)
    assert src.cameras == ["c0", "c1"] and src.frames("c0") == [0, 1]
    kp = src.keypoints("c1", 1)
    assert kp is not None and kp.uv.shape == (33, 2) and (kp.confidence > 0.5).sum() > 20

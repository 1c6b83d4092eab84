"""examples/reconstruct_from_any_pose.py on a tiny synthetic take with keypoints made of the
truth. The example's run (``--quick``) is made once for the suite (``keypoint_take_run`` in
tests/conftest.py); tests/studiocap/test_reconstruct_keypoints.py checks its outputs further."""

import json

import pytest

pytestmark = pytest.mark.slow  # a long end-to-end file: scheduled first (tests/conftest.py)


def test_example_runs_from_a_keypoint_folder(keypoint_take_run):
    root, _, _, _, out = keypoint_take_run
    assert "keypoints read from" in out and "frame 1: yaw" in out
    rep = json.loads((root / "out" / "report.json").read_text())  # what main() returns
    assert rep["keypoints_used"] and (root / "out" / "keypoints3d.json").is_file()

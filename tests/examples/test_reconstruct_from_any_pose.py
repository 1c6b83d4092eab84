"""examples/reconstruct_from_any_pose.py on a tiny synthetic take with keypoints made of the truth."""

import importlib.util
from pathlib import Path

import pytest

from tests.studiocap.test_reconstruct import write_take
from tests.studiocap.test_reconstruct_keypoints import write_keypoints

pytestmark = pytest.mark.slow  # a long end-to-end file: scheduled first (tests/conftest.py)

ROOT = Path(__file__).resolve().parents[2]


def test_example_runs_from_a_keypoint_folder(tmp_path, capsys):
    spec = importlib.util.spec_from_file_location("ex", ROOT / "examples" / "reconstruct_from_any_pose.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    model, shape, poses = write_take(tmp_path / "take", n=2)
    write_keypoints(tmp_path / "kp", tmp_path / "take", model, shape, poses)
    rep = mod.main([str(tmp_path / "take"), "--out", str(tmp_path / "out"), "--keypoints", str(tmp_path / "kp"),
                    "--quick"])
    out = capsys.readouterr().out
    assert "keypoints read from" in out and "frame 1: yaw" in out
    assert rep["keypoints_used"] and (tmp_path / "out" / "keypoints3d.json").is_file()

"""Tests of toolkit.fit.keypoints3d_file: ``keypoints3d.json`` written and read strictly."""

import json

import numpy as np
import pytest

from toolkit.fit.keypoints3d_file import Keypoints3DFrame, read_keypoints3d, write_keypoints3d
from toolkit.fit.landmarks import KEYPOINT_JOINTS


def test_keypoints3d_round_trip_is_strict_json(tmp_path):
    names = list(KEYPOINT_JOINTS)
    pts = np.random.default_rng(1).normal(size=(13, 3))
    pts[4] = np.nan
    frames = [Keypoints3DFrame(0, pts, np.linspace(0, 1, 13), {"c0": 1.23456, "c1": float("nan")}),
              Keypoints3DFrame(5, np.full((13, 3), np.nan), np.zeros(13), {})]
    path = write_keypoints3d(tmp_path / "keypoints3d.json", names, frames)
    doc = json.loads(path.read_text())
    assert doc["format"] == "studiocap-keypoints3d/1" and doc["frames"][0]["points"][4] is None
    assert doc["frames"][0]["reprojection_px"] == {"c0": 1.235} and len(doc["frames"][0]["points"][0]) == 4
    back = read_keypoints3d(path)
    assert back.names == tuple(names) and [f.frame for f in back.frames] == [0, 5]
    np.testing.assert_allclose(back.frames[0].points, pts, atol=1e-6)
    assert np.isnan(back.frames[1].points).all()


@pytest.mark.parametrize("text, match", [("{", "k.json: not valid JSON"), ('{"format": "studiocap-poses/1"}', "not a keypoints3d"),
                                         ('{"format": "studiocap-keypoints3d/2", "names": []}', "unknown version"),
                                         ('{"format": "studiocap-keypoints3d/1", "names": ["a"], "frames": [{"frame": 0, "points": []}]}',
                                          "malformed")])
def test_keypoints3d_reader_names_the_file(tmp_path, text, match):
    p = tmp_path / "k.json"
    p.write_text(text)
    with pytest.raises(ValueError, match=match):
        read_keypoints3d(p)


_HEAD = '{"format": "studiocap-keypoints3d/1", "names": ["a"], "frames": '


@pytest.mark.parametrize("frames, match", [
    ('[{"frame": 1.5, "points": [null]}]', "'frame' must be a whole number >= 0, got 1.5"),
    ('[{"frame": true, "points": [null]}]', "'frame' must be a whole number"),
    ('[{"frame": 2, "points": [null]}, {"frame": 2, "points": [null]}]', "frame 2 is listed twice"),
    ('[{"frame": 0, "points": [[1e300, 0, 0, 1]]}]', "point 0 must be <= 10000"),
    ('[{"frame": 0, "points": [[0, "x", 0, 1]]}]', "point 0 must be a number"),
    ('[{"frame": 0, "points": [[0, 0, 0, 7]]}]', "point 0 confidence must be <= 1"),
    ('[{"frame": 0, "points": [[0, 0]]}]', r"point 0 must be \[x, y, z\]"),
    ('[{"frame": 0, "points": [null], "reprojection_px": {"c0": -2}}]', "reprojection_px of c0 must be >= 0"),
])
def test_keypoints3d_values_are_checked_not_cast(tmp_path, frames, match):
    # found by fuzzing: a frame of 1.5 was read as 1, a point 1e300 m away was accepted
    p = tmp_path / "k.json"
    p.write_text(_HEAD + frames + "}")
    with pytest.raises(ValueError, match=rf"k.json: frames\[\d\] is malformed \(.*{match}"):
        read_keypoints3d(p)

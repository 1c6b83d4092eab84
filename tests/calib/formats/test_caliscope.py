"""caliscope camera_array.toml: the reference session, older layout, ignored and broken cameras."""

from __future__ import annotations

import numpy as np
import pytest

from calib.formats import check_rig_axes, guess_format
from calib.formats.caliscope import read_caliscope, write_caliscope
from studiocap.simulate.rig import studio_rig

OLD = """[cam_0]
port = 0
size = [640, 480]
matrix = [[500.0, 0.0, 320.0], [0.0, 500.0, 240.0], [0.0, 0.0, 1.0]]
distortions = [0.1, 0.0, 0.0, 0.0, 0.0]
rotation = [0.0, 0.0, 0.0]
translation = [0.0, 0.0, 0.0]
error = 0.3

[cam_3]
port = 3
ignore = true
size = [640, 480]
matrix = [[500.0, 0.0, 320.0], [0.0, 500.0, 240.0], [0.0, 0.0, 1.0]]
"""


def test_reference_session(caliscope_demo):
    rig = read_caliscope(caliscope_demo)
    assert guess_format(caliscope_demo) == "caliscope"
    assert rig.names == ["cam_0", "cam_1", "cam_2", "cam_3"]
    c1 = rig["cam_1"]  # the anchor camera, at the origin
    assert np.linalg.norm(c1.centre) < 0.01 and np.allclose(c1.R, np.eye(3), atol=0.01)
    assert rig["cam_0"].K[0, 0] == pytest.approx(894.5288733178912)
    assert rig.error_px == pytest.approx(np.mean([0.19, 0.469, 0.656, 0.276]))
    # the world is the anchor camera's frame (+Y down): flagged, not silently accepted
    assert [p.kind for p in check_rig_axes(rig)] == ["z_not_up"]


def test_round_trip_keeps_names_and_ids(tmp_path):
    rig = studio_rig(n_cameras=3, size=(640, 480))
    text = write_caliscope(rig, tmp_path / "camera_array.toml").read_text()
    assert "[cameras.0]" in text and "verified_resolutions" in text and "rotation_count = 0" in text
    back = read_caliscope(tmp_path / "camera_array.toml")
    assert back.names == rig.names
    for a, b in zip(rig, back):
        np.testing.assert_array_equal(b.R, a.R)
        np.testing.assert_array_equal(b.t, a.t)


def test_a_rig_without_an_error_comes_back_without_one(tmp_path):
    rig = studio_rig(size=(320, 240)).subset(["c0", "c1"])
    assert rig.error_px is None
    back = read_caliscope(write_caliscope(rig, tmp_path / "camera_array.toml"))
    assert back.error_px is None  # caliscope's file holds error = 0.0: not a perfect calibration


def test_older_layout_and_ignore(tmp_path):
    p = tmp_path / "config.toml"
    p.write_text(OLD)
    assert guess_format(p) == "caliscope"
    rig = read_caliscope(p)
    assert rig.names == ["cam_0"] and rig.error_px == pytest.approx(0.3)


@pytest.mark.parametrize(
    "edit, match",
    [
        (lambda s: s.replace("rotation = [0.0, 0.0, 0.0]\n", ""), r"\[cam_0\] lacks the extrinsics \(not yet calibrated\?\) 'rotation'"),
        (lambda s: s.replace("port = 0", "port = 0\nfisheye = true"), r"\[cam_0\] is a fisheye camera"),
        (lambda s: s.replace("[500.0, 0.0, 320.0]", "[500.0, 0.0]"), r"\[cam_0\] matrix must be 9 numbers"),
        (lambda s: s.replace("port = 0", 'port = "left"'), r"port = 'left' is not an integer"),
    ],
)
def test_broken(tmp_path, edit, match):
    p = tmp_path / "camera_array.toml"
    p.write_text(edit(OLD))
    with pytest.raises(ValueError, match=match) as exc:
        read_caliscope(p)
    assert str(p) in str(exc.value)

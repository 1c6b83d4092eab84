"""Every format round trip reprojects the same pixels; guessing; aniposelib agrees; bad paths."""

from __future__ import annotations

import numpy as np
import pytest

from calib.formats import FORMAT_NAMES, guess_format, guess_output_format, read_rig_any, write_rig_any
from studiocap.simulate.rig import studio_rig

# where each format is written (a file name or a folder), and what guess_format says of it
TARGETS = {
    "studiocap": "rig.toml",
    "anipose": "calibration.toml",
    "caliscope": "camera_array.toml",
    "easymocap": "emc",
    "opencv": "cams",
    "qualisys": "rig.qca.txt",
    "vicon": "rig.xcp",
    "opencap": "ocap",
    "biocv": "bcv",
}


def grid_pixels(rig_a, rig_b):
    """A 3D grid of the capture volume (20 cm steps) projected through both rigs, visible points only."""
    for a, b in zip(rig_a, rig_b, strict=True):
        X = visible_grid(a)
        yield a, b, a.project(X), b.project(X)


def visible_grid(cam):
    g = np.arange(-3.0, 3.01, 0.2)
    X = np.stack(np.meshgrid(g, g, np.arange(0.0, 2.51, 0.2), indexing="ij"), -1).reshape(-1, 3)
    X = X[(cam.depth(X) > 0.3) & cam.in_image(cam.project(X))]
    assert len(X) > 300
    return X


def max_pixel_difference(rig_a, rig_b) -> float:
    return max(float(np.abs(ua - ub).max()) for _, _, ua, ub in grid_pixels(rig_a, rig_b))


def _rigs(qualisys_demo):
    return {"studio": studio_rig(n_cameras=4, size=(800, 600)), "qualisys": read_rig_any(qualisys_demo)}


@pytest.mark.filterwarnings("ignore:camera .*Vicon's radial model")  # the demo's tangential terms
@pytest.mark.parametrize("fmt", FORMAT_NAMES)
def test_round_trip_same_pixels(tmp_path, qualisys_demo, fmt):
    for label, rig in _rigs(qualisys_demo).items():
        out = write_rig_any(rig, tmp_path / label / TARGETS[fmt], fmt)
        assert guess_format(out) == fmt
        back = read_rig_any(out)
        assert back.names == rig.names
        assert [c.size for c in back] == [c.size for c in rig]
        assert max_pixel_difference(rig, back) <= 0.01, (label, fmt)


@pytest.mark.filterwarnings("ignore:camera .*Vicon's radial model")
def test_chain_through_every_format(tmp_path, qualisys_demo):
    rig = read_rig_any(qualisys_demo)
    cur = rig
    for i, fmt in enumerate(FORMAT_NAMES * 2):
        cur = read_rig_any(write_rig_any(cur, tmp_path / str(i) / TARGETS[fmt], fmt))
    assert max_pixel_difference(rig, cur) <= 0.01


def test_aniposelib_reads_what_is_written(tmp_path, qualisys_demo):
    from aniposelib.cameras import CameraGroup

    rig = read_rig_any(qualisys_demo)
    for fmt in ("anipose", "studiocap"):
        group = CameraGroup.load(str(write_rig_any(rig, tmp_path / TARGETS[fmt], fmt)))
        assert group.get_names() == rig.names
        for i, cam in enumerate(rig):
            X = visible_grid(cam)
            np.testing.assert_allclose(group.cameras[i].project(X).reshape(-1, 2), cam.project(X), atol=0.01)


def test_guess_output_format():
    assert guess_output_format("x/Calib.qca.txt") == "qualisys"
    assert guess_output_format("camera_array.toml") == "caliscope"
    assert guess_output_format("calibration.toml") == "anipose"
    assert guess_output_format("out/rig.toml") == "studiocap"
    assert guess_output_format("out/intri.yml") == "easymocap"
    assert guess_output_format("cam0.xml") == "opencv"
    assert guess_output_format("x/Calib.xcp") == "vicon"
    assert guess_output_format("cam0.pickle") == "opencap"
    assert guess_output_format("00.calib") == "biocv"
    with pytest.raises(ValueError, match="cannot tell which rig format to write"):
        guess_output_format("out/folder")


def test_unknown_and_broken(tmp_path):
    with pytest.raises(ValueError, match="no such rig file or folder"):
        read_rig_any(tmp_path / "absent.toml")
    p = tmp_path / "notes.txt"
    p.write_text("hello")
    with pytest.raises(ValueError, match="notes.txt: cannot tell the rig format"):
        read_rig_any(p)
    p = tmp_path / "take.toml"
    p.write_text('[take]\nformat = "studiocap-take/1"\n')
    with pytest.raises(ValueError, match="take.toml: a TOML file that is no rig format"):
        read_rig_any(p)
    p.write_text("[cam_0\n")
    with pytest.raises(ValueError, match="take.toml: not valid TOML"):
        read_rig_any(p)
    with pytest.raises(ValueError, match="fmt must be one of"):
        read_rig_any(p, "optitrack")
    (tmp_path / "empty").mkdir()
    with pytest.raises(ValueError, match="empty: a folder with no rig files"):
        read_rig_any(tmp_path / "empty")
    rig = studio_rig(n_cameras=2, size=(64, 48))
    write_rig_any(rig, tmp_path / "d" / "rig.toml")
    assert guess_format(tmp_path / "d") == "studiocap"  # the folder stands for its one rig file
    assert read_rig_any(tmp_path / "d").names == rig.names
    write_rig_any(rig, tmp_path / "d" / "Calib.qca.txt")
    with pytest.raises(ValueError, match="d: a folder with several rig files; give one \\(rig.toml, Calib.qca.txt\\)"):
        read_rig_any(tmp_path / "d")
    with pytest.raises(TypeError, match="rig must be a Rig"):
        write_rig_any("rig", tmp_path / "rig.toml")


def test_optitrack_is_pointed_to_calibration_toml(tmp_path):
    p = tmp_path / "Calibration.cal"
    p.write_bytes(b"\x00\x01binary")
    with pytest.raises(ValueError, match="Calibration.cal: OptiTrack Motive calibrations are not read; write the "
                                         "cameras as a Pose2Sim calibration.toml"):
        read_rig_any(p)

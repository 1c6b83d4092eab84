"""FreeMoCap's *_camera_calibration.toml, read as anipose: both layouts to OpenCV's pixels, units
from the board, camera order, broken files."""

from __future__ import annotations

import numpy as np
import pytest
import tomli_w

from calib.formats import guess_format, read_rig_any


def _table(cam, name, *, unit=1000.0, **extra):
    return {"name": name, "size": list(cam.size), "matrix": cam.K.tolist(), "distortions": cam.dist.tolist(),
            "rotation": cam.rvec.tolist(), "translation": (cam.t * unit).tolist(), **extra}


def _write(path, doc):
    path.write_bytes(tomli_w.dumps(doc).encode())
    return path


def test_freemocap_1x_aniposelib_dump_in_mm(tmp_path, known_camera):
    # CameraGroup.dump plus FreeMoCap's metadata; the board's squares given in mm, so translations are mm
    doc = {"cam_0": _table(known_camera, "Camera_000_synchronized"), "cam_1": _table(known_camera, "Camera_001_synchronized"),
           "metadata": {"charuco_square_size": 39, "charuco_board_object": "CharucoBoardDataClass(...)",
                        "path_to_recorded_videos": "/x/synchronized_videos", "date_time_calibrated": "2023-10-16T11:59:27"}}
    p = _write(tmp_path / "recording_11_59_27_gmt-4_calibration_camera_calibration.toml", doc)
    assert guess_format(p) == "anipose"
    rig = read_rig_any(p)
    assert rig.names == ["Camera_000_synchronized", "Camera_001_synchronized"]
    np.testing.assert_allclose(rig[0].centre, known_camera.centre, atol=1e-9)  # mm -> m
    assert np.abs(rig[1].project(known_camera.X) - known_camera.uv).max() < 0.01


def test_square_size_in_metres_is_not_scaled(tmp_path, known_camera):
    doc = {"cam_0": _table(known_camera, "c0", unit=1.0), "metadata": {"charuco_square_size": 0.039}}
    rig = read_rig_any(_write(tmp_path / "calibration.toml", doc))
    assert np.abs(rig[0].project(known_camera.X) - known_camera.uv).max() < 0.01


def test_tables_named_by_camera(tmp_path, known_camera):
    # later FreeMoCap: [<camera id>] tables (id over name, index order), derived world pose, board in mm
    R = known_camera.R
    extra = {"world_orientation": R.T.tolist(), "world_position": (known_camera.centre * 1000).tolist()}
    doc = {"metadata": {"board": {"squares_x": 5, "squares_y": 3, "square_length_mm": 54.0}, "reprojection_error_px": 0.8},
           "cam_b": _table(known_camera, "cam_b", id="left", index=1, **extra),
           "cam_a": _table(known_camera, "cam_a", id="right", index=0, **extra)}
    p = _write(tmp_path / "take_camera_calibration.toml", doc)
    assert guess_format(p) == "anipose"
    rig = read_rig_any(p)
    assert rig.names == ["right", "left"] and rig.error_px == pytest.approx(0.8)
    for c in rig:
        assert np.abs(c.project(known_camera.X) - known_camera.uv).max() < 0.01


def test_broken_tables(tmp_path, known_camera, refused):
    t = _table(known_camera, "c0")
    del t["matrix"]
    p = _write(tmp_path / "take_camera_calibration.toml", {"c0": t, "metadata": {"charuco_square_size": 39}})
    refused(p, r"\[c0\] lacks the key 'matrix'")
    refused(_write(tmp_path / "two_camera_calibration.toml", {"c0": _table(known_camera, "../c0")}),
            "'../c0' is not a plain camera name")

"""OpenCap .pickle: a hand-made calibration to OpenCV's pixels, layouts, the upright board,
round trip, broken files and pickles that refer to anything but numpy arrays."""

from __future__ import annotations

import collections
import pickle

import cv2
import numpy as np
import pytest

from calib.formats import check_rig_axes, guess_format, read_rig_any
from calib.formats.opencap import read_opencap, write_opencap
from studiocap.simulate.rig import studio_rig


def _calibration(cam) -> dict:
    """OpenCap's dict (utilsChecker.calcIntrinsics / calcExtrinsics): board pose by solvePnP, mm."""
    return {"distortion": cam.dist.reshape(1, 5), "intrinsicMat": cam.K, "imageSize": np.array([[720.0], [1280.0]]),
            "rotation": cam.R, "translation": cam.t.reshape(3, 1) * 1000.0, "rotation_EulerAngles": cam.rvec.reshape(3, 1)}


def _write(path, obj, protocol=4):
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_bytes(pickle.dumps(obj, protocol=protocol))
    return path


@pytest.mark.parametrize("protocol", [2, 3, 4, 5])
def test_hand_made_pickle_gives_opencv_pixels(tmp_path, known_camera, protocol):
    p = _write(tmp_path / "cam00.pickle", _calibration(known_camera), protocol)
    assert guess_format(p) == "opencap"
    (c,) = read_rig_any(p)
    assert c.name == "cam00" and c.size == (1280, 720)  # imageSize is (height, width)
    np.testing.assert_allclose(c.centre, known_camera.centre, atol=1e-9)  # mm -> m
    assert np.abs(c.project(known_camera.X) - known_camera.uv).max() < 0.01


def test_rodrigues_only_and_layouts(tmp_path, known_camera):
    d = _calibration(known_camera)
    del d["rotation"]  # rotation_EulerAngles is the same rotation as a Rodrigues vector
    for cam in ("Cam1", "Cam0"):  # OpenCap's session: Videos/<Cam>/cameraIntrinsicsExtrinsics.pickle
        _write(tmp_path / "Videos" / cam / "cameraIntrinsicsExtrinsics.pickle", d)
    (tmp_path / "Videos" / "mappingCameras.yaml").write_text("Cam0: a\n")
    assert guess_format(tmp_path / "Videos") == "opencap"
    rig = read_rig_any(tmp_path / "Videos")
    assert rig.names == ["Cam0", "Cam1"]
    assert np.abs(rig["Cam1"].project(known_camera.X) - known_camera.uv).max() < 0.01
    for name in ("cam10", "cam2"):  # Pose2Sim's flat folder of camNN.pickle
        _write(tmp_path / "flat" / f"{name}.pickle", d)
    assert read_rig_any(tmp_path / "flat").names == ["cam2", "cam10"]


def test_upright_board_as_pose2sim(tmp_path, known_camera):
    # a camera level with an upright board: camera frame = board frame (x right, y down, z into the wall)
    # 3 m in front of the board, 0.5 m above its origin (board y is down)
    d = _calibration(known_camera) | {"rotation": np.eye(3), "translation": np.array([[0.0], [500.0], [3000.0]])}
    p = _write(tmp_path / "c.pickle", d)
    stored = read_opencap(p)
    np.testing.assert_allclose(stored[0].centre, [0.0, -0.5, -3.0], atol=1e-12)
    assert check_rig_axes(stored) != []  # the board's world is not +Z up
    turned = read_opencap(p, upright_board=True)
    assert check_rig_axes(turned) == []
    np.testing.assert_allclose(turned[0].centre, [0.0, 3.0, 0.5], atol=1e-12)  # Rz(pi) Rx(-pi/2) (0, -0.5, -3)
    X = np.random.default_rng(1).uniform(-1, 1, (20, 3))  # the same pixels for the turned world's points
    W = np.array([[-1.0, 0, 0], [0, 0, -1.0], [0, -1.0, 0]])
    np.testing.assert_allclose(turned[0].project(X @ W.T), stored[0].project(X), atol=1e-9)


def test_round_trip(tmp_path):
    rig = studio_rig(n_cameras=3, size=(640, 480))
    out = write_opencap(rig, tmp_path / "opencap")
    assert sorted(f.name for f in out.iterdir()) == ["c0.pickle", "c1.pickle", "c2.pickle"]
    raw = pickle.loads((out / "c0.pickle").read_bytes())  # OpenCap's keys and shapes, translation in mm
    assert raw["imageSize"].ravel().tolist() == [480.0, 640.0] and raw["distortion"].shape == (1, 5)
    np.testing.assert_allclose(raw["translation"].ravel(), rig[0].t * 1000)
    np.testing.assert_allclose(cv2.Rodrigues(raw["rotation_EulerAngles"])[0], raw["rotation"], atol=1e-12)
    back = read_rig_any(out)
    X = np.random.default_rng(0).uniform(-1, 1, (50, 3)) + [0, 0, 1]
    for a, b in zip(rig, back, strict=True):
        assert a.name == b.name and a.size == b.size
        assert np.abs(a.project(X) - b.project(X)).max() < 0.01
    with pytest.raises(ValueError, match="one OpenCap file holds one camera"):
        write_opencap(rig, tmp_path / "x.pickle")
    (tmp_path / "opencap" / "old.pickle").write_bytes(b"")
    with pytest.raises(ValueError, match="holds camera files not of this rig \\(old.pickle\\)"):
        write_opencap(rig, tmp_path / "opencap")


class _Runs:
    """A pickle that would create a file when loaded."""

    def __init__(self, marker):
        self.marker = marker

    def __reduce__(self):
        return (open, (str(self.marker), "w"))


@pytest.mark.parametrize(
    "make, match",
    [
        (lambda d, m: d | {"extra": _Runs(m)}, "refers to (io|builtins).open, which a calibration pickle never holds"),
        (lambda d, m: collections.OrderedDict(d), "refers to collections.OrderedDict"),
        (lambda d, m: {k: v for k, v in d.items() if k not in ("rotation", "rotation_EulerAngles")},
         "lacks 'rotation' \\(an intrinsics-only file is not a rig\\)"),
        (lambda d, m: {k: v for k, v in d.items() if k != "intrinsicMat"}, "lacks 'intrinsicMat'"),
        (lambda d, m: d | {"intrinsicMat": np.eye(2)}, "intrinsicMat must be 9 finite numbers, got shape \\(2, 2\\)"),
        (lambda d, m: d | {"translation": np.array([1.0, np.nan, 2.0])}, "translation must be 3 finite numbers"),
        (lambda d, m: d | {"imageSize": np.array([720.5, 1280.0])}, "imageSize 720.5 x 1280 \\(height, width\\)"),
        (lambda d, m: d | {"distortion": "none"}, "distortion is not an array of numbers"),
        (lambda d, m: [1, 2], "holds a list, not a dict"),
    ],
)
def test_broken_pickles(tmp_path, known_camera, refused, make, match):
    marker = tmp_path / "ran"
    refused(_write(tmp_path / "bad.pickle", make(_calibration(known_camera), marker)), match)
    assert not marker.exists()  # refused before anything was called


def test_not_a_pickle(tmp_path):
    p = tmp_path / "c.pickle"
    p.write_bytes(b"\x80\x04\x95\x05")  # truncated
    with pytest.raises(ValueError, match="c.pickle: not an OpenCap calibration pickle"):
        read_opencap(p)
    with pytest.raises(ValueError, match="no such OpenCap calibration file"):
        read_opencap(tmp_path / "absent.pickle")
    (tmp_path / "empty").mkdir()
    with pytest.raises(ValueError, match="no OpenCap calibration"):
        read_opencap(tmp_path / "empty")

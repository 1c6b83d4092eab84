"""OpenCV FileStorage camera files: key aliases, layouts, folders, writing, broken files."""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from calib.formats import guess_format, read_rig_any
from calib.formats.opencv import read_opencv, read_opencv_camera, write_opencv
from studiocap.simulate.rig import studio_rig

K = np.array([[800.0, 0, 320], [0, 810, 240], [0, 0, 1]])
RVEC = np.array([0.1, -0.2, 0.3])
T = np.array([0.5, -0.1, 3.0])


def _write(path, **items):
    fs = cv2.FileStorage(str(path), cv2.FILE_STORAGE_WRITE)
    for k, v in items.items():
        fs.write(k, v)
    fs.release()
    return path


def test_stereo_style_xml_aliases(tmp_path):
    p = _write(tmp_path / "left.xml", cameraMatrix=K, distCoeffs=np.array([[-0.1, 0.01, 0.001, 0.002]]),
               rvec=RVEC.reshape(3, 1), T=T.reshape(3, 1), imageSize=np.array([[640, 480]], dtype=np.int32))
    c = read_opencv_camera(p)
    assert c.name == "left" and c.size == (640, 480)
    np.testing.assert_allclose(c.K, K)
    np.testing.assert_allclose(c.dist, [-0.1, 0.01, 0.001, 0.002, 0.0])
    np.testing.assert_allclose(c.R, cv2.Rodrigues(RVEC)[0])
    np.testing.assert_allclose(c.t, T)


def test_yaml_with_extrinsics_matrix_and_name(tmp_path):
    R = cv2.Rodrigues(RVEC)[0]
    RT = np.vstack([np.hstack([R, T[:, None]]), [0, 0, 0, 1]])
    p = _write(tmp_path / "c.yaml", camera_name="side", image_width=640, image_height=480, K=K,
               D=np.array([0.1, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0]), RT=RT)
    c = read_opencv_camera(p)
    assert c.name == "side"
    np.testing.assert_allclose(c.R, R, atol=1e-15)
    np.testing.assert_allclose(c.dist, [0.1, 0, 0, 0, 0])  # trailing zero rational terms are fine


def test_folder_round_trip_and_skips(tmp_path):
    rig = studio_rig(n_cameras=3, size=(640, 480))
    for ext in ("yml", "xml", "json"):
        out = write_opencv(rig, tmp_path / ext, ext=ext)
        (out / "board.yml").write_text("%YAML:1.0\n---\nsquares: 5\n")  # not a camera: skipped
        assert guess_format(out) == "opencv"
        back = read_rig_any(out)
        assert back.names == rig.names
        for a, b in zip(rig, back):
            np.testing.assert_array_equal(b.K, a.K)
            np.testing.assert_allclose(b.R, a.R, rtol=0, atol=1e-15)
            np.testing.assert_array_equal(b.t, a.t)
    one = write_opencv(rig.subset(["c1"]), tmp_path / "single" / "c1.xml")
    assert one.is_file() and read_opencv(one).names == ["c1"]
    with pytest.raises(ValueError, match="one OpenCV file holds one camera; give a folder for 3 cameras"):
        write_opencv(rig, tmp_path / "all.yml")


def test_problems_name_the_file(tmp_path):
    p = _write(tmp_path / "intr.yml", camera_matrix=K, distortion_coefficients=np.zeros(5))
    with pytest.raises(ValueError, match="intr.yml: no extrinsics .* an intrinsics-only file is not a rig"):
        read_opencv_camera(p)
    p = _write(tmp_path / "rat.yml", K=K, D=np.array([0.1, 0, 0, 0, 0, 0.2, 0, 0]), rvec=RVEC, tvec=T)
    with pytest.raises(ValueError, match="rat.yml: D has 8 values: the terms after k3"):
        read_opencv_camera(p)
    p = _write(tmp_path / "bad.yml", K=np.eye(2), rvec=RVEC, tvec=T)
    with pytest.raises(ValueError, match="bad.yml: K must have 9 values"):
        read_opencv_camera(p)
    p = tmp_path / "junk.yml"
    p.write_text("{{{ not yaml ::: [")
    with pytest.raises(ValueError, match="junk.yml: not an OpenCV FileStorage file"):
        read_opencv_camera(p)
    p = _write(tmp_path / "nosize.yml", K=K, rvec=RVEC, tvec=T)
    with pytest.warns(UserWarning, match="nosize.yml: no image size: taken as 641x481"):
        assert read_opencv_camera(p).size == (641, 481)
    (tmp_path / "empty").mkdir()
    (tmp_path / "empty" / "notes.yml").write_text("%YAML:1.0\n---\na: 1\n")
    with pytest.raises(ValueError, match="empty: no OpenCV camera file"):
        read_opencv(tmp_path / "empty")
    with pytest.raises(ValueError, match="ext must be one of"):
        write_opencv(studio_rig(n_cameras=1), tmp_path / "x", ext="txt")


_CAMERA = """%YAML:1.0
---
K: !!opencv-matrix
   rows: 3
   cols: 3
   dt: d
   data: [ 800., 0., 320., 0., 810., 240., 0., 0., 1. ]
D: {dist}
rvec: [ 0.1, -0.2, 0.3 ]
tvec: [ 0.5, -0.1, 3.0 ]
image_width: {width}
image_height: 480
"""


@pytest.mark.parametrize("dist, width, problem", [
    ("!!opencv-matrix\n   rows: 5\n   dt: d\n   data: [ 0., 0., 0., 0., 0. ]", "640", "D is a malformed matrix .it lacks cols"),
    ("!!opencv-matrix\n   rows: 5\n   cols: 1\n   dt: d\n   data: [ 0., 0., 0. ]", "640", "D is a malformed matrix .its data do not match"),
    ("!!opencv-matrix\n   rows: 99999999\n   cols: 1\n   dt: d\n   data: [ 0. ]", "640", "D is a malformed matrix .dimensions 1e.08 x 1"),
    ("[ 0., zero, 0., 0., 0. ]", "640", r"D\[1\] must be a number"),
    ("[ 0., .nan, 0., 0., 0. ]", "640", r"D\[1\] must be finite"),
    ("[ 0., 0., 0., 0., 0. ]", ".inf", "image_width must be finite"),
    ("[ 0., 0., 0., 0., 0. ]", "wide", "image_width must be a number"),
])
def test_a_damaged_matrix_is_refused_naming_the_key(tmp_path, dist, width, problem):
    p = tmp_path / "cam.yml"
    p.write_text(_CAMERA.format(dist=dist, width=width))
    with pytest.raises(ValueError, match=f"cam.yml: {problem}"):
        read_opencv_camera(p)


def test_a_matrix_without_cols_never_reaches_opencv_s_matrix_reader(tmp_path):
    # OpenCV 5.1's FileNode.mat() writes past its buffer for an opencv-matrix without
    # `cols` (glibc then aborts the process a few reads later: measured with the fuzzing
    # of tests/test_fuzz_readers.py). The reader reads matrices node by node instead; in a
    # fresh interpreter with glibc's heap checks on, 200 reads of such a file end normally.
    import os
    import subprocess
    import sys

    p = tmp_path / "nocols.yml"
    p.write_text(_CAMERA.format(dist="!!opencv-matrix\n   rows: 5\n   dt: d\n   data: [ 0., 0., 0., 0., 0. ]",
                                width="640"))
    code = ("import sys\nfrom calib.formats.opencv import read_opencv_camera\nfor _ in range(200):\n"
            "    try:\n        read_opencv_camera(sys.argv[1])\n    except ValueError:\n        pass\n"
            "    junk = [bytearray(64) for _ in range(2000)]\nprint('done')\n")
    env = dict(os.environ, MALLOC_CHECK_="3", PYTHONMALLOC="malloc")
    run = subprocess.run([sys.executable, "-c", code, str(p)], capture_output=True, text=True, env=env, timeout=120)
    assert run.returncode == 0 and run.stdout.strip() == "done", run.stderr[-500:]

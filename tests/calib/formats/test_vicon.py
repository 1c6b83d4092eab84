"""Vicon .xcp: hand-made cameras to OpenCV's pixels (Vicon's own distortion model solved by
hand), video cameras only, round trip, broken files."""

from __future__ import annotations

import warnings

import cv2
import numpy as np
import pytest

from calib.formats import guess_format, read_rig_any
from calib.formats.vicon import opencv_from_vicon, read_vicon, write_vicon
from studiocap.simulate.rig import studio_rig
from toolkit.camera import Camera, Rig

CAMERA = """<Camera DEVICEID="{id}" DISPLAY_TYPE="{display}" PIXEL_ASPECT_RATIO="{aspect}" SENSOR_SIZE="1280 720"
 SKEW="0" TYPE="{type}" USERID="1"><KeyFrames><KeyFrame FOCAL_LENGTH="1000" FRAME="0" IMAGE_ERROR="0.25"
 ORIENTATION="{q}" POSITION="{pos}" PRINCIPAL_POINT="641.5 357.25" VICON_RADIAL2="{radial}" WORLD_ERROR="0.3"/>
 </KeyFrames></Camera>"""


def _camera(**kw) -> str:
    args = {"id": "2107978", "display": "Vue", "type": "VideoInputDevice", "aspect": "1", "q": "1 0 0 0",
            "pos": "1000 -2000 1500", "radial": "ThirdOrderRadial 641.5 357.25 0 0 0"}
    return CAMERA.format(**(args | kw))


def _xcp(tmp_path, *cameras, name="calib.xcp"):
    p = tmp_path / name
    p.write_text('<?xml version="1.0" encoding="UTF-8"?>\n<Cameras VERSION="1.0">' + "".join(cameras) + "</Cameras>")
    return p


def _quaternion(rvec) -> str:
    """x y z w of the rotation ``rvec`` (axis times angle), worked out by hand: (n sin(a/2), cos(a/2))."""
    a = np.linalg.norm(rvec)
    return " ".join(repr(float(v)) for v in (*(np.asarray(rvec) / a * np.sin(a / 2)), np.cos(a / 2)))


def test_looking_down(tmp_path):
    (c,) = read_vicon(_xcp(tmp_path, _camera()))
    # q = (1, 0, 0, 0): half a turn about x, world -> camera: the camera looks along world -Z
    np.testing.assert_allclose(c.R, np.diag([1.0, -1.0, -1.0]), atol=1e-15)
    np.testing.assert_allclose(c.centre, [1.0, -2.0, 1.5])  # mm -> m
    np.testing.assert_allclose(c.project([[1.0, -2.0, 0.0]]), [[641.5, 357.25]])
    assert c.name == "2107978" and c.size == (1280, 720)


def test_orientation_and_aspect_give_opencv_pixels(tmp_path, known_camera):
    kc = known_camera
    q, pos = _quaternion(kc.rvec), " ".join(repr(float(v)) for v in kc.centre * 1000)
    p = _xcp(tmp_path, _camera(q=q, pos=pos, aspect="1.004"))
    assert guess_format(p) == "vicon"
    (c,) = read_rig_any(p)
    K = np.array([[1000.0, 0, 641.5], [0, 1000 / 1.004, 357.25], [0, 0, 1]])  # fy = f / PIXEL_ASPECT_RATIO
    uv = cv2.projectPoints(kc.X.reshape(-1, 1, 3), kc.rvec, kc.t, K, np.zeros(5))[0].reshape(-1, 2)
    assert np.abs(c.project(kc.X) - uv).max() < 0.01


def _vicon_distorted(uv_u, centre, w):
    """Measured pixels whose Vicon correction c + (1 + w0 r^2 + w1 r^4 + w2 r^6)(p - c) is ``uv_u``
    (r in pixels of the measured point), by fixed-point iteration."""
    p = uv_u.copy()
    for _ in range(200):
        r2 = ((p - centre) ** 2).sum(axis=1, keepdims=True)
        p = centre + (uv_u - centre) / (1 + w[0] * r2 + w[1] * r2 ** 2 + w[2] * r2 ** 3)
    return p


@pytest.mark.parametrize(
    "centre, w, tol",
    [
        ((641.5, 357.25), (-4e-8, 3e-14, -1e-20), 0.01),  # about the principal point: 25 px in the corners
        ((644.0, 355.0), (-4e-8, 0.0, 0.0), None),  # 3.6 px off it: OpenCV's model can only approach it
    ],
)
def test_vicon_distortion_gives_its_pixels(tmp_path, known_camera, centre, w, tol):
    kc, centre, w = known_camera, np.array(centre), np.array(w)
    p = _xcp(tmp_path, _camera(q=_quaternion(kc.rvec), pos=" ".join(str(float(v)) for v in kc.centre * 1000),
                               radial=f"ThirdOrderRadial {centre[0]} {centre[1]} {w[0]} {w[1]} {w[2]}"))
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # the fit is within 0.05 px: no warning
        (c,) = read_vicon(p)
    K = np.array([[1000.0, 0, 641.5], [0, 1000, 357.25], [0, 0, 1]])
    uv_u = cv2.projectPoints(kc.X.reshape(-1, 1, 3), kc.rvec, kc.t, K, np.zeros(5))[0].reshape(-1, 2)
    uv = _vicon_distorted(uv_u, centre, w)
    assert np.abs(uv - uv_u).max() > 5  # the distortion matters
    worst = opencv_from_vicon(K, (1280, 720), centre, w)[1]  # the fit's own bound over the image
    assert np.abs(c.project(kc.X) - uv).max() <= (tol or worst) and worst < 0.05


def test_video_cameras_only(tmp_path):
    p = _xcp(tmp_path, _camera(id="vantage1", display="Vantage V8", type="Vantage"),
             _camera(id="vue1"), '<Camera DEVICEID="vue2" TYPE="VideoInputDevice" SENSOR_SIZE="1920 1080"/>')
    assert read_vicon(p).names == ["vue1"]  # the marker camera and the uncalibrated camera are skipped
    assert read_vicon(p, cameras="all").names == ["vantage1", "vue1"]
    assert read_vicon(p).error_px == pytest.approx(0.25)
    with pytest.raises(ValueError, match="cameras must be one of"):
        read_vicon(p, cameras="optical")


@pytest.mark.filterwarnings("ignore:camera .*Vicon's radial model")
def test_round_trip(tmp_path, known_camera):
    kc = known_camera
    tangential = Rig(cameras=(Camera(name="t", size=kc.size, K=kc.K, dist=kc.dist, R=kc.R, t=kc.t),))
    for rig in (studio_rig(n_cameras=3, size=(640, 480)), tangential):
        back = read_rig_any(write_vicon(rig, tmp_path / "sub" / "rig.xcp"))
        X = np.random.default_rng(0).uniform(-1, 1, (50, 3)) + [0, 0, 1]
        for a, b in zip(rig, back, strict=True):
            assert a.name == b.name and a.size == b.size
            X = kc.X if a.name == "t" else X
            assert np.abs(a.project(X) - b.project(X)).max() < 0.01


def test_writer_warns_and_edited_radial_wins(tmp_path, known_camera):
    kc = known_camera
    rig = Rig(cameras=(Camera(name="t", size=kc.size, K=kc.K, dist=kc.dist, R=kc.R, t=kc.t),))
    with pytest.warns(UserWarning, match="camera 't': Vicon's radial model matches its distortion within"):
        p = write_vicon(rig, tmp_path / "rig.xcp")
    text = p.read_text()
    start = text.index('VICON_RADIAL2="') + len('VICON_RADIAL2="')
    p.write_text(text[:start] + "ThirdOrderRadial 641.5 357.25 0 0 0" + text[text.index('"', start):])
    with pytest.warns(UserWarning, match="VICON_RADIAL2 is not the one fitted to STUDIOCAP_OPENCV_DISTORTION"):
        (c,) = read_vicon(p)
    np.testing.assert_allclose(c.dist, 0, atol=1e-12)  # Vicon's (edited) model is the one used


@pytest.mark.parametrize(
    "text, match",
    [
        ("not xml", "not a Vicon calibration \\(XML\\)"),
        ("<calibration/>", "no <Cameras>"),
        (_camera(type="Vantage", display="Vantage"), "no calibrated video camera"),
        (_camera().replace('POSITION="1000 -2000 1500" ', ""), "camera '2107978' <KeyFrame> lacks POSITION"),
        (_camera(q="0 0 1"), "ORIENTATION='0 0 1' must be 4 finite numbers"),
        (_camera(q="0 0 0 0"), "is not a unit quaternion"),
        (_camera().replace("1280 720", "1280.5 720"), "must be whole pixels"),
        (_camera(radial="ThirdOrderRadial 641.5"), "VICON_RADIAL2='ThirdOrderRadial 641.5' must be 4 or 5 finite numbers"),
        (_camera(aspect="0"), "PIXEL_ASPECT_RATIO must be > 0"),
    ],
)
def test_broken_files(tmp_path, refused, text, match):
    p = tmp_path / "bad.xcp"
    p.write_text(text if not text.startswith("<Camera ") else f"<Cameras>{text}</Cameras>")
    refused(p, match)


def test_missing_file(tmp_path):
    with pytest.raises(ValueError, match="no such Vicon calibration file"):
        read_vicon(tmp_path / "absent.xcp")
    with pytest.raises(TypeError, match="rig must be a Rig"):
        write_vicon("rig", tmp_path / "x.xcp")

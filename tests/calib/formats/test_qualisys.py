"""Qualisys .qca.txt: the Pose2Sim demo's rig, a hand-made camera, round trip, broken files."""

from __future__ import annotations

import numpy as np
import pytest

from calib.formats.qualisys import read_qualisys, write_qualisys
from studiocap.simulate.rig import studio_rig

ONE_CAMERA = """<?xml version='1.0' encoding='ASCII'?>
<calibration type="regular"><cameras>
<camera active="1" avg-residual="0.4" model="{model}" serial="cam01" viewrotation="0">
  <fov_video bottom="1079" left="{left}" right="1919" top="{top}"/>
  <transform r11="1" r12="0" r13="0" r21="0" r22="1" r23="0" r31="0" r32="0" r33="1" x="1000" y="-2000" z="1500"/>
  <intrinsic centerPointU="64000" centerPointV="32000" focalLengthU="64000" focalLengthV="{fv}" skew="0"
   radialDistortion1="-0.05" radialDistortion2="0.1" radialDistortion3="0.01"
   tangentalDistortion1="0.001" tangentalDistortion2="-0.002"/>
</camera></cameras></calibration>
"""


def _one(tmp_path, **kw):
    args = {"model": "Miqus Video", "left": 0, "top": 0, "fv": 64064}
    args.update(kw)
    p = tmp_path / "one.qca.txt"
    p.write_text(ONE_CAMERA.format(**args))
    return p


def test_hand_made_camera(tmp_path):
    (c,) = read_qualisys(_one(tmp_path, left=100, top=40))
    # 64 sub-pixels per pixel, centre relative to the video window
    np.testing.assert_allclose(c.K, [[1000, 0, 900], [0, 1001, 460], [0, 0, 1]])
    assert c.size == (1820, 1040)
    np.testing.assert_allclose(c.dist, [-0.05, 0.1, 0.001, -0.002, 0.01])
    # identity in Qualisys (y up, z back) is half a turn about x in OpenCV; position mm -> m
    np.testing.assert_allclose(c.R, np.diag([1.0, -1.0, -1.0]))
    np.testing.assert_allclose(c.centre, [1.0, -2.0, 1.5])
    # the camera looks along world -Z: a point below it lands on the principal point
    np.testing.assert_allclose(c.project([[1.0, -2.0, 0.0]]), [[900, 460]])
    assert read_qualisys(_one(tmp_path), pose2sim_distortion=True)[0].dist[0] == pytest.approx(-0.05 / 64)


def test_binning_and_marker_cameras(tmp_path):
    (c,) = read_qualisys(_one(tmp_path), binning_factor=2)
    assert c.size == (960, 540) and c.K[0, 0] == pytest.approx(500)
    with pytest.raises(ValueError, match="no video camera"):
        read_qualisys(_one(tmp_path, model="Miqus M3"))


def test_pose2sim_demo(qualisys_demo):
    from calib.formats import read_rig_any

    rig = read_qualisys(qualisys_demo)
    assert read_rig_any(qualisys_demo.parent).names == rig.names  # the calibration folder will do
    assert rig.names == ["cam01", "cam02", "cam03", "cam04"]
    c = rig["cam01"]
    assert c.size == (1088, 1920)
    assert c.K[0, 0] == pytest.approx(107599.671875 / 64) and c.K[0, 2] == pytest.approx(34110.316406 / 64)
    np.testing.assert_allclose(c.centre, [1.4602323709, -1.9091590482, 1.8965058524], atol=1e-9)
    # the demo's surveyed scene points (Config.toml, metres, on the floor) are in front of
    # every camera and inside its image; checked by eye on calibration/extrinsics/*.png
    scene = np.array([[-2.0, 0.3, 0.0], [-2.0, 0.0, 0.0], [0.0, 0.3, 0.0], [0.0, -0.3, 0.0]])
    for cam in rig:
        assert np.all(cam.depth(scene) > 2.0)
        uv = cam.project(scene)
        assert np.all((uv > 0) & (uv < cam.size)), cam.name
        assert -cam.R[1][2] > 0.8  # image up is world up


def test_round_trip(tmp_path, qualisys_demo):
    for rig in (read_qualisys(qualisys_demo), studio_rig(n_cameras=3, size=(640, 480))):
        back = read_qualisys(write_qualisys(rig, tmp_path / "sub" / "rig.qca.txt"))
        X = np.random.default_rng(0).uniform(-1, 1, (50, 3)) + [0, 0, 1]
        for a, b in zip(rig, back):
            assert a.name == b.name and a.size == b.size
            np.testing.assert_allclose(b.project(X), a.project(X), atol=1e-6)


@pytest.mark.parametrize(
    "text, match",
    [
        ("not xml at all", "not a Qualisys calibration \\(XML\\)"),
        ("<calibration/>", "no <calibration><cameras>"),
        (ONE_CAMERA.format(model="none", left=0, top=0, fv=64000).replace('r11="1"', 'r11="2"'), "not a rotation"),
        (ONE_CAMERA.format(model="none", left=0, top=0, fv=64000).replace('x="1000"', ""), "lacks the attribute 'x'"),
        (ONE_CAMERA.format(model="none", left=0, top=0, fv="abc"), "focalLengthV='abc' is not a number"),
    ],
)
def test_broken_files(tmp_path, text, match):
    p = tmp_path / "bad.qca.txt"
    p.write_text(text)
    with pytest.raises(ValueError, match=match) as exc:
        read_qualisys(p)
    assert str(p) in str(exc.value)


def test_bad_arguments(tmp_path):
    with pytest.raises(ValueError, match="no such Qualisys calibration file"):
        read_qualisys(tmp_path / "absent.qca.txt")
    with pytest.raises(ValueError, match="binning_factor"):
        read_qualisys(_one(tmp_path), binning_factor=3)
    with pytest.raises(TypeError, match="rig must be a Rig"):
        write_qualisys("rig", tmp_path / "x.qca.txt")

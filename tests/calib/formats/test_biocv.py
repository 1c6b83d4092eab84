"""bioCV / mc_dev .calib: a hand-written file to OpenCV's pixels, folders, round trip, broken files."""

from __future__ import annotations

import numpy as np
import pytest

from calib.formats import guess_format, read_rig_any
from calib.formats.biocv import read_biocv, write_biocv
from studiocap.simulate.rig import studio_rig


def _calib_text(cam, *, L=None, dist=None) -> str:
    """mc_core's layout (Calibration::Write): width, height, K, blank, L (world -> camera, mm), blank, distortion."""
    if L is None:
        L = np.eye(4)
        L[:3, :3], L[:3, 3] = cam.R, cam.t * 1000.0
    rows = lambda a: "".join(" ".join(f"{x:.12g}" for x in r) + " \n" for r in np.atleast_2d(a))  # noqa: E731
    return f"{cam.size[0]}\n{cam.size[1]}\n{rows(cam.K)}\n{rows(L)}\n{rows(cam.dist if dist is None else dist)}"


def test_hand_written_file_gives_opencv_pixels(tmp_path, known_camera):
    p = tmp_path / "00.calib"
    p.write_text(_calib_text(known_camera))
    assert guess_format(p) == "biocv"
    (c,) = read_biocv(p)
    assert c.name == "00" and c.size == (1280, 720)
    np.testing.assert_allclose(c.centre, known_camera.centre, atol=1e-9)  # mm -> m
    assert np.abs(c.project(known_camera.X) - known_camera.uv).max() < 0.01


def test_folders_with_and_without_suffix(tmp_path, known_camera):
    for i in (2, 10, 1):
        (tmp_path / "named" / f"{i:02d}.calib").parent.mkdir(exist_ok=True)
        (tmp_path / "named" / f"{i:02d}.calib").write_text(_calib_text(known_camera))
        (tmp_path / "bare" / f"cam{i}").parent.mkdir(exist_ok=True)
        (tmp_path / "bare" / f"cam{i}").write_text(_calib_text(known_camera))
    assert read_rig_any(tmp_path / "named").names == ["01", "02", "10"]
    assert guess_format(tmp_path / "bare") == "biocv" and guess_format(tmp_path / "bare" / "cam2") == "biocv"
    assert read_rig_any(tmp_path / "bare").names == ["cam1", "cam2", "cam10"]  # natural order
    (tmp_path / "bare" / "notes").write_text("not a calibration")
    with pytest.raises(ValueError, match="bare: a folder with no rig files"):
        read_rig_any(tmp_path / "bare")


def test_four_distortion_values_and_shear(tmp_path, known_camera):
    p = tmp_path / "c.calib"
    p.write_text(_calib_text(known_camera, dist=known_camera.dist[:4]))
    np.testing.assert_allclose(read_biocv(p)[0].dist, [*known_camera.dist[:4], 0.0])
    p.write_text(_calib_text(known_camera).replace("1000 0 641.5", "1000 0.5 641.5"))
    with pytest.warns(UserWarning, match="shear K\\[0, 1\\] = 0.5 dropped"):
        assert read_biocv(p)[0].K[0, 1] == 0


def test_round_trip(tmp_path):
    rig = studio_rig(n_cameras=3, size=(640, 480))
    out = write_biocv(rig, tmp_path / "biocv")
    assert sorted(f.name for f in out.iterdir()) == ["c0.calib", "c1.calib", "c2.calib"]
    back = read_rig_any(out)
    X = np.random.default_rng(0).uniform(-1, 1, (50, 3)) + [0, 0, 1]
    for a, b in zip(rig, back, strict=True):
        assert a.name == b.name and a.size == b.size
        assert np.abs(a.project(X) - b.project(X)).max() < 0.01
    assert read_biocv(write_biocv(rig.subset(["c1"]), tmp_path / "c1.calib")).names == ["c1"]  # named by the file
    with pytest.raises(ValueError, match="one bioCV file holds one camera"):
        write_biocv(rig, tmp_path / "x.calib")
    with pytest.raises(TypeError, match="rig must be a Rig"):
        write_biocv("rig", tmp_path / "y")


@pytest.mark.parametrize(
    "edit, match",
    [
        (lambda s: s.rsplit("\n", 2)[0], "27 numbers, expected 32"),
        (lambda s: s.replace("720", "720.5", 1), "image size 1280 x 720.5 is not whole pixels"),
        (lambda s: s + " 7", "33 numbers"),
        (lambda s: s.replace("1000 0 641.5", "1000 zero 641.5"), "whitespace-separated numbers"),
        (lambda s: s.replace("\n0 0 0 1 \n", "\n0 0 1 1 \n"), "L's last row must be 0 0 0 1"),
        (lambda s: "\n".join(s.split("\n")[:6] + ["2 0 0 0"] + s.split("\n")[7:]), "L\\[:3, :3\\] is not a rotation"),
    ],
)
def test_broken_files(tmp_path, known_camera, refused, edit, match):
    p = tmp_path / "bad.calib"
    p.write_text(edit(_calib_text(known_camera)))
    refused(p, match)


def test_missing_and_huge(tmp_path):
    with pytest.raises(ValueError, match="no such bioCV calibration file"):
        read_biocv(tmp_path / "absent.calib")
    p = tmp_path / "big.calib"
    p.write_bytes(b"1 " * 4000)
    with pytest.raises(ValueError, match="too large for a bioCV calibration"):
        read_biocv(p)

"""aniposelib calibration.toml: files aniposelib writes, fisheye refused, error kept."""

from __future__ import annotations

import numpy as np
import pytest

from calib.formats import guess_format
from calib.formats.anipose import read_anipose, write_anipose
from studiocap.simulate.rig import studio_rig


def test_reads_what_aniposelib_dumps(tmp_path):
    from aniposelib.cameras import Camera as ACamera
    from aniposelib.cameras import CameraGroup

    cams = [ACamera(name=f"cam{i}", size=(640, 480), matrix=[[600.0, 0, 320], [0, 600, 240], [0, 0, 1]],
                    dist=[-0.1, 0.02, 0.0, 0.0, 0.0], rvec=[0.1 * i, 0.2, 0.0], tvec=[0.0, 0.1 * i, 2.0]) for i in range(3)]
    group = CameraGroup(cams, metadata={"adjusted": True, "error": 0.42})
    group.dump(str(tmp_path / "calibration.toml"))
    assert guess_format(tmp_path / "calibration.toml") == "anipose"
    rig = read_anipose(tmp_path / "calibration.toml")
    assert rig.names == ["cam0", "cam1", "cam2"] and rig.error_px == pytest.approx(0.42)
    X = np.random.default_rng(0).uniform(-0.5, 0.5, (40, 3))
    uv = group.project(X)
    for i, c in enumerate(rig):
        np.testing.assert_allclose(c.project(X), uv[i].reshape(-1, 2), atol=1e-6)


def test_write_is_plain_aniposelib(tmp_path):
    from aniposelib.cameras import CameraGroup

    rig = studio_rig(n_cameras=2, size=(320, 240))
    text = write_anipose(rig, tmp_path / "calibration.toml").read_text()
    assert "format" not in text and "fisheye = false" in text
    assert CameraGroup.load(str(tmp_path / "calibration.toml")).get_names() == rig.names


@pytest.mark.parametrize("old, new, match", [
    ("fisheye = false", "fisheye = true", r"calibration.toml: \[cam_0\] is a fisheye camera"),
    ("[metadata]", '[metadata]\nunits = "mm"', r"calibration.toml: metadata.units = 'mm' is not supported"),
])
def test_fisheye_and_units_other_than_metres_are_refused(tmp_path, old, new, match):
    from calib.formats import read_rig_any

    p = write_anipose(studio_rig(n_cameras=1, size=(320, 240)), tmp_path / "calibration.toml")
    p.write_text(p.read_text().replace(old, new))
    for read in (read_anipose, read_rig_any):
        with pytest.raises(ValueError, match=match):
            read(p)
    with pytest.raises(ValueError, match="no such anipose calibration file"):
        read_anipose(tmp_path / "absent.toml")

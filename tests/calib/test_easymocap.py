"""Interoperability: EasyMocap intri.yml / extri.yml round trip, rig.toml read by aniposelib."""

from __future__ import annotations

import numpy as np
import pytest

from calib.formats.easymocap import read_easymocap, write_easymocap
from studiocap.simulate.rig import studio_rig
from toolkit.rig_file import write_rig


def test_easymocap_round_trip(tmp_path):
    rig = studio_rig(n_cameras=3, size=(640, 480))
    pi, pe = write_easymocap(rig, tmp_path / "emc")
    assert pi.name == "intri.yml" and pe.name == "extri.yml"
    text = pe.read_text()
    assert "R_c0" in text and "Rot_c0" in text and "T_c0" in text and "names" in text
    back = read_easymocap(tmp_path / "emc")
    assert back.names == rig.names
    X = np.random.default_rng(0).uniform(-1, 1, (20, 3)) + [0, 0, 1]
    for a, b in zip(rig, back):
        assert a.size == b.size
        np.testing.assert_allclose(b.K, a.K)
        np.testing.assert_allclose(b.dist, a.dist)
        np.testing.assert_allclose(b.R, a.R, atol=1e-12)
        np.testing.assert_allclose(b.t, a.t)
        np.testing.assert_allclose(b.project(X), a.project(X), atol=1e-9)


def test_easymocap_without_rot_or_size(tmp_path):
    import cv2

    rig = studio_rig(n_cameras=1, size=(640, 480))
    c = rig[0]
    fi = cv2.FileStorage(str(tmp_path / "intri.yml"), cv2.FILE_STORAGE_WRITE)
    fe = cv2.FileStorage(str(tmp_path / "extri.yml"), cv2.FILE_STORAGE_WRITE)
    for fs in (fi, fe):
        fs.startWriteStruct("names", cv2.FileNode_SEQ)
        fs.write("", "c0")
        fs.endWriteStruct()
    fi.write("K_c0", c.K)
    fi.write("dist_c0", c.dist.reshape(1, 5))
    fe.write("R_c0", c.rvec.reshape(3, 1))
    fe.write("T_c0", c.t.reshape(3, 1))
    fi.release()
    fe.release()
    with pytest.warns(UserWarning, match="image size of 'c0' taken as 640x480 from the principal point"):
        back = read_easymocap(tmp_path)
    np.testing.assert_allclose(back[0].R, c.R, atol=1e-12)
    assert back[0].size == (640, 480)  # from the principal point (w - 1) / 2
    assert read_easymocap(tmp_path, image_size=(800, 600))[0].size == (800, 600)


def test_old_module_path_and_file_paths(tmp_path):
    import calib.easymocap

    assert calib.easymocap.read_easymocap is read_easymocap
    rig = studio_rig(n_cameras=2, size=(320, 240))
    write_easymocap(rig, tmp_path / "intri.yml")  # a file of the pair stands for its folder
    assert read_easymocap(tmp_path / "extri.yml").names == rig.names


def test_easymocap_errors(tmp_path):
    with pytest.raises(ValueError, match="no such EasyMocap camera file"):
        read_easymocap(tmp_path)
    (tmp_path / "intri.yml").write_text("%YAML:1.0\n---\nK_c0: 1\n")
    (tmp_path / "extri.yml").write_text("%YAML:1.0\n---\n")
    with pytest.raises(ValueError, match="lacks the 'names' list"):
        read_easymocap(tmp_path)
    with pytest.raises(TypeError, match="rig must be a Rig"):
        write_easymocap("rig", tmp_path)


def test_rig_toml_loads_in_aniposelib(tmp_path):
    from dataclasses import replace

    from aniposelib.cameras import CameraGroup

    rig = studio_rig(n_cameras=4, size=(640, 480))
    A = np.hstack([np.eye(3) * 1.1, np.ones((3, 1))])
    # as calibrate writes it: colour transforms, error and world-frame metadata included
    rig = replace(rig, cameras=tuple(replace(c, color_transform=A) for c in rig), error_px=0.2,
                  metadata={"world_frame": "floor", "reference_camera": "c0"})
    write_rig(rig, tmp_path / "rig.toml")
    group = CameraGroup.load(str(tmp_path / "rig.toml"))
    assert group.get_names() == rig.names
    X = np.random.default_rng(1).uniform(-1, 1, (30, 3)) + [0, 0, 1]
    uv = group.project(X)  # (n_cameras, n_points, 2)
    for c, cam in enumerate(rig):
        np.testing.assert_allclose(uv[c].reshape(-1, 2), cam.project(X), atol=1e-6)

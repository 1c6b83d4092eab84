"""``studiocap rig convert`` / ``rig check``: formats guessed, axis warnings, one-line errors with exit 2."""

from __future__ import annotations

import re
from dataclasses import replace

import numpy as np
import pytest

from calib.formats import read_rig_any, write_rig_any
from studiocap.cli import main
from studiocap.simulate.rig import studio_rig
from toolkit.camera import Rig


@pytest.fixture(scope="module")
def rig():
    return studio_rig(n_cameras=3, size=(320, 240))


def test_convert_guesses_both_formats(rig, tmp_path, capsys):
    write_rig_any(rig, tmp_path / "rig.toml")
    assert main(["rig", "convert", str(tmp_path / "rig.toml"), str(tmp_path / "Calib.qca.txt")]) == 0
    assert "(qualisys, 3 cameras) from" in capsys.readouterr().out
    assert main(["rig", "convert", str(tmp_path / "Calib.qca.txt"), str(tmp_path / "emc"), "--to", "easymocap"]) == 0
    back = read_rig_any(tmp_path / "emc")
    X = np.array([[0.0, 0.0, 1.0], [0.3, -0.2, 1.5]])
    for a, b in zip(rig, back):
        np.testing.assert_allclose(b.project(X), a.project(X), atol=1e-6)


def test_z_down_warns_and_check_fails(rig, tmp_path, capsys):
    F = np.diag([1.0, -1.0, -1.0])
    down = Rig(cameras=tuple(replace(c, R=c.R @ F) for c in rig))  # world turned upside down
    write_rig_any(down, tmp_path / "down.toml")
    assert main(["rig", "convert", str(tmp_path / "down.toml"), str(tmp_path / "calibration.toml")]) == 0
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "warning" in err and "+Z is down" in err
    assert main(["rig", "check", str(tmp_path / "calibration.toml")]) == 1
    assert "1 problem(s)" in capsys.readouterr().out
    write_rig_any(rig, tmp_path / "ok.toml")
    assert main(["rig", "check", str(tmp_path / "ok.toml")]) == 0
    assert "metres, +Z up" in capsys.readouterr().out


@pytest.mark.parametrize(
    "content, out_name, match",
    [
        ("not a rig", "x.toml", "in.txt: cannot tell the rig format"),
        ('[take]\nformat = "studiocap-take/1"\n', "x.toml", "in.txt: cannot tell the rig format"),
        (None, "x.toml", "in.txt: no such rig file or folder"),
        ("rig", "out_folder", "out_folder: cannot tell which rig format to write"),
    ],
)
def test_errors_are_one_line_exit_2(rig, tmp_path, capsys, content, out_name, match):
    src = tmp_path / "in.txt"
    if content == "rig":
        write_rig_any(rig, tmp_path / "r.toml")
        src = tmp_path / "r.toml"
    elif content is not None:
        src.write_text(content)
    assert main(["rig", "convert", str(src), str(tmp_path / out_name)]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and err.startswith("studiocap rig: error: ")
    assert re.search(match, err)


def test_broken_file_of_a_given_format(tmp_path, capsys):
    p = tmp_path / "cams.qca.txt"
    p.write_text("<calibration><cameras><camera serial='a'/></cameras></calibration>")
    assert main(["rig", "convert", str(p), str(tmp_path / "rig.toml")]) == 2
    err = capsys.readouterr().err
    assert "cams.qca.txt: no video camera" not in err and "cams.qca.txt: camera 'a' lacks <fov_video>" in err




def test_writer_warnings_are_one_line_each(tmp_path, capsys):
    cams = tuple(replace(c, dist=np.array([-0.1, 0.05, 0.002, -0.001, 0.0])) for c in studio_rig(n_cameras=2, size=(320, 240)))
    write_rig_any(Rig(cameras=cams), tmp_path / "rig.toml")
    assert main(["rig", "convert", str(tmp_path / "rig.toml"), str(tmp_path / "rig.xcp")]) == 0
    err = capsys.readouterr().err.splitlines()
    assert len(err) == 2 and all(e.startswith("studiocap rig: warning: camera 'c") and "Vicon's radial model" in e
                                 for e in err)

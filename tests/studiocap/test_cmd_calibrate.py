"""``studiocap calibrate IMAGES --board board.toml --out rig.toml``: the command, its report and its errors."""

from __future__ import annotations

import json
import shutil

import cv2
import numpy as np
import pytest

from studiocap.cli import main
from toolkit.rig_file import read_rig


@pytest.fixture(scope="module")
def footage(small_calibration_footage):
    return small_calibration_footage  # tests/conftest.py: 3 cameras at 400 px, 36 frames


def test_calibrate_writes_rig_and_report(footage, tmp_path, capsys):
    rig, images = footage
    out = tmp_path / "rig.toml"
    code = main(["calibrate", str(images), "--board", str(images / "board.toml"), "--out", str(out),
                 "--easymocap", str(tmp_path / "emc"), "--model", "studio"])
    err = capsys.readouterr().err
    assert code == 0, err
    assert "overlap matrix" in err and "c0" in err and "RMS" in err
    got = read_rig(out)
    assert got.names == rig.names
    assert got.error_px is not None and got.error_px < 0.5
    assert all(c.color_transform is not None for c in got)
    from calib.compare import compare_rigs

    e = compare_rigs(got, rig)
    assert e.centre_m.max() < 0.02 and abs(e.scale - 1) < 0.01
    # +Z up with the floor at z = 0: heights need no alignment
    np.testing.assert_allclose([c.centre[2] for c in got], [c.centre[2] for c in rig], atol=0.03)
    rep = tmp_path / "rig_report"
    for name in ("index.html", "summary.json", "overlap.png", "view_errors.png", "coverage_c0.png", "coverage_c2.png"):
        assert (rep / name).is_file(), name
    summary = json.loads((rep / "summary.json").read_text())
    assert set(summary["cameras"]) == {"c0", "c1", "c2"}
    assert summary["overlap"]["matrix"][0][0] > 0
    assert (tmp_path / "emc" / "intri.yml").is_file() and (tmp_path / "emc" / "extri.yml").is_file()
    assert cv2.imread(str(rep / "coverage_c1.png")) is not None


def test_camera_without_board_is_a_one_line_error(footage, tmp_path, capsys):
    _, images = footage
    bad = tmp_path / "images"
    shutil.copytree(images, bad)
    blank = np.full((400, 400, 3), 120, np.uint8)
    (bad / "c9").mkdir()
    for i in range(36):
        cv2.imwrite(str(bad / "c9" / f"{i:06d}.png"), blank)
    code = main(["calibrate", str(bad), "--board", str(images / "board.toml"), "--out", str(tmp_path / "rig.toml"), "--quiet"])
    err = capsys.readouterr().err
    assert code == 2
    assert len(err.strip().splitlines()) == 1
    assert "c9 never saw the board" in err and "c9 0/36" in err
    assert not (tmp_path / "rig.toml").exists()


@pytest.mark.parametrize(
    "args, match",
    [
        (["--board", "{d}/absent.toml"], "no such board file"),
        (["--board", "{images}/board.toml", "--workers", "0"], "--workers must be >= 1"),
    ],
)
def test_bad_arguments(footage, tmp_path, capsys, args, match):
    _, images = footage
    argv = ["calibrate", str(images), "--out", str(tmp_path / "rig.toml")] + [a.format(d=tmp_path, images=images) for a in args]
    assert main(argv) == 2
    assert match in capsys.readouterr().err


def test_missing_images_folder(tmp_path, capsys):
    (tmp_path / "board.toml").write_text('format = "studiocap-board/1"\ntype = "chessboard"\nsquares_x = 5\nsquares_y = 4\nsquare_length_m = 0.1\n')
    code = main(["calibrate", str(tmp_path / "none"), "--board", str(tmp_path / "board.toml"), "--out", str(tmp_path / "r.toml")])
    assert code == 2 and "no such folder" in capsys.readouterr().err


def test_help_lists_the_options(capsys):
    with pytest.raises(SystemExit) as exc:
        main(["calibrate", "--help"])
    assert exc.value.code == 0
    out = capsys.readouterr().out
    for opt in ("--board", "--out", "--floor-frame", "--reference", "--model", "--no-colour"):
        assert opt in out


def test_intrinsics_only_creates_the_folder_and_reports_counts(footage, tmp_path, capsys):
    rig, images = footage
    out = tmp_path / "new" / "folder" / "intrinsics.toml"
    code = main(["calibrate", str(images), "--board", str(images / "board.toml"), "--out", str(out), "--intrinsics-only"])
    err = capsys.readouterr().err
    assert code == 0, err
    got = read_rig(out)
    assert got.names == rig.names
    for c, t in zip(got, rig):
        assert abs(c.K[0, 0] / t.K[0, 0] - 1) < 0.02  # 400 px, a dozen views per camera
    for c in rig.names:  # the real counts, not "1/3"
        assert f"{c}: board found in " in err
    assert "estimated" in err and "held" in err


def test_cameras_posed_from_clicked_points(footage, tmp_path, capsys):
    from toolkit.rig_file import write_rig

    rig, images = footage
    blank = tmp_path / "scene"
    for c in rig.names:
        (blank / c).mkdir(parents=True)
        cv2.imwrite(str(blank / c / "000000.png"), np.full((400, 400, 3), 120, np.uint8))
    X = np.array([[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0], [0.5, 0.2, 1.0], [0.2, 0.7, 0.6]], float)
    lines = ['format = "studiocap-points/1"', "[points]"] + [f"p{i} = [{x}, {y}, {z}]" for i, (x, y, z) in enumerate(X)]
    for cam in rig:
        uv = cam.project(X)
        lines += [f"[cameras.{cam.name}]"] + [f"p{i} = [{u}, {v}]" for i, (u, v) in enumerate(uv)]
    (tmp_path / "points.toml").write_text("\n".join(lines) + "\n")
    write_rig(rig, tmp_path / "intr.toml")
    out = tmp_path / "rig.toml"
    code = main(["calibrate", str(blank), "--board", str(images / "board.toml"), "--out", str(out),
                 "--points", str(tmp_path / "points.toml"), "--intrinsics", str(tmp_path / "intr.toml")])
    err = capsys.readouterr().err
    assert code == 0, err
    assert "posed from 6 clicked points" in err
    got = read_rig(out)
    for c, t in zip(got, rig):
        assert np.linalg.norm(c.centre - t.centre) < 1e-3

"""The calibration example runs end to end on small simulated footage (the session's shared footage)."""

from __future__ import annotations

import importlib.util

import pytest

from toolkit.rig_file import read_rig


@pytest.fixture(scope="module")
def example(repo_root):
    spec = importlib.util.spec_from_file_location("calibrate_rig_example", repo_root / "examples" / "calibrate_rig.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def test_example_calibrates_footage(example, small_calibration_footage, tmp_path, capsys):
    # the session's shared footage (tests/conftest.py), read as a user's --images: the
    # example's own simulation is write_calibration_footage, tested in tests/studiocap/simulate
    truth, images = small_calibration_footage
    assert example.main(["--out", str(tmp_path), "--images", str(images), "--board", str(images / "board.toml")]) == 0
    out = capsys.readouterr().out
    assert "rig: " in out and "report: " in out
    rig = read_rig(tmp_path / "rig.toml")
    assert rig.names == ["c0", "c1", "c2"]
    assert max(abs(c.K[0, 0] / t.K[0, 0] - 1) for c, t in zip(rig, truth)) < 0.02
    assert (tmp_path / "report" / "index.html").is_file()
    assert (tmp_path / "easymocap" / "extri.yml").is_file()


def test_example_needs_a_board_with_images(example, tmp_path):
    with pytest.raises(SystemExit):
        example.main(["--out", str(tmp_path), "--images", str(tmp_path)])

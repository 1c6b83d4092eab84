"""The calibration example runs end to end on small simulated footage."""

from __future__ import annotations

import importlib.util

import pytest

from toolkit.camera import read_rig


@pytest.fixture(scope="module")
def example(repo_root):
    spec = importlib.util.spec_from_file_location("calibrate_rig_example", repo_root / "examples" / "calibrate_rig.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def test_example_simulates_and_calibrates(example, tmp_path, capsys):
    assert example.main(["--out", str(tmp_path), "--cameras", "3", "--size", "400", "--frames", "30"]) == 0
    out = capsys.readouterr().out
    assert "against the true rig" in out
    rig = read_rig(tmp_path / "rig.toml")
    assert rig.names == ["c0", "c1", "c2"]
    assert (tmp_path / "report" / "index.html").is_file()
    assert (tmp_path / "easymocap" / "extri.yml").is_file()


def test_example_needs_a_board_with_images(example, tmp_path):
    with pytest.raises(SystemExit):
        example.main(["--out", str(tmp_path), "--images", str(tmp_path)])

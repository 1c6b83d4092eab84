"""The rig conversion example: every format written and read back to the same pixels."""

from __future__ import annotations

import importlib.util
import re

import pytest

from calib.formats import FORMAT_NAMES
from studiocap.simulate.rig import studio_rig
from toolkit.rig_file import write_rig


@pytest.fixture(scope="module")
def example(repo_root):
    spec = importlib.util.spec_from_file_location("convert_rig_example", repo_root / "examples" / "convert_rig.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def test_example_converts_to_every_format(example, tmp_path, capsys):
    write_rig(studio_rig(n_cameras=3, size=(320, 240)), tmp_path / "in.toml")
    assert example.main(["--rig", str(tmp_path / "in.toml"), "--out", str(tmp_path / "out")]) == 0
    out = capsys.readouterr().out
    assert "metres, +Z up" in out
    diffs = [float(x) for x in re.findall(r"max reprojection difference (\S+) px", out)]
    assert len(diffs) == len(FORMAT_NAMES) + 1 and max(diffs) <= 0.01  # every format, and aniposelib
    assert (tmp_path / "out" / "qualisys" / "rig.qca.txt").is_file()
    assert (tmp_path / "out" / "easymocap" / "easymocap" / "intri.yml").is_file()

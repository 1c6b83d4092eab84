"""Tests of studiocap.export.trc: Pose2Sim/OpenSim marker files."""

from __future__ import annotations

import numpy as np
import pytest

from studiocap.export.trc import MARKER_JOINTS, TRC_NAMES, read_trc, trc_text, write_trc
from toolkit.body import JOINT_NAMES

from .conftest import FRAMES


def test_round_trip_within_1mm(perf, tmp_path):
    p = tmp_path / "p.trc"
    write_trc(perf, p)
    names, times, M = read_trc(p)
    assert names == TRC_NAMES and len(names) == 13
    assert times == pytest.approx(np.arange(FRAMES) / 25.0)
    want = perf.joints[:, [JOINT_NAMES.index(j) for j in MARKER_JOINTS]]
    assert np.abs(M - want).max() < 1e-6


def test_header_and_opensim_axes(perf):
    lines = trc_text(perf, file_name="x.trc").splitlines()
    assert lines[0] == "PathFileType\t4\t(X/Y/Z)\tx.trc"
    assert lines[2].split("\t")[:5] == ["25", "25", str(FRAMES), "13", "m"]
    assert lines[3].split("\t")[:3] == ["Frame#", "Time", "Head"]
    row = np.array(lines[6].split("\t"), dtype=float)
    head = perf.joints[0, JOINT_NAMES.index("head")]
    # Pose2Sim's zup2yup: studio (x, y, z) -> (y, z, x); the head's height is Y.
    np.testing.assert_allclose(row[2:5], [head[1], head[2], head[0]], atol=1e-6)
    assert row[0] == 1  # Frame# counts from 1


def test_not_a_trc(tmp_path):
    p = tmp_path / "x.trc"
    p.write_text("hello\n" * 6)
    with pytest.raises(ValueError, match="not a .trc file"):
        read_trc(p)

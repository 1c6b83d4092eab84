"""Tests of ``frame_offsets`` in ingest/importer.py: unsynchronized cameras into one take."""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np
import pytest

from ingest.importer import import_footage, parse_frame_offsets
from ingest.take import Take
from toolkit.camera import Rig, look_at

W, H, N = 32, 24, 8


def _source(root: Path) -> Rig:
    """Three image-folder cameras whose frame n is a flat grey of level 20 n (no person)."""
    rig = Rig(tuple(look_at(f"c{i}", [3.0 * np.cos(a), 3.0 * np.sin(a), 2.0], [0, 0, 0.9], size=(W, H),
                            focal_px=40.0) for i, a in enumerate([0.0, 2.1, 4.2])))
    for c in rig:
        (root / c.name).mkdir(parents=True)
        for n in range(N):
            cv2.imwrite(str(root / c.name / f"{n:03d}.png"), np.full((H, W, 3), 20 * n, np.uint8))
    return rig


def _level(t: Take, cam: str, frame: int) -> int:
    return int(round(t.image(cam, frame).mean() / 20))


def test_a_late_camera_is_read_from_later_frames_and_the_offsets_are_recorded(tmp_path):
    rig = _source(tmp_path / "src")
    lines: list[str] = []
    s = import_footage(tmp_path / "src", rig, tmp_path / "take", masks=False, frame_offsets={"c1": 2},
                       progress=lines.append)
    t = Take.open(tmp_path / "take")
    assert [_level(t, "c0", i) for i in range(3)] == [0, 1, 2]
    assert [_level(t, "c1", i) for i in range(3)] == [2, 3, 4]  # its frame n + 2 is the others' n
    assert t.metadata["frame_offsets"] == {"c1": 2}
    # the late camera runs out 2 frames early: those are dropped, and said
    assert s.dropped["c1"] == [6, 7] and s.dropped["c0"] == []
    assert any("frame offsets: c1 +2 frames" in ln for ln in lines)


def test_an_early_camera_moves_the_start_to_the_first_instant_every_camera_has(tmp_path):
    rig = _source(tmp_path / "src")
    lines: list[str] = []
    s = import_footage(tmp_path / "src", rig, tmp_path / "take", masks=False, frame_offsets={"c2": -3},
                       frames="1:6", progress=lines.append)
    t = Take.open(tmp_path / "take")
    assert s.frames == 3 and t.metadata["source_frames"] == [3, 6]
    assert [_level(t, "c0", i) for i in range(3)] == [3, 4, 5]
    assert [_level(t, "c2", i) for i in range(3)] == [0, 1, 2]
    assert any("starts at source frame 3" in ln for ln in lines)
    with pytest.raises(ValueError, match="no instant in that range is filmed by every camera"):
        import_footage(tmp_path / "src", rig, tmp_path / "t2", masks=False, frame_offsets={"c2": -3}, frames="0:2")


def test_bad_offsets_are_refused_naming_the_problem(tmp_path):
    rig = _source(tmp_path / "src")
    with pytest.raises(ValueError, match="the rig has no camera 'cam9'"):
        import_footage(tmp_path / "src", rig, tmp_path / "take", masks=False, frame_offsets={"cam9": 1})
    assert not (tmp_path / "take").exists()
    assert parse_frame_offsets("cam03=3, cam01=-1") == {"cam03": 3, "cam01": -1}
    for bad in ("cam03", "cam03=x", "=2"):
        with pytest.raises(ValueError, match="CAM=D"):
            parse_frame_offsets(bad)


def test_the_command_takes_frame_offsets_and_refuses_bad_ones(tmp_path, capsys):
    from studiocap.cli import main
    from toolkit.rig_file import write_rig

    rig = _source(tmp_path / "src")
    write_rig(rig, tmp_path / "rig.toml")
    assert main(["ingest", str(tmp_path / "src"), "--rig", str(tmp_path / "rig.toml"), "--out", str(tmp_path / "take"),
                 "--no-masks", "--quiet", "--frame-offsets", "c0=1"]) == 0
    assert Take.open(tmp_path / "take").metadata["frame_offsets"] == {"c0": 1}
    with pytest.raises(SystemExit) as e:
        main(["ingest", str(tmp_path / "src"), "--rig", str(tmp_path / "rig.toml"), "--out", str(tmp_path / "t2"),
              "--frame-offsets", "c0:1"])
    assert e.value.code == 2 and "CAM=D" in capsys.readouterr().err

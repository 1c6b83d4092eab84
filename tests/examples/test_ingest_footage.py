"""Tests of examples/ingest_footage.py (run small: 4 cameras, tiny images, few frames)."""

from __future__ import annotations

import importlib.util
import re
from pathlib import Path

import pytest

from ingest.take import Take

EXAMPLE = Path(__file__).resolve().parents[2] / "examples" / "ingest_footage.py"


@pytest.fixture(scope="module")
def example():
    spec = importlib.util.spec_from_file_location("ingest_footage", EXAMPLE)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def test_example_imports_footage_with_good_silhouettes_and_aligned_colors(example, tmp_path, capsys):
    assert example.main(["--out", str(tmp_path), "--size", "120", "--frames", "5", "--cameras", "4"]) == 0
    out = capsys.readouterr().out
    assert (tmp_path / "footage" / "c0.mp4").is_file() and (tmp_path / "footage" / "c1" / "img_5.png").is_file()
    t = Take.open(tmp_path / "take")
    assert t.frames == 5 and t.cameras == ["c0", "c1", "c2", "c3"] and t.init_frames == [0, 1, 2, 3]
    ious = {m[0]: float(m[1]) for m in re.findall(r"(c\d): mean silhouette IoU ([0-9.]+)", out)}
    assert set(ious) == {"c0", "c1", "c2", "c3"}
    assert all(v > 0.97 for c, v in ious.items() if c != "c0"), ious
    assert ious["c0"] > 0.8  # the lossy video camera
    before, after = map(float, re.search(r"true studio colours by ([0-9.]+) levels before, ([0-9.]+) after", out).groups())
    assert after < 2.5 < before  # the true colour transforms undo the responses, up to noise


def test_make_footage_layout(example, tmp_path):
    from studiocap.simulate.session import simulate_session

    simulate_session(tmp_path / "s", actor="template", n_frames=2, size=(40, 32), n_cameras=2, init_frames=1, calibration_frames=0,
                     resolution=12)
    cams = example.make_footage(tmp_path / "s", tmp_path / "f", video_camera=None)
    assert cams == ["c0", "c1"]
    assert sorted(p.name for p in (tmp_path / "f" / "c1").iterdir()) == ["img_1.png", "img_2.png"]
    assert sorted(p.name for p in (tmp_path / "f" / "background").iterdir()) == ["c0.png", "c1.png"]


def test_example_with_plate_videos_and_a_frame_range(example, tmp_path, capsys):
    assert example.main(["--out", str(tmp_path), "--size", "96", "--frames", "5", "--cameras", "3",
                         "--plates", "video", "--range", "1:4"]) == 0
    out = capsys.readouterr().out
    assert (tmp_path / "footage" / "background" / "c1.avi").is_file()
    t = Take.open(tmp_path / "take")
    assert t.frames == 3 and t.metadata["source_frames"] == [1, 4] and t.init_frames == [0, 1, 2]
    ious = {m[0]: float(m[1]) for m in re.findall(r"(c\d): mean silhouette IoU ([0-9.]+)", out)}
    assert set(ious) == {"c0", "c1", "c2"} and min(ious.values()) > 0.8, ious

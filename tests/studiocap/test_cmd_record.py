"""Tests of ``studiocap record`` (the command line over ingest.record).

The sources run on a virtual clock (``open_source(clock=VirtualClock())``, which the
recorder then uses too): no test sleeps or depends on the machine's speed.
"""

from __future__ import annotations

import contextlib
import os
import signal

import pytest

import ingest.record
from ingest.devices.clock import VirtualClock
from ingest.take import Take
from studiocap.cli import main

_open_source = ingest.record.open_source


@pytest.fixture(autouse=True)
def virtual_time(monkeypatch):
    monkeypatch.setattr(ingest.record, "open_source", lambda *a, **kw: _open_source(*a, clock=VirtualClock(), **kw))


def test_record_sim(tmp_path, capsys):
    out = tmp_path / "take"
    rc = main(["record", "sim:2", "--out", str(out), "--seconds", "0.2", "--fps", "50", "--size", "32x24"])
    assert rc == 0
    cap = capsys.readouterr()
    assert "10 frame sets x 2 cameras" in cap.out and "record:" in cap.err  # summary and progress
    t = Take.open(out)
    assert t.frames == 10 and t.rig["c0"].size == (32, 24) and t.image_path("c0", 0).suffix == ".jpg"


def test_record_png_and_overwrite(tmp_path, capsys):
    out = tmp_path / "take"
    args = ["record", "sim:1", "--out", str(out), "--seconds", "0.1", "--fps", "50", "--size", "16x16", "--format", "png",
            "--quiet"]
    assert main(args) == 0
    assert main(args) == 2
    assert "a take already exists there" in capsys.readouterr().err
    assert main(args + ["--overwrite"]) == 0
    assert Take.open(out).image_path("c0", 0).suffix == ".png"


@pytest.mark.parametrize(
    "argv,message",
    [
        (["record", "nope:1"], "SOURCE kind must be one of"),
        (["record", "sim:abc"], "needs a camera count"),
        (["record", "sim:1", "--seconds", "-1"], "--seconds must lie in (0, 86400]"),
        (["record", "sim:1", "--fps", "0"], "--fps must be > 0"),
        (["record", "sim:1", "--fps", "1e-6"], "--fps must lie in [0.1, 1000] frames per second"),
        (["record", "sim:1", "--fps", "5000"], "--fps must lie in [0.1, 1000] frames per second"),
        (["record", "sim:1", "--size", "100000x100000"], "--size: size width must be <= 16384"),
        (["record", "sim:1", "--size", "16000x16000"], "more than the 64 Mpx"),
        (["record", "sim:64", "--size", "4000x4000"], "GiB of buffers"),
        (["record", "sim:1", "--rig", "/nonexistent/rig.toml"], "no such rig file"),
    ],
)
def test_record_user_errors(tmp_path, capsys, argv, message):
    argv = argv + ["--out", str(tmp_path / "t")]
    if "--seconds" not in argv:
        argv += ["--seconds", "0.1"]
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert message in err and "Traceback" not in err and len(err.strip().splitlines()) == 1


def test_help(capsys):
    with pytest.raises(SystemExit) as e:
        main(["record", "--help"])
    assert e.value.code == 0
    assert "sim:N" in capsys.readouterr().out


def test_record_software_trigger(tmp_path, capsys):
    out = tmp_path / "take"
    assert main(["record", "sim:2", "--out", str(out), "--seconds", "0.4", "--fps", "25", "--size", "16x16",
                 "--software-trigger", "--quiet"]) == 0
    t = Take.open(out)
    # (no drop is expected, but a starved machine may cause underruns: those must be counted)
    assert t.frames == 10 and t.validate().images + sum(t.sync["dropped"].values()) == 20
    (tmp_path / "src" / "a").mkdir(parents=True)
    import cv2
    import numpy as np

    cv2.imwrite(str(tmp_path / "src" / "a" / "0.png"), np.zeros((4, 4, 3), np.uint8))
    assert main(["record", f"files:{tmp_path / 'src'}", "--out", str(tmp_path / "t2"), "--seconds", "0.1",
                 "--software-trigger", "--quiet"]) == 2
    assert "recorded footage has no trigger" in capsys.readouterr().err


@pytest.mark.parametrize("opt", [["--tolerance", "0.9"], ["--quality", "200"], ["--writers", "0"], ["--sync", "x"]])
def test_bad_options_leave_no_take(tmp_path, opt):
    out = tmp_path / "t"
    with pytest.raises(SystemExit) if opt[0] == "--sync" else contextlib.nullcontext():
        assert main(["record", "sim:1", "--out", str(out), "--seconds", "0.1", "--size", "8x8", *opt]) == 2
    assert not out.exists()  # nothing to clean up before trying again


def test_sigint_finishes_the_take_and_says_how_many_sets(tmp_path, capsys, monkeypatch, check_layout):
    def source_interrupted_at_frame_6(*a, **kw):
        devs = _open_source(*a, clock=VirtualClock(), **kw)
        render = devs[0].source.render
        devs[0].source.render = lambda i, o: (i == 6 and os.kill(os.getpid(), signal.SIGINT), render(i, o))[1]
        return devs

    monkeypatch.setattr(ingest.record, "open_source", source_interrupted_at_frame_6)
    out = tmp_path / "take"
    assert main(["record", "sim:2", "--out", str(out), "--seconds", "30", "--fps", "25", "--size", "32x24",
                 "--quiet"]) == 130
    err = capsys.readouterr().err
    t = Take.open(out)
    assert f"interrupted: {out} finished with the {t.frames} frame sets recorded so far" in err
    assert "Traceback" not in err and len(err.strip().splitlines()) == 1
    assert 6 <= t.frames <= 8 and t.sync["complete"] is True
    t.validate()
    check_layout("take", out)


def test_overwrite_replaces_the_take_whole_and_never_follows_links(tmp_path, capsys):
    out = tmp_path / "take"
    outside = tmp_path / "outside"
    outside.mkdir()
    (outside / "000000.jpg").write_bytes(b"precious")
    base = ["--out", str(out), "--seconds", "0.1", "--fps", "50", "--size", "16x16", "--quiet"]
    assert main(["record", "sim:3", *base]) == 0
    (out / "images" / "c9").symlink_to(outside, target_is_directory=True)  # a link out of the take
    (out / "notes.txt").write_text("stale")
    assert main(["record", "sim:1", *base, "--overwrite"]) == 0
    t = Take.open(out)
    assert t.cameras == ["c0"] and sorted(os.listdir(out / "images")) == ["c0"]  # no stale camera survives
    assert not (out / "notes.txt").exists()
    assert (outside / "000000.jpg").read_bytes() == b"precious"  # the link was removed, not followed
    assert sorted(os.listdir(tmp_path)) == ["outside", "take"]  # no staging folder left


def test_camera_names_that_are_paths_are_refused(tmp_path, capsys):
    from ingest.record import placeholder_rig
    from toolkit.rig_file import write_rig

    rig = placeholder_rig(["c0", "../../escape"], (16, 16))
    write_rig(rig, tmp_path / "rig.toml")
    out = tmp_path / "t" / "take"
    assert main(["record", "sim:2", "--rig", str(tmp_path / "rig.toml"), "--out", str(out), "--seconds", "0.1",
                 "--fps", "50", "--size", "16x16", "--quiet"]) == 2
    err = capsys.readouterr().err
    assert "'../../escape' is not a plain camera name" in err and len(err.strip().splitlines()) == 1
    assert not (tmp_path / "escape").exists() and not (tmp_path / "t" / "escape").exists()


def test_recorded_footage_keeps_its_frame_numbers_and_ends_with_it(tmp_path):
    # record files: put a camera's frame n into another set by host time, and padded the take to
    # --seconds x fps with empty sets after the footage's end
    import cv2
    import numpy as np

    src = tmp_path / "src"
    for cam, numbers in (("a", range(0, 5)), ("b", range(1, 5)), ("c", [0, 1, 3, 4])):  # b lost 0, c lost 2
        (src / cam).mkdir(parents=True)
        for n in numbers:
            cv2.imwrite(str(src / cam / f"{n:06d}.png"), np.full((6, 8, 3), 10 * n, np.uint8))
    out = tmp_path / "take"
    assert main(["record", f"files:{src}", "--out", str(out), "--seconds", "10", "--fps", "100", "--quiet"]) == 0
    t = Take.open(out)
    assert t.frames == 5  # the footage's frames 0..4, not 1000 sets
    for cam, numbers in (("a", range(0, 5)), ("b", range(1, 5)), ("c", [0, 1, 3, 4])):
        for n in range(5):
            img = t.image(cam, n) if n in numbers else None
            assert (img is None) == (n not in numbers)
            if img is not None:
                assert int(img[0, 0, 0]) == 10 * n  # frame n of the take is the footage's frame n

"""Tests of ``studiocap record`` (the command line over ingest.record)."""

from __future__ import annotations

import contextlib

import pytest

from ingest.take import Take
from studiocap.cli import main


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
        (["record", "sim:1", "--seconds", "-1"], "--seconds must be > 0"),
        (["record", "sim:1", "--fps", "0"], "--fps must be > 0"),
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

"""Tests of ``studiocap ingest SOURCE_DIR --rig rig.toml --out TAKE``."""

from __future__ import annotations

import argparse
import shutil
import subprocess
from pathlib import Path

import cv2
import numpy as np
import pytest

from ingest.take import Take
from studiocap.cli import main
from studiocap.commands.ingest import parse_init_frames
from studiocap.simulate.session import simulate_session



@pytest.fixture(scope="module")
def footage(tmp_path_factory) -> Path:
    """A simulated session turned into a footage folder: <cam>/ images + background/<cam>.png."""
    root = tmp_path_factory.mktemp("ingest")
    simulate_session(root / "sim", actor="template", n_frames=3, size=(96, 80), n_cameras=3, init_frames=1, calibration_frames=0,
                     resolution=12)
    src = root / "footage"
    take = root / "sim" / "take"
    for cam in ("c0", "c1", "c2"):
        shutil.copytree(take / "images" / cam, src / cam)
    shutil.copytree(take / "background", src / "background")
    return root


@pytest.fixture
def run_cli(capsys):
    """``studiocap ingest ARGS`` in this process (``main``, as the console script calls it;
    ``tests/studiocap/test_cli.py`` runs the console script itself): its exit status and
    what it wrote, as a finished subprocess would give them, without a second interpreter
    start-up (about 1.5 s of CPU each)."""

    def run(*args: str) -> subprocess.CompletedProcess:
        capsys.readouterr()
        try:
            rc = main(["ingest", *args])
        except SystemExit as exc:  # argparse's usage errors
            rc = exc.code
        cap = capsys.readouterr()
        return subprocess.CompletedProcess(["studiocap", "ingest", *args], rc, cap.out, cap.err)

    return run


def test_ingest_writes_a_valid_take_with_masks(footage, tmp_path, capsys, check_layout):
    out = tmp_path / "take"
    rc = main(["ingest", str(footage / "footage"), "--rig", str(footage / "sim" / "truth" / "rig.toml"),
               "--out", str(out), "--init-frames", "0:1"])
    assert rc == 0
    cap = capsys.readouterr()
    assert "wrote" in cap.out and "3 frames" in cap.out and "9 masks" in cap.out
    assert "importing 3 cameras" in cap.err  # progress
    t = Take.open(out)
    assert t.frames == 3 and t.init_frames == [0] and t.has_masks()
    for cam in t.cameras:
        for f in range(3):
            truth = cv2.imread(str(footage / "sim" / "truth" / "masks" / cam / f"{f:06d}.png"), 0) > 127
            m = t.mask(cam, f)
            assert (m & truth).sum() / (m | truth).sum() > 0.9
    check_layout("take", out)


def test_ingest_apply_color_uses_the_rig_transforms(footage, tmp_path, run_cli):
    out = tmp_path / "take"
    r = run_cli(str(footage / "footage"), "--rig", str(footage / "sim" / "truth" / "rig.toml"), "--out", str(out),
                "--apply-color", "--no-masks", "--quiet")
    assert r.returncode == 0, r.stderr
    assert r.stderr == ""  # --quiet
    t = Take.open(out)
    assert not t.has_masks() and all(c.color_transform is None for c in t.rig)
    raw = Take.open(footage / "sim" / "take")
    assert not np.array_equal(t.image("c0", 0), raw.image("c0", 0))


def test_ingest_reports_a_corrupt_frame_and_carries_on(footage, tmp_path, run_cli):
    src = tmp_path / "src"
    shutil.copytree(footage / "footage", src)
    (src / "c1" / "000001.png").write_bytes(b"garbage")
    r = run_cli(str(src), "--rig", str(footage / "sim" / "truth" / "rig.toml"), "--out", str(tmp_path / "take"))
    assert r.returncode == 0
    assert "1 dropped" in r.stdout
    assert "c1/000001.png: unreadable image" in r.stderr and "written as dropped" in r.stderr
    assert Take.open(tmp_path / "take").dropped() == {"c0": [], "c1": [1], "c2": []}


def test_ingest_user_errors_are_one_line_exit_2(footage, tmp_path, run_cli):
    rig = str(footage / "sim" / "truth" / "rig.toml")
    src = tmp_path / "src"
    shutil.copytree(footage / "footage", src)
    shutil.rmtree(src / "c2")
    r = run_cli(str(src), "--rig", rig, "--out", str(tmp_path / "t"))
    assert r.returncode == 2 and "Traceback" not in r.stderr
    assert len(r.stderr.strip().splitlines()) == 1
    assert "no footage for the rig's camera 'c2'" in r.stderr and str(src) in r.stderr
    r = run_cli(str(footage / "footage"), "--rig", str(tmp_path / "none.toml"), "--out", str(tmp_path / "t"))
    assert r.returncode == 2 and "none.toml: no such rig file" in r.stderr
    r = run_cli(str(footage / "footage"), "--rig", str(footage / "sim" / "take" / "rig.toml"), "--out",
                str(tmp_path / "t"), "--apply-color")
    assert r.returncode == 2 and "has no color_transform" in r.stderr
    r = run_cli(str(footage / "footage"), "--rig", rig)
    assert r.returncode == 2 and "--out" in r.stderr  # argparse usage error


def test_parse_init_frames():
    assert parse_init_frames("0:4") == [0, 1, 2, 3]
    assert parse_init_frames(":2") == [0, 1]
    assert parse_init_frames("3,5") == [3, 5]
    with pytest.raises(argparse.ArgumentTypeError, match="init frames must be A:B"):
        parse_init_frames("a:b")

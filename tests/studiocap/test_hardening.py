"""Issue 19 at the command line: an existing session is refused before anything is
written, an overwrite replaces a session whole, one writer per take."""

from __future__ import annotations

import hashlib
import os
import subprocess
import sys
from pathlib import Path

import pytest

from studiocap.cli import main

REPO = Path(__file__).resolve().parents[2]
SIM = ["--actor", "template", "--frames", "1", "--size", "32x32", "--init-frames", "1", "--resolution", "8", "--calibration-frames", "0",
       "--hidden-cameras", "0", "--quiet"]


def _tree(d: Path) -> dict[str, str]:
    return {str(p.relative_to(d)): hashlib.sha1(p.read_bytes()).hexdigest() for p in sorted(d.rglob("*")) if p.is_file()}


def test_simulate_refuses_an_existing_session_before_writing_and_overwrite_replaces_it(tmp_path, capsys):
    out = tmp_path / "s"
    assert main(["simulate", "--out", str(out), "--cameras", "3", *SIM]) == 0
    before = _tree(out)
    assert main(["simulate", "--out", str(out), "--cameras", "2", "--seed", "5", *SIM]) == 2
    assert "a simulated session already exists there" in capsys.readouterr().err
    assert _tree(out) == before  # truth/body.json, truth/rig.toml untouched
    assert main(["simulate", "--out", str(out), "--cameras", "2", "--overwrite", *SIM]) == 0
    assert not any("c2" in k for k in _tree(out)), "files of the camera the old session had more survived"
    assert sorted(os.listdir(tmp_path)) == ["s"]  # no staging folder, no lock file left
    other = tmp_path / "notes"
    other.mkdir()
    (other / "mine.txt").write_text("not a session")
    assert main(["simulate", "--out", str(other), "--overwrite", *SIM]) == 2
    assert "holds no simulated session" in capsys.readouterr().err and (other / "mine.txt").is_file()


_HOLD_TAKE = """
import sys, time
from ingest.take import TakeWriter
from toolkit.camera import Rig, look_at
rig = Rig((look_at("c0", (3.0, 0, 1.5), (0, 0, 1), size=(16, 12), focal_px=20.0),))
w = TakeWriter(sys.argv[1], rig, fps=25.0)
print("writing", flush=True)
time.sleep(60)
"""


def test_a_second_record_into_a_take_being_written_refuses(tmp_path, capsys):
    take = tmp_path / "take"
    p = subprocess.Popen([sys.executable, "-c", _HOLD_TAKE, str(take)], stdout=subprocess.PIPE, text=True, cwd=REPO)
    try:
        assert p.stdout.readline().strip() == "writing"
        rc = main(["record", "sim:2", "--out", str(take), "--seconds", "0.2", "--size", "32x24", "--overwrite", "--quiet"])
        err = capsys.readouterr().err
    finally:
        p.kill()
        p.wait()
    assert rc == 2 and f"another studiocap process (pid {p.pid}) is writing this take" in err
    assert len(err.strip().splitlines()) == 1

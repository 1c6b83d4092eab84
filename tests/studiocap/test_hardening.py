"""Issue 19 at the command line: an existing session is refused before anything is
written, an overwrite replaces a session whole, one writer per take (and per
reconstruction output, from Python too); a Ctrl-C while the command line loads is one
line; outputs are read back strictly; a fit error that names no file gets the take."""

from __future__ import annotations

import hashlib
import os
import signal
import subprocess
import sys
import time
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


# -- a Ctrl-C while the command line loads ---------------------------------------------
#: A child inherits an ignored SIGINT (a run started as a background job of a shell without
#: job control), and Python then installs no KeyboardInterrupt handler: nothing to test.
needs_sigint = pytest.mark.skipif(signal.getsignal(signal.SIGINT) is signal.SIG_IGN,
                                  reason="SIGINT is ignored in this process (started as a background job), "
                                         "so its children get no KeyboardInterrupt handler to check")

_LOADING = """
import os, signal, sys, time
sys.argv[0] = "studiocap"  # as the console script
import studiocap  # installs the loading-time handlers first
os.kill(os.getpid(), getattr(signal, sys.argv[1]))
time.sleep(30)
"""


@pytest.mark.parametrize("sig", [pytest.param("SIGINT", marks=needs_sigint), "SIGTERM"])
def test_a_signal_while_the_command_line_loads_is_one_line(tmp_path, sig):
    p = subprocess.run([sys.executable, "-c", _LOADING, sig], capture_output=True, text=True, cwd=REPO, timeout=60)
    assert p.returncode == 130
    assert p.stderr.strip().splitlines() == ["studiocap: interrupted before the command started; nothing was written"]


@needs_sigint
def test_importing_studiocap_leaves_the_signals_alone():
    code = ("import signal, studiocap, studiocap.cli; print(signal.getsignal(signal.SIGINT) is signal.default_int_handler, "
            "signal.getsignal(signal.SIGTERM) is signal.SIG_DFL)")
    p = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=REPO, timeout=120)
    assert p.stdout.strip() == "True True", p.stderr


_COMMAND_HANDLERS = """
import signal, sys
sys.argv[0] = "studiocap"
import studiocap.cli
seen = []
studiocap.cli.COMMANDS = ("rig",)  # one command is enough to load
import studiocap.commands.rig as rig
rig.run = lambda args: seen.append((signal.getsignal(signal.SIGINT) is signal.default_int_handler,
                                    signal.getsignal(signal.SIGTERM) not in (signal.SIG_DFL, studiocap._interrupted_while_loading)))
studiocap.cli.main(["rig", "check", "x"])
print(seen, signal.getsignal(signal.SIGTERM) is signal.SIG_DFL)
"""


@needs_sigint
def test_the_command_runs_with_keyboard_interrupt_handlers():
    # while the command runs, SIGINT and SIGTERM raise KeyboardInterrupt (what it finished
    # is kept and said); the loading-time handlers are gone, SIGTERM's default is back after
    p = subprocess.run([sys.executable, "-c", _COMMAND_HANDLERS], capture_output=True, text=True, cwd=REPO, timeout=120)
    assert p.stdout.strip() == "[(True, True)] True", p.stdout + p.stderr


def _before_studiocap(err: str) -> bool:
    """A traceback of Python's own start-up (site, the editable-install finder, runpy),
    printed before the first line of studiocap runs: outside the package's reach."""
    return "Traceback" in err and "/studiocap/" not in err


@pytest.mark.parametrize("after_s", [0.05, 0.1, 0.2, 0.3])
def test_sigint_in_the_first_moments_of_record(tmp_path, after_s):
    out = tmp_path / "take"
    p = subprocess.Popen([sys.executable, "-m", "studiocap", "record", "sim:2", "--out", str(out), "--seconds", "5",
                          "--size", "32x24", "--quiet"], stderr=subprocess.PIPE, text=True, cwd=REPO,
                         preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL))
    time.sleep(after_s)
    p.send_signal(signal.SIGINT)
    _, err = p.communicate(timeout=60)
    if _before_studiocap(err):
        pytest.skip(f"the signal came during Python's own start-up, before studiocap's first line: {err.splitlines()[-1]}")
    assert "Traceback" not in err, err
    lines = err.strip().splitlines()
    assert p.returncode in (130, -signal.SIGINT) and len(lines) <= 1, err
    if lines:
        # interrupted while loading, before the recording started, or while recording
        assert ("before the command started; nothing was written" in lines[0]
                or "before the recording started; nothing was written" in lines[0] or "frame sets" in lines[0])
    if "nothing was written" in err:
        assert not os.path.lexists(out)


# -- strict reads of outputs, the reconstruction's lock and its named fit errors ------------
def test_evaluate_reads_report_json_strictly(tmp_path):
    from studiocap.evaluate import _report_iou

    (tmp_path / "report.json").write_text('{"frames": [{"frame": 0, "silhouette_iou": {"c0": NaN}}]}')
    with pytest.raises(ValueError, match="report.json: not valid JSON"):
        _report_iou(tmp_path, {0})
    (tmp_path / "report.json").write_text('{"frames": [{"frame": 0, "silhouette_iou": {"c0": "x"}}]}')
    with pytest.raises(ValueError, match="report.json: frame 0: silhouette_iou"):
        _report_iou(tmp_path, {0})
    (tmp_path / "report.json").unlink()
    os.mkfifo(tmp_path / "report.json")
    with pytest.raises(ValueError, match="report.json: cannot read: not a regular file"):
        _report_iou(tmp_path, {0})


def test_keypoints3d_readers_are_strict(tmp_path):
    from studiocap.export.keypoints3d import read_keypoints3d as read_easymocap
    from toolkit.fit.keypoints3d_file import read_keypoints3d

    p = tmp_path / "keypoints3d.json"
    p.write_text('{"format": "studiocap-keypoints3d/1", "names": ["a"], "frames": [{"frame": 0, "points": [[Infinity, 0, 0]]}]}')
    with pytest.raises(ValueError, match="keypoints3d.json: not valid JSON"):
        read_keypoints3d(p)
    p.write_text('{"format": "studiocap-keypoints3d/1", "names": ["a"], "frames": 3}')
    with pytest.raises(ValueError, match="keypoints3d.json: frames must be a list"):
        read_keypoints3d(p)
    d = tmp_path / "easymocap"
    d.mkdir()
    (d / "000000.json").write_text('[{"id": 0, "keypoints3d": [[NaN, 0, 0, 1]]}]')
    with pytest.raises(ValueError, match="000000.json: not valid JSON"):
        read_easymocap(d)
    (d / "000000.json").write_text('[{"id": 0, "keypoints3d": [[0, 0, 0, 1]]}]')
    with pytest.raises(ValueError, match=r"000000.json: not an EasyMocap keypoints3d file \(points of shape"):
        read_easymocap(d)


_HOLD_OUT = """
import sys, time
from toolkit.fileio import OutputLock
OutputLock(sys.argv[1]).acquire()
print("holding", flush=True)
time.sleep(60)
"""


def test_reconstruct_take_from_python_takes_the_output_lock(tmp_path):
    from studiocap.reconstruct import reconstruct_take
    from toolkit.fileio import OutputLock, OutputLocked

    out = tmp_path / "out"
    p = subprocess.Popen([sys.executable, "-c", _HOLD_OUT, str(out)], stdout=subprocess.PIPE, text=True, cwd=REPO)
    try:
        assert p.stdout.readline().strip() == "holding"
        with pytest.raises(OutputLocked, match=f"another studiocap process \\(pid {p.pid}\\)"):
            reconstruct_take(tmp_path / "no_take", out)
    finally:
        p.kill()
        p.wait()
    with OutputLock(out):  # reentrant: the command line holds it around reconstruct_take
        with pytest.raises(ValueError, match="no_take"):
            reconstruct_take(tmp_path / "no_take", out)


def test_a_fit_error_that_names_no_file_gets_the_take(tmp_path, monkeypatch):
    import importlib.util

    import studiocap.reconstruct as rec

    spec = importlib.util.spec_from_file_location("_tiny", Path(__file__).with_name("test_reconstruct.py"))
    tiny = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(tiny)
    take = tmp_path / "take"
    tiny.write_take(take, n=2, size=64)

    def no_actor(*a, **k):
        raise ValueError("masks: the visual hull holds 0 voxels; no actor found in the capture volume")

    monkeypatch.setattr(rec, "initialize_actor", no_actor)
    with pytest.raises(ValueError) as info:
        rec.reconstruct_take(take, tmp_path / "out", config=tiny.TINY, refine=False)
    msg = str(info.value)
    assert msg.startswith(f"{take}: init frame ") and "cameras " in msg and "holds 0 voxels" in msg

"""The console script: every fixed command exists, has --help, and user errors exit 2 in one line."""

from __future__ import annotations

import subprocess
import sys

import pytest

from studiocap.cli import COMMANDS, main


def test_fixed_commands_are_registered():
    assert {"demo", "simulate", "calibrate", "record", "ingest", "reconstruct", "rig"} <= set(COMMANDS)


@pytest.mark.parametrize("command", COMMANDS)
def test_every_subcommand_has_help(command, capsys):
    with pytest.raises(SystemExit) as exc:
        main([command, "--help"])
    assert exc.value.code == 0
    assert command in capsys.readouterr().out


def test_no_command_is_a_usage_error(capsys):
    with pytest.raises(SystemExit) as exc:
        main([])
    assert exc.value.code == 2


def test_console_script_module_runs():
    r = subprocess.run([sys.executable, "-m", "studiocap", "--version"], capture_output=True, text=True)
    assert r.returncode == 0
    assert r.stdout.startswith("studiocap ")


def test_user_error_is_one_line_exit_2(tmp_path):
    missing = tmp_path / "nope"
    r = subprocess.run(
        [sys.executable, "-m", "studiocap", "reconstruct", str(missing), "--out", str(tmp_path / "out")],
        capture_output=True, text=True,
    )
    assert r.returncode == 2
    assert "Traceback" not in r.stderr
    assert len(r.stderr.strip().splitlines()) == 1
    assert str(missing) in r.stderr or "not yet available" in r.stderr


@pytest.mark.parametrize(("value", "says"), [("-1:2", "frame numbers >= 0"), ("3:3", "A < B"), ("4:2", "A < B"),
                                             ("x:2", "must be A:B")])
def test_a_bad_frame_range_is_said_as_such(value, says, tmp_path, capsys):
    # "--frames -1:2" used to get argparse's "expected one argument" (the value starts with a dash)
    with pytest.raises(SystemExit) as exc:
        main(["reconstruct", str(tmp_path), "--out", str(tmp_path / "out"), "--frames", value])
    assert exc.value.code == 2
    err = capsys.readouterr().err
    assert "argument --frames" in err and says in err and value in err
    assert not (tmp_path / "out").exists()


def test_reconstruct_help_gives_the_fit_s_own_defaults(capsys):
    import re

    from studiocap.reconstruct import FitConfig

    with pytest.raises(SystemExit):
        main(["reconstruct", "--help"])
    text = " ".join(capsys.readouterr().out.split())
    cfg = FitConfig()
    for flag, value in (("--resolution", cfg.resolution), ("--fit-px", cfg.fit_px), ("--key-frames", cfg.k),
                        ("--stc-iterations", cfg.stc_iterations), ("--skeleton-iterations", cfg.skeleton_iterations)):
        m = re.search(re.escape(flag) + r"[^(]*\(default (\d+)\)", text)
        assert m and int(m.group(1)) == value, (flag, value)

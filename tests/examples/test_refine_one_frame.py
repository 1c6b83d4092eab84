"""Runs examples/refine_one_frame.py on a small scene."""

from __future__ import annotations

import re
import subprocess
import sys
from pathlib import Path

import pytest

SCRIPT = Path(__file__).resolve().parents[2] / "examples" / "refine_one_frame.py"


def run(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, str(SCRIPT), *args], capture_output=True, text=True, timeout=300)


def test_example_refines_the_bump_with_both_option_sets():
    res = run("--size", "64", "--subdivisions", "3")
    assert res.returncode == 0, res.stderr
    before = float(re.search(r"bump error before: ([\d.]+) mm", res.stdout).group(1))
    after = {m[0]: float(m[1]) for m in re.findall(r"(\w+): \d+ seeds, bump error after ([\d.]+) mm", res.stdout)}
    assert set(after) == {"defaults", "paper"}
    assert after["defaults"] < before and after["paper"] < before


def test_example_rejects_an_unknown_option(capsys):
    # in this process (the test above runs the script as a user would)
    from tests.conftest import run_example

    with pytest.raises(SystemExit) as info:
        run_example("refine_one_frame", ["--size", "64", "--option", "stencil=0.01"])
    assert info.value.code == 2
    assert "unknown refinement option(s) stencil" in capsys.readouterr().err

"""Shared fixtures: paths to ../shared data (skipped, saying why, where it is absent), and
small simulated footage that several test modules read (written once per session)."""

from __future__ import annotations

import os
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
SHARED = Path(os.environ.get("STUDIOCAP_SHARED", ROOT.parent / "shared"))


@pytest.fixture(scope="session")
def repo_root() -> Path:
    return ROOT


@pytest.fixture(scope="session")
def opencv_chessboard_dir() -> Path:
    """OpenCV's real chessboard photos, read in place from ../shared (never copied)."""
    d = SHARED / "data" / "opencv-chessboard"
    if not (d / "left01.jpg").is_file():
        pytest.skip(f"real chessboard images not found at {d} (they live in ../shared, absent from a user's clone)")
    return d


@pytest.fixture(scope="session")
def check_layout():
    """Run ``../shared/tools/check_layout.py KIND DIR [extra...]`` and assert it finds no problem.

    Where ``../shared`` is absent (a user's clone) the call skips the rest of the test,
    saying why; what the test checked before the call has run.
    """
    import subprocess
    import sys

    tool = SHARED / "tools" / "check_layout.py"

    def run(kind: str, path, *extra: str) -> str:
        if not tool.is_file():
            pytest.skip(f"the shared layout checker {tool} is absent (it lives in ../shared)")
        r = subprocess.run([sys.executable, str(tool), kind, str(path), *extra], capture_output=True, text=True)
        assert r.returncode == 0, r.stdout + r.stderr
        return r.stdout

    return run


@pytest.fixture(scope="session")
def small_calibration_footage(tmp_path_factory):
    """Board footage of three neighbouring studio cameras at 400 px, 36 frames, with colour
    responses (``studiocap.simulate.boards.write_calibration_footage``), written once.

    Returns ``(true_rig, folder)``; ``folder`` holds ``<cam>/`` image folders and
    ``board.toml``. Tests read it and never write into it (copy it to change it).
    """
    from studiocap.simulate.boards import write_calibration_footage
    from studiocap.simulate.rig import color_responses, studio_rig

    rig = studio_rig(size=(400, 400)).subset(["c0", "c1", "c2"])
    out = tmp_path_factory.mktemp("calibration_footage") / "calibration"
    write_calibration_footage(out, rig, n_frames=36, color_responses=color_responses(3), rng=2)
    return rig, out

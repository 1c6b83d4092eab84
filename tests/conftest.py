"""Shared fixtures: paths to ../shared data (skipped, saying why, where it is absent)."""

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

"""Real rigs of other tools, read in place from ../shared (skipped, saying why, where absent)."""

from __future__ import annotations

import os
from pathlib import Path

import pytest

SHARED = Path(os.environ.get("STUDIOCAP_SHARED", Path(__file__).resolve().parents[3].parent / "shared"))


@pytest.fixture(scope="session")
def qualisys_demo() -> Path:
    """Pose2Sim demo's Qualisys calibration ``Calib.qca.txt``."""
    p = SHARED / "data" / "pose2sim-demo" / "calibration" / "Calib.qca.txt"
    if not p.is_file():
        pytest.skip(f"the Pose2Sim demo's Qualisys calibration is not at {p} (it lives in ../shared)")
    return p


@pytest.fixture(scope="session")
def caliscope_demo() -> Path:
    """caliscope's own ``camera_array.toml`` of its 4-camera ChArUco session."""
    p = SHARED / "data" / "caliscope-4cam-charuco" / "camera_array.toml"
    if not p.is_file():
        pytest.skip(f"caliscope's camera_array.toml is not at {p} (it lives in ../shared)")
    return p

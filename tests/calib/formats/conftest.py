"""Real rigs of other tools, read in place from ../shared (skipped, saying why, where absent), and a camera given by hand."""

from __future__ import annotations

import os
from pathlib import Path
from typing import NamedTuple

import cv2
import numpy as np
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


class KnownCamera(NamedTuple):
    """A camera given by hand, and world points it sees with their pixels by ``cv2.projectPoints``."""

    K: np.ndarray  # (3, 3) [px]
    dist: np.ndarray  # (5,) k1 k2 p1 p2 k3
    rvec: np.ndarray  # (3,) world -> camera, Rodrigues
    t: np.ndarray  # (3,) world -> camera [m]
    size: tuple[int, int]  # (width, height) [px]
    X: np.ndarray  # (k, 3) world points [m]
    uv: np.ndarray  # (k, 2) their pixels [px]

    @property
    def R(self) -> np.ndarray:
        return cv2.Rodrigues(self.rvec)[0]

    @property
    def centre(self) -> np.ndarray:
        return -self.R.T @ self.t


@pytest.fixture
def known_camera() -> KnownCamera:
    """1280 x 720, fx 1000, fy 1004, k1 k2 p1 p2 k3 all non-zero, 3 m from the world origin."""
    K = np.array([[1000.0, 0.0, 641.5], [0.0, 1004.0, 357.25], [0.0, 0.0, 1.0]])
    dist = np.array([-0.12, 0.05, 0.0012, -0.0008, -0.01])
    rvec, t = np.array([1.9, 0.4, -0.3]), np.array([0.2, -0.1, 3.0])
    g = np.stack(np.meshgrid(np.linspace(-0.55, 0.55, 9), np.linspace(-0.3, 0.3, 7), [1.0]), -1).reshape(-1, 3)
    X_cam = np.concatenate([g * z for z in (2.0, 3.0, 4.5)])
    R = cv2.Rodrigues(rvec)[0]
    X = (X_cam - t) @ R  # R^T (X_cam - t), row by row
    uv = cv2.projectPoints(X.reshape(-1, 1, 3), rvec, t, K, dist)[0].reshape(-1, 2)
    return KnownCamera(K, dist, rvec, t, (1280, 720), X, uv)


@pytest.fixture
def refused():
    """``refused(path, match)``: reading ``path`` fails with one line that names it and matches ``match``."""
    from calib.formats import read_rig_any

    def check(path: Path, match: str) -> None:
        with pytest.raises(ValueError, match=match) as exc:
            read_rig_any(path)
        assert str(exc.value).startswith(str(path)) and "\n" not in str(exc.value), str(exc.value)

    return check

"""check_rig_axes: a +Z-up metre rig passes; millimetres, +Z down and a camera's frame are flagged."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from calib.formats import camera_up_vectors, check_rig_axes
from studiocap.simulate.rig import studio_rig
from toolkit.camera import Rig


def _world_change(rig: Rig, A: np.ndarray, b: np.ndarray) -> Rig:
    """The same cameras in a world X' = A X + b (A a rotation): R' = R A^T, t' = t - R' b."""
    cams = []
    for c in rig:
        R = c.R @ A.T
        cams.append(replace(c, R=R, t=c.t - R @ b))
    return Rig(cameras=tuple(cams))


@pytest.fixture(scope="module")
def rig():
    return studio_rig(n_cameras=4, size=(320, 240))


def test_good_rig(rig):
    assert check_rig_axes(rig) == []
    up = camera_up_vectors(rig)
    assert up.shape == (4, 3) and np.all(up[:, 2] > 0.7)


def test_millimetres(rig):
    mm = Rig(cameras=tuple(replace(c, t=c.t * 1000) for c in rig))
    assert [p.kind for p in check_rig_axes(mm)] == ["millimetres"]
    assert "look like millimetres" in check_rig_axes(mm)[0].message


def test_z_down(rig):
    flipped = _world_change(rig, np.diag([1.0, -1.0, -1.0]), np.zeros(3))  # half a turn about x
    (p,) = check_rig_axes(flipped)
    assert p.kind == "z_down" and "points to -Z" in p.message
    # upright cameras but every one below z = 0: the floor is above them
    low = _world_change(rig, np.eye(3), np.array([0.0, 0.0, -5.0]))
    (p,) = check_rig_axes(low)
    assert p.kind == "z_down" and "below z = 0" in p.message


def test_in_a_cameras_frame(rig):
    c0 = rig[0]
    own = _world_change(rig, c0.R, c0.t)  # world = camera 0's frame, +Y down
    assert [p.kind for p in check_rig_axes(own)] == ["z_not_up"]


def test_bad_arguments(rig):
    with pytest.raises(TypeError, match="rig must be a Rig"):
        check_rig_axes("rig")
    with pytest.raises(ValueError, match="max_distance_m"):
        check_rig_axes(rig, max_distance_m=0)

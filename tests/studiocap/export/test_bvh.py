"""Tests of studiocap.export.bvh: read back by the ``bvh`` library, joints within 1 mm."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from studiocap.export import Z_UP_TO_Y_UP
from studiocap.export.bvh import BVH_ROTATION_ORDER, bvh_text, write_bvh
from toolkit.body import JOINT_NAMES

bvh = pytest.importorskip("bvh", reason="the bvh reader is not installed (pip install 'studiocap[test]')")


def bvh_joint_positions(text: str) -> tuple[list[str], np.ndarray]:
    """Forward kinematics of a BVH file as read by the ``bvh`` library, studio frame."""
    m = bvh.Bvh(text)
    names = m.get_joints_names()
    pos = np.zeros((m.nframes, len(names), 3))
    for f in range(m.nframes):
        W = {}
        for i, n in enumerate(names):
            ch = m.joint_channels(n)
            d = dict(zip(ch, m.frame_joint_channels(f, n, ch)))
            T = np.eye(4)
            T[:3, 3] = np.array(m.joint_offset(n))
            if "Xposition" in d:
                T[:3, 3] += [d["Xposition"], d["Yposition"], d["Zposition"]]
            angles = [d[f"{a}rotation"] for a in BVH_ROTATION_ORDER]
            T[:3, :3] = Rotation.from_euler(BVH_ROTATION_ORDER, angles, degrees=True).as_matrix()
            parent = m.joint_parent(n)
            W[n] = (W[parent.name] if parent is not None else np.eye(4)) @ T
            pos[f, i] = Z_UP_TO_Y_UP.T @ W[n][:3, 3]
    return names, pos


def test_round_trip_joints_within_1mm(perf, tmp_path):
    p = tmp_path / "p.bvh"
    write_bvh(perf, p)
    names, pos = bvh_joint_positions(p.read_text())
    assert sorted(names) == sorted(JOINT_NAMES)
    order = [names.index(j) for j in JOINT_NAMES]
    assert np.abs(pos[:, order] - perf.joints).max() < 1e-3
    assert np.abs(pos[:, order] - perf.joints).max() < 1e-5  # in fact 6-decimal rounding only


def test_offsets_are_the_fitted_bones(perf):
    m = bvh.Bvh(bvh_text(perf))
    for j in ("elbow_l", "knee_r", "neck"):
        off = np.array(m.joint_offset(j))
        assert np.linalg.norm(off) == pytest.approx(np.linalg.norm(perf.offsets[JOINT_NAMES.index(j)]), abs=2e-6)
    assert m.frame_time == pytest.approx(1 / 25.0)
    assert m.nframes == len(perf.frames)
    assert m.joint_channels("root") == ["Xposition", "Yposition", "Zposition", "Zrotation", "Xrotation", "Yrotation"]
    assert m.joint_channels("knee_l") == ["Zrotation", "Xrotation", "Yrotation"]


def test_rotation_order_by_hand():
    # Z-X-Y intrinsic: R = Rz @ Rx @ Ry. A quarter turn about Z then about the new X
    # takes +Y to +Z... worked by hand: Rz(90) Rx(90) e_y = Rz(90) e_z = e_z.
    R = Rotation.from_euler(BVH_ROTATION_ORDER, [90, 90, 0], degrees=True).as_matrix()
    np.testing.assert_allclose(R @ [0, 1, 0], [0, 0, 1], atol=1e-12)
    Rz = Rotation.from_euler("z", 30, degrees=True).as_matrix()
    Rx = Rotation.from_euler("x", 20, degrees=True).as_matrix()
    Ry = Rotation.from_euler("y", 10, degrees=True).as_matrix()
    np.testing.assert_allclose(Rotation.from_euler("ZXY", [30, 20, 10], degrees=True).as_matrix(), Rz @ Rx @ Ry)


def test_bad_input():
    with pytest.raises(TypeError, match="perf must be a Performance"):
        bvh_text(None)


def test_a_gap_in_the_frames_holds_the_frame_before(perf):
    import dataclasses

    keep = [0, 1, 3, 4, 5]  # frame 2 missing
    sub = dataclasses.replace(perf, frames=perf.frames[keep], poses=perf.poses[keep], joints=perf.joints[keep],
                              local_rotations=perf.local_rotations[keep])
    m = bvh.Bvh(bvh_text(sub))
    assert m.nframes == 6
    assert m.frames[2] == m.frames[1] and m.frames[3] != m.frames[2]

"""Tests of toolkit.fit.chunks: the chunk plan and the stitching (pure)."""

from __future__ import annotations

import numpy as np
import pytest

from toolkit.fit.chunks import plan_chunks, stitch_chunks


def test_plan_covers_the_span_outward_from_the_start():
    plan = plan_chunks((0, 30), 10, length=8, overlap=3)
    fwd = [c for c in plan if c.frames[0] >= 10]
    bwd = [c for c in plan if c.frames[0] < 10]
    assert fwd[0].frames[0] == 10 and fwd[0].previous is None and fwd[0].anchor == 10
    assert sorted({f for c in plan for f in c.frames}) == list(range(30))
    for a, b in zip(fwd, fwd[1:]):
        assert b.previous == a.index and b.anchor == b.frames[0]
        assert a.frames[-3:] == b.frames[:3]  # the overlap
    assert bwd[0].frames[:2] == (9, 8) and bwd[0].anchor == 10 and bwd[0].previous == fwd[0].index
    assert all(c.frames == tuple(sorted(c.frames, reverse=True)) for c in bwd)


def test_plan_of_one_chunk_and_bad_arguments():
    assert [c.frames for c in plan_chunks((0, 5), 0, length=10, overlap=2)] == [(0, 1, 2, 3, 4)]
    with pytest.raises(ValueError, match="start_frame"):
        plan_chunks((0, 5), 5, length=2, overlap=0)
    with pytest.raises(ValueError, match="length"):
        plan_chunks((0, 5), 0, length=0, overlap=0)


def _joints(poses):
    return np.repeat(np.asarray(poses)[:, None, :3], 2, axis=1)


def test_stitch_switches_where_the_overlap_agrees_best():
    plan = plan_chunks((0, 12), 0, length=6, overlap=4)
    assert [c.frames for c in plan] == [tuple(range(10)), (6, 7, 8, 9, 10, 11)]
    p0 = np.zeros((10, 3))
    p1 = np.zeros((6, 3))
    p0[:, 0] = np.arange(10)
    p1[:, 0] = np.arange(6, 12)
    p1[[0, 1, 3], 0] += [0.5, 0.2, 0.1]  # the later chunk settles in: agrees exactly at frame 8
    st = stitch_chunks(plan, [p0, p1], [_joints(p0), _joints(p1)])
    assert st.frames.tolist() == list(range(12))
    ov = st.overlaps[0]
    assert ov.frames == (6, 7, 8, 9) and ov.switch == 8
    np.testing.assert_allclose(ov.disagreement_m, [0.5, 0.2, 0.0, 0.1])
    assert st.source.tolist() == [0] * 8 + [1] * 4
    np.testing.assert_array_equal(st.poses, np.concatenate([p0[:8], p1[2:]]))


def test_stitch_checks_shapes():
    plan = plan_chunks((0, 4), 0, length=4, overlap=0)
    with pytest.raises(ValueError, match="one array per chunk"):
        stitch_chunks(plan, [], [])
    with pytest.raises(ValueError, match="poses of chunk 0"):
        stitch_chunks(plan, [np.zeros((3, 2))], [np.zeros((4, 1, 3))])

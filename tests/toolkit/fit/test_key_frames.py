"""Tests of toolkit.fit.spatio_temporal.select_key_frames (farthest-point sampling in pose space)."""

import numpy as np
import pytest

from toolkit.fit.spatio_temporal import select_key_frames


def test_hand_worked_points_on_a_line():
    # Poses 0, 1, 2, 10 (1-D). Mean 3.25: farthest is 10 (index 3); then 0 (distance 10);
    # then the point farthest from {0, 10}: 2 (distance 2) beats 1 (distance 1).
    P = np.array([[0.0], [1.0], [2.0], [10.0]])
    np.testing.assert_array_equal(select_key_frames(P, 3), [3, 0, 2])


def test_first_pick_and_columns():
    P = np.array([[100.0, 0.0], [0.0, 0.0], [0.0, 1.0], [0.0, 5.0]])
    np.testing.assert_array_equal(select_key_frames(P, 2, first=1, columns=[1]), [1, 3])
    # Column 0 alone: 0 is far from everything.
    assert select_key_frames(P, 1, columns=[0])[0] == 0


def test_k_larger_than_the_take_and_duplicates():
    P = np.zeros((3, 4))
    idx = select_key_frames(P, 5)
    assert sorted(idx.tolist()) == [0, 1, 2]


def test_picks_are_distinct_and_spread():
    rng = np.random.default_rng(0)
    P = np.concatenate([rng.normal(0, 0.01, (50, 3)), rng.normal(1, 0.01, (50, 3))])
    idx = select_key_frames(P, 2)
    assert len(set(idx.tolist())) == 2
    assert (idx[0] < 50) != (idx[1] < 50)  # one from each cluster


@pytest.mark.parametrize(
    "args, kwargs, err, match",
    [
        ((np.zeros((0, 3)), 2), {}, ValueError, "at least one frame"),
        ((np.zeros(3), 2), {}, ValueError, r"poses must have shape"),
        ((np.zeros((3, 3)), 0), {}, ValueError, "k must be >= 1"),
        ((np.zeros((3, 3)), 2), dict(first=3), ValueError, "first must be <= 2"),
        ((np.zeros((3, 3)), 2), dict(columns=[5]), ValueError, "columns must index"),
    ],
)
def test_bad_input(args, kwargs, err, match):
    with pytest.raises(err, match=match):
        select_key_frames(*args, **kwargs)

"""Tests of toolkit.regions.grow_regions (Sect. 7.1 region growing)."""

import numpy as np
import pytest

from toolkit.mesh import icosphere
from toolkit.regions import grow_regions

# a strip of 4 triangles: vertices 0-1-2-3-4-5, edges along the strip
STRIP_F = np.array([[0, 1, 2], [1, 3, 2], [2, 3, 4], [3, 5, 4]])


def test_strip_by_hand():
    mask = np.array([1, 1, 0, 0, 1, 1], bool)
    # 0-1 joined by an edge; 4-5 joined; 1 and 4 are not neighbours (1's ring is 0, 2, 3)
    np.testing.assert_array_equal(grow_regions(STRIP_F, mask, n_vertices=6), [0, 0, -1, -1, 1, 1])


def test_connection_through_masked_vertex_only():
    mask = np.array([1, 0, 0, 1, 0, 1], bool)  # 0's neighbours 1, 2 unmasked; 3 and 5 are neighbours
    np.testing.assert_array_equal(grow_regions(STRIP_F, mask, n_vertices=6), [0, -1, -1, 1, -1, 1])


def test_min_size_drops_and_renumbers():
    mask = np.array([1, 0, 0, 1, 0, 1], bool)
    np.testing.assert_array_equal(grow_regions(STRIP_F, mask, n_vertices=6, min_size=2), [-1, -1, -1, 0, -1, 0])
    assert np.all(grow_regions(STRIP_F, mask, n_vertices=6, min_size=3) == -1)


def test_isolated_vertex_is_its_own_patch():
    mask = np.array([0, 0, 0, 0, 0, 0, 1], bool)
    np.testing.assert_array_equal(grow_regions(STRIP_F, mask, n_vertices=7), [-1] * 6 + [0])


def test_whole_and_empty_mask():
    V, F = icosphere(2)
    n = len(V)
    assert np.all(grow_regions(F, np.ones(n, bool), n_vertices=n) == 0)
    assert np.all(grow_regions(F, np.zeros(n, bool), n_vertices=n) == -1)
    assert grow_regions(np.zeros((0, 3), int), np.zeros(0, bool), n_vertices=0).shape == (0,)


def test_sphere_caps_and_band_invariants():
    V, F = icosphere(3)
    n = len(V)
    mask = np.abs(V[:, 2]) > 0.5  # two polar caps, separated by the unmasked equatorial band
    labels = grow_regions(F, mask, n_vertices=n)
    assert labels.shape == (n,) and labels.dtype == np.int64
    np.testing.assert_array_equal(labels >= 0, mask)
    assert set(labels[mask]) == {0, 1}
    assert len(set(labels[V[:, 2] > 0.5])) == 1 and len(set(labels[V[:, 2] < -0.5])) == 1
    # labels are ordered by each patch's smallest vertex index
    firsts = [np.flatnonzero(labels == k)[0] for k in (0, 1)]
    assert firsts[0] < firsts[1]
    # a patch is closed under masked adjacency: no edge joins two different labels
    e = np.vstack([F[:, [0, 1]], F[:, [1, 2]], F[:, [2, 0]]])
    both = mask[e[:, 0]] & mask[e[:, 1]]
    assert np.all(labels[e[both, 0]] == labels[e[both, 1]])
    # the band alone is one ring-shaped patch
    assert set(grow_regions(F, ~mask, n_vertices=n)[~mask]) == {0}


def test_input_not_mutated_and_int_mask_accepted():
    mask = np.array([1, 1, 0, 0, 1, 1], np.int64)
    m0 = mask.copy()
    a = grow_regions(STRIP_F, mask, n_vertices=6)
    np.testing.assert_array_equal(mask, m0)
    np.testing.assert_array_equal(a, grow_regions(STRIP_F, mask.astype(bool), n_vertices=6))


@pytest.mark.parametrize(
    "args, kwargs, match",
    [
        ((STRIP_F, np.ones(5, bool)), dict(n_vertices=6), r"mask must have shape \(6,\)"),
        ((STRIP_F, np.full(6, 0.5)), dict(n_vertices=6), "mask must be a boolean array"),
        ((STRIP_F, np.ones(6, bool)), dict(n_vertices=6, min_size=0), "min_size must be >= 1"),
        ((STRIP_F, np.ones(6, bool)), dict(n_vertices=6.0), "n_vertices must be an integer"),
        ((STRIP_F, np.ones(4, bool)), dict(n_vertices=4), r"F indices must lie in \[0, 4\)"),
        ((STRIP_F, np.zeros(4, bool)), dict(n_vertices=4), r"F indices must lie in \[0, 4\)"),
    ],
)
def test_bad_input(args, kwargs, match):
    with pytest.raises((ValueError, TypeError), match=match):
        grow_regions(*args, **kwargs)

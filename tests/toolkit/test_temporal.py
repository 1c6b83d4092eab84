"""Tests of toolkit.temporal.gaussian_filter_time (Sect. 7.3, temporal filtering)."""

import numpy as np
import pytest
from scipy.ndimage import gaussian_filter1d

from toolkit.temporal import gaussian_filter_time


def test_impulse_gives_normalized_gaussian():
    D = np.zeros(41)
    D[20] = 1.0
    out = gaussian_filter_time(D, sigma_frames=2.0)
    t = np.arange(41) - 20
    g = np.exp(-(t**2) / (2 * 2.0**2))
    g[np.abs(t) > 8] = 0  # truncate = 4 sigma
    np.testing.assert_allclose(out, g / g.sum(), atol=1e-12)
    assert out.sum() == pytest.approx(1.0)


def test_constant_and_linear_preserved_inside():
    T = 30
    D = np.tile(np.arange(T, dtype=float)[:, None], (1, 4)) * 0.01 + 0.2
    out = gaussian_filter_time(D, sigma_frames=1.5)
    # a linear ramp is preserved away from the ends (symmetric kernel)
    np.testing.assert_allclose(out[7:-7], D[7:-7], atol=1e-12)
    c = np.full((T, 5, 3), 0.03)
    np.testing.assert_allclose(gaussian_filter_time(c, sigma_frames=3.0), c, atol=1e-15)  # 'nearest' keeps ends


def test_axis_and_matches_scipy_and_reduces_noise():
    rng = np.random.default_rng(0)
    D = rng.normal(size=(6, 50))  # frames on axis 1
    out = gaussian_filter_time(D, sigma_frames=2.0, axis=1)
    np.testing.assert_allclose(out, gaussian_filter1d(D, 2.0, axis=1, mode="nearest"))
    assert out.std() < 0.5 * D.std()
    np.testing.assert_allclose(gaussian_filter_time(D.T, sigma_frames=2.0, axis=0), out.T)
    np.testing.assert_allclose(gaussian_filter_time(D, sigma_frames=2.0, axis=-1), out)


def test_missing_frames_filled_from_neighbours():
    D = np.full((9, 2), 0.5)
    D[4, 0] = np.nan
    out = gaussian_filter_time(D, sigma_frames=1.0)
    np.testing.assert_allclose(out, 0.5, atol=1e-12)  # not pulled towards 0
    ramp = np.arange(11, dtype=float)
    ramp[5] = np.nan
    np.testing.assert_allclose(gaussian_filter_time(ramp, sigma_frames=1.0)[5], 5.0, atol=1e-12)  # symmetric fill


def test_all_missing_series_stays_nan():
    D = np.ones((5, 3))
    D[:, 1] = np.nan
    out = gaussian_filter_time(D, sigma_frames=1.0)
    assert np.all(np.isnan(out[:, 1])) and np.allclose(out[:, [0, 2]], 1.0)


def test_zero_sigma_copy_and_not_mutated():
    D = np.arange(6.0)
    out = gaussian_filter_time(D, sigma_frames=0)
    np.testing.assert_array_equal(out, D)
    out[0] = 99
    assert D[0] == 0
    D2 = np.arange(6.0)
    gaussian_filter_time(D2, sigma_frames=1.0)
    np.testing.assert_array_equal(D2, np.arange(6.0))


def test_edge_cases_empty_and_single_frame():
    assert gaussian_filter_time(np.zeros((0, 4)), sigma_frames=1.0).shape == (0, 4)
    np.testing.assert_allclose(gaussian_filter_time(np.array([[1.0, 2.0]]), sigma_frames=3.0), [[1.0, 2.0]])


@pytest.mark.parametrize("mode", ["nearest", "reflect", "mirror", "wrap"])
def test_modes_preserve_mean_of_constant(mode):
    np.testing.assert_allclose(gaussian_filter_time(np.full(7, 2.0), sigma_frames=2.0, mode=mode), 2.0)


@pytest.mark.parametrize(
    "D, kwargs, match",
    [
        (np.zeros(5), dict(sigma_frames=-1.0), "sigma_frames must be >= 0"),
        (np.zeros(5), dict(sigma_frames=np.nan), "sigma_frames"),
        (np.zeros(5), dict(sigma_frames=1.0, axis=1), "axis must be <= 0"),
        (np.zeros(5), dict(sigma_frames=1.0, mode="constant"), "mode must be one of"),
        (np.array([0.0, np.inf]), dict(sigma_frames=1.0), "D must not hold infinite"),
        (np.float64(1.0), dict(sigma_frames=1.0), "at least one"),
        (np.array(["a"]), dict(sigma_frames=1.0), "D must be a numeric array"),
    ],
)
def test_bad_input(D, kwargs, match):
    with pytest.raises((ValueError, TypeError), match=match):
        gaussian_filter_time(D, **kwargs)

"""Tests of ingest.devices.protocol: frame-id arithmetic, frames, buffer pools."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from ingest.devices.protocol import (
    BufferPool,
    Counters,
    Frame,
    check_frame_id,
    frame_id_advance,
    frame_id_delta,
    frame_id_gap,
    frame_id_span,
)


@pytest.mark.parametrize(
    "fid,style,n,expected",
    [
        (65535, "gev16", 1, 1),  # wraps to 1: 0 is invalid in GigE Vision 1.x
        (65400, "gev16", 136, 1),
        (65400, "gev16", 135, 65535),
        (1, "gev16", 65535, 1),  # a full turn
        (2**32 - 1, "v4l2seq", 1, 0),
        (5, "u64", 3, 8),
        (2**64 - 1, "u64", 1, 0),
    ],
)
def test_advance_exact(fid, style, n, expected):
    assert frame_id_advance(fid, style, n) == expected


@pytest.mark.parametrize(
    "a,b,style,gap,delta",
    [
        (65535, 1, "gev16", 1, 1),
        (65534, 2, "gev16", 3, 3),
        (7, 7, "gev16", 0, 0),
        (8, 7, "gev16", 65534, -1),  # a frame that came late
        (2**32 - 1, 0, "v4l2seq", 1, 1),
        (10, 13, "u64", 3, 3),
        (13, 10, "u64", 2**64 - 3, -3),
    ],
)
def test_gap_and_delta_exact(a, b, style, gap, delta):
    assert frame_id_gap(a, b, style) == gap
    assert frame_id_delta(a, b, style) == delta


@given(st.integers(1, 65535), st.integers(0, 40000))
def test_gev16_round_trip(fid, n):
    # invariant: advancing by n then measuring the gap gives n back (mod the span)
    nxt = frame_id_advance(fid, "gev16", n)
    assert 1 <= nxt <= 65535
    assert frame_id_gap(fid, nxt, "gev16") == n % 65535
    assert frame_id_delta(fid, nxt, "gev16") == (n if n <= 65535 // 2 else n - 65535)


def test_spans():
    assert frame_id_span("gev16") == 65535 and frame_id_span("v4l2seq") == 2**32 and frame_id_span("u64") == 2**64


def test_frame_id_bad_input():
    with pytest.raises(ValueError, match="frame_id must be >= 1"):
        check_frame_id(0, "gev16")
    with pytest.raises(ValueError, match="frame_id must be <= 65535"):
        check_frame_id(65536, "gev16")
    with pytest.raises(ValueError, match="style must be one of"):
        frame_id_advance(1, "gev32")
    with pytest.raises(ValueError, match="n must be >= 0"):
        frame_id_advance(1, "u64", -1)
    with pytest.raises(TypeError, match="previous must be an integer"):
        frame_id_gap(1.5, 2, "u64")


def test_pool_and_frame_release():
    pool = BufferPool(2, (4, 5, 3))
    a, b = pool.acquire(), pool.acquire()
    assert a.shape == (4, 5, 3) and a.dtype == np.uint8 and pool.acquire() is None and pool.n_free == 0
    f = Frame("c0", a, 1, None, 10, "complete", pool.frame_release(a))
    with f:
        assert f.complete
    assert pool.n_free == 1
    f.release()  # idempotent: releasing twice must not double-free
    assert pool.n_free == 1
    g = Frame("c0", b, 2, 5, 11, "incomplete", pool.frame_release(b))
    d = g.detach()
    assert pool.n_free == 2 and d.image is not b and d.frame_id == 2 and not d.complete
    with pytest.raises(ValueError, match="released twice"):
        pool.release(a)
    with pytest.raises(ValueError, match="not a buffer of this pool"):
        pool.release(np.zeros((4, 5, 3), np.uint8))


def test_frame_and_pool_bad_input():
    with pytest.raises(ValueError, match="status must be one of"):
        Frame("c0", np.zeros((2, 2), np.uint8), 1, None, 0, "broken")
    with pytest.raises(ValueError, match="n_buffers must be >= 1"):
        BufferPool(0, (2, 2))
    assert Counters() == (0, 0, 0, 0)

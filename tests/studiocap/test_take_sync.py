"""Tests of studiocap/take_keypoints.py's sync estimate: a late camera found from the person's motion."""

from __future__ import annotations

from dataclasses import replace

import numpy as np

from studiocap.take_keypoints import TakeKeypoints, estimate_take_sync, keypoint_warnings
from toolkit.camera import look_at

F, K = 30, 13


def _cams():
    return [look_at(f"c{i}", [3.0 * np.cos(a), 3.0 * np.sin(a), 1.6], [0, 0, 1.0], size=(320, 240), focal_px=300.0)
            for i, a in enumerate(np.linspace(0, 2 * np.pi, 5, endpoint=False))]


def _kps(cams, motion: float, late: dict[int, int]) -> TakeKeypoints:
    rng = np.random.default_rng(0)
    body = rng.uniform([-0.2, -0.1, 0.1], [0.2, 0.1, 1.8], size=(K, 3))
    t = np.arange(F + 10)[:, None, None]
    X = body[None] + motion * np.concatenate([np.sin(0.35 * t), np.cos(0.25 * t), 0 * t], axis=2)  # (F+10, K, 3)
    uv = np.full((F, len(cams), K, 2), np.nan)
    for j, c in enumerate(cams):
        d = late.get(j, 0)
        for i in range(F):
            uv[i, j] = c.project(X[i + 5 + d]) + rng.normal(0, 0.5, (K, 2))  # frame i: instant i + 5 + d
    conf = np.ones(uv.shape[:3])
    names = tuple(c.name for c in cams)
    nan = np.full((F, K, 3), np.nan)
    return TakeKeypoints(names, np.arange(F), uv, conf, uv, conf, nan, np.zeros((F, K)), np.full((F, len(cams)), 2.0),
                         np.zeros((F, len(cams)), bool), np.zeros(len(cams)))


def test_a_late_camera_is_found_and_the_fix_is_said():
    cams = _cams()
    # camera 3's frame t - 2 shows the instant the others show at t: it is 2 frames early
    kps = _kps(cams, 0.08, {3: 2})
    sync = estimate_take_sync(kps, cams)
    assert sync is not None
    assert sync.late() == {"c3": -2}
    assert sync.gain["c3"] > 2.0
    said = keypoint_warnings(kps, sync=sync)
    assert any("--frame-offsets c3=-2" in w for w in said)


def test_a_person_standing_still_gives_no_offset_and_short_takes_are_not_judged():
    cams = _cams()
    still = _kps(cams, 0.0, {3: 2})
    sync = estimate_take_sync(still, cams)
    assert sync is not None and sync.late() == {} and sync.sentence() is None
    short = replace(still, frames=np.arange(10), detected_uv=still.detected_uv[:10],
                    detected_conf=still.detected_conf[:10])
    assert estimate_take_sync(short, cams) is None
    gaps = replace(still, frames=np.arange(F) * 2)
    assert estimate_take_sync(gaps, cams) is None


def test_a_camera_that_slips_during_the_take_is_not_shifted_but_said():
    cams = _cams()
    kps = _kps(cams, 0.08, {})
    # camera 3 drops two frames at frame 12: from there its frame t shows the instant t + 2
    slipped = _kps(cams, 0.08, {3: 2})
    uv = kps.detected_uv.copy()
    uv[12:, 3] = slipped.detected_uv[12:, 3]
    kps = replace(kps, detected_uv=uv)
    sync = estimate_take_sync(kps, cams)
    assert sync is not None and sync.late() == {}
    # the whole take finds -2, the first half 0, the second -2: no offset proposed, and said
    assert sync.unconfirmed == {"c3": (-2, 0, -2)}
    assert "no offset proposed" in sync.sentence() and "--frame-offsets" not in sync.sentence()
    assert any("c3 -2 over the whole take" in w for w in keypoint_warnings(kps, sync=sync))

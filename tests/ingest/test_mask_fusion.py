"""Tests of ingest/mask_fusion.py (issue 15): lossy footage's silhouettes fused with the neighbouring frames'."""

from __future__ import annotations

import cv2
import numpy as np

from ingest.background import LOSSY_OPTIONS, clean_mask, foreground_evidence, subtract_background
from ingest.mask_fusion import CLEAN_OPTIONS, MaskStream, fuse_evidence
from tests.ingest.test_background_lossy import _h264, iou


def _moving(n: int = 6, h: int = 96, w: int = 128, seed: int = 1):
    """A textured plate and a striped person (a body and a thin arm) moving 2 px a frame:
    (plate, images, true masks)."""
    rng = np.random.default_rng(seed)
    yy, xx = np.mgrid[0:h, 0:w]
    plate = np.dstack([110 + 20 * np.sin(xx / 7.0), 120 + 15 * np.cos(yy / 9.0), 90 + 0 * xx]).astype(float)
    images, truths = [], []
    for k in range(n):
        cx = 0.4 * w + 2 * k
        t = ((yy - h / 2) / (0.34 * h)) ** 2 + ((xx - cx) / (0.14 * w)) ** 2 <= 1
        t |= (np.abs(yy - 0.4 * h) <= 1.5) & (np.abs(xx - cx) <= 0.3 * w)
        person = np.dstack([170 + 40 * ((xx // 5 + yy // 5) % 2), 60 + 0 * xx, 50 + 10 * np.sin(yy / 3.0)])
        img = np.where(t[..., None], person, plate)
        images.append(np.clip(np.rint(img + rng.normal(0, 2.0, img.shape)), 0, 255).astype(np.uint8))
        truths.append(t)
    return np.clip(np.rint(plate), 0, 255).astype(np.uint8), images, truths


def _run(stream: MaskStream, frames: dict[int, np.ndarray]) -> list[tuple[int, np.ndarray]]:
    out = []
    for i, img in frames.items():
        out += stream.push(i, img)
    return out + stream.finish()


def test_without_fusion_or_edge_refinement_the_masks_are_subtract_background_s():
    plate, images, _ = _moving(n=3)
    for options, fuse in ((LOSSY_OPTIONS, False), ({}, True), ({**LOSSY_OPTIONS, "edge_radius_px": 0}, True)):
        got = _run(MaskStream(plate, options, fuse=fuse), dict(enumerate(images)))
        assert [i for i, _ in got] == [0, 1, 2]
        for (i, m), img in zip(got, images):
            assert np.array_equal(m, subtract_background(img, plate, **options))


def test_evidence_is_the_mask_before_its_clean_up():
    plate, images, _ = _moving(n=1)
    e = foreground_evidence(images[0], plate, edge_radius_px=2)
    # the guided filter's local affine fit may overshoot 0 and 1 by a little
    assert e.dtype == np.float32 and e.shape == images[0].shape[:2] and -0.25 <= e.min() and e.max() <= 1.25
    assert ((e > 0.05) & (e < 0.95)).any()  # soft along the outline
    binary = foreground_evidence(images[0], plate)
    assert set(np.unique(binary)) <= {0.0, 1.0}
    # a frame without neighbours is left as it is
    assert fuse_evidence(e, images[0][..., 1], []) is e


def test_fusion_follows_the_motion_and_helps_h264_masks():
    plate, images, truths = _moving(n=6)
    dec = _h264([plate, plate] + images, crf=30)
    plate_d, frames = dec[0], dec[2:]
    single = [subtract_background(f, plate_d, **LOSSY_OPTIONS) for f in frames]
    fused = _run(MaskStream(plate_d, LOSSY_OPTIONS), dict(enumerate(frames)))
    assert [i for i, _ in fused] == list(range(6))
    a = [iou(m, t) for m, t in zip(single, truths)]
    b = [iou(m, t) for (_, m), t in zip(fused, truths)]
    # the person moves 2 px a frame: neighbours not moved onto the frame would blur the
    # outline (here 0.906 -> 0.910 mean, 0.884 -> 0.889 worst at CRF 30 on 128 px)
    assert np.mean(b) > np.mean(a) and min(b) >= min(a) - 0.005, (a, b)


def test_a_dropped_frame_breaks_the_neighbourhood_and_every_frame_gets_its_mask():
    plate, images, _ = _moving(n=5)
    opts = dict(LOSSY_OPTIONS)
    got = _run(MaskStream(plate, opts), {0: images[0], 1: images[1], 3: images[3], 4: images[4]})
    assert [i for i, _ in got] == [0, 1, 3, 4]
    # frame 1 had no next neighbour and frame 3 no previous one: each is fused with one frame,
    # as the first and the last frame of a camera are
    ev = {k: v for k, v in opts.items() if k not in CLEAN_OPTIONS}
    e0, e1 = (foreground_evidence(images[i], plate, **ev) for i in (0, 1))
    y0, y1 = (cv2.cvtColor(images[i], cv2.COLOR_RGB2GRAY) for i in (0, 1))
    want = clean_mask(fuse_evidence(e1, y1, [(e0, y0)]) > 0.5, max_hole_px=opts["max_hole_px"])
    assert np.array_equal(got[1][1], want)

"""Tests of the lossy-footage options of ingest/background.py (Sect. 4, issue 15): the edge refinement."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from ingest.background import LOSSY_OPTIONS, refine_mask_edges, subtract_background


def iou(a: np.ndarray, b: np.ndarray) -> float:
    return float((a & b).sum() / max((a | b).sum(), 1))


def _scene(h: int = 96, w: int = 96, seed: int = 0) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """A textured plate, a textured ellipse with two thin arms on it: (image, plate, truth)."""
    rng = np.random.default_rng(seed)
    yy, xx = np.mgrid[0:h, 0:w]
    plate = np.dstack([110 + 20 * np.sin(xx / 7.0), 120 + 15 * np.cos(yy / 9.0), 90 + 0 * xx]).astype(float)
    truth = ((yy - h / 2) / (0.36 * h)) ** 2 + ((xx - w / 2) / (0.18 * w)) ** 2 <= 1
    truth |= (np.abs(yy - 0.4 * h) <= 2) & (np.abs(xx - w / 2) <= 0.42 * w)
    person = np.dstack([170 + 40 * ((xx // 6 + yy // 6) % 2), 60 + 0 * xx, 50 + 10 * np.sin(yy / 3.0)]).astype(float)
    img = np.where(truth[..., None], person, plate)
    noisy = lambda a: np.clip(np.rint(a + rng.normal(0, 2.0, a.shape)), 0, 255).astype(np.uint8)  # noqa: E731
    return noisy(img), noisy(plate), truth


def _h264(frames: list[np.ndarray], crf: int = 30) -> list[np.ndarray]:
    """Encode and decode RGB frames through libx264 (yuv420p) with PyAV."""
    av = pytest.importorskip("av")
    import tempfile

    from studiocap.freeview import write_video

    with tempfile.TemporaryDirectory() as d:
        path = write_video(frames, Path(d) / "clip.mp4", fps=25, crf=crf)
        with av.open(str(path)) as c:
            return [f.to_ndarray(format="rgb24") for f in c.decode(video=0)]


def test_refine_mask_edges_keeps_a_clean_outline_and_smooths_notches():
    img, plate, truth = _scene()
    # an exact mask on a strong edge of the difference stays where it is
    assert iou(refine_mask_edges(truth, img, plate), truth) > 0.99
    # one-pixel notches and spurs along the outline, as a codec leaves them, go
    rough = truth.copy()
    edge = np.argwhere(truth & ~np.roll(truth, 1, axis=1))[::3]
    rough[edge[:, 0], edge[:, 1]] = False
    rough[edge[:, 0], np.maximum(edge[:, 1] - 2, 0)] = True
    assert iou(refine_mask_edges(rough, img, plate), truth) > iou(rough, truth) + 0.01
    with pytest.raises(ValueError, match="radius_px"):
        refine_mask_edges(truth, img, plate, radius_px=0)
    with pytest.raises(ValueError, match="mask"):
        refine_mask_edges(truth[:-1], img, plate)
    with pytest.raises(ValueError, match="eps"):
        refine_mask_edges(truth, img, plate, eps=0.0)


def test_edge_refinement_helps_h264_silhouettes_and_is_off_for_lossless():
    img, plate, truth = _scene()
    assert subtract_background(img, plate).tolist() == subtract_background(img, plate, edge_radius_px=0).tolist()
    dec = _h264([plate, plate, img, img])
    plate_d, img_d = dec[0], dec[3]
    without = {**LOSSY_OPTIONS, "edge_radius_px": 0}
    a = iou(subtract_background(img_d, plate_d, **without), truth)
    b = iou(subtract_background(img_d, plate_d, **LOSSY_OPTIONS), truth)
    assert LOSSY_OPTIONS["edge_radius_px"] > 0
    # CRF 30 on 96 px: 0.940 -> 0.943 here; never a loss beyond rounding
    assert b >= a - 0.002 and b > 0.92, (a, b)

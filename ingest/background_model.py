"""Backgrounds without a clean plate: a plate estimated from the take itself (paper Sect. 4).

The paper's silhouettes come from background subtraction against a clean plate of the
empty studio. Footage recorded elsewhere often has none (the Pose2Sim demo, most lab
recordings). :func:`background_from_frames` estimates the plate from the take itself:
the per-pixel median of frames sampled over the take, where the person moves. Where
the person stays for half the samples or more the median shows the person, not the
studio; two checks say where:

- with person masks of the samples (e.g. :mod:`ingest.segmentation`), those pixels are
  left out of the median, and a pixel that is person in every sample is reported as
  never uncovered (``TakeBackground.uncovered`` False): its plate value is a guess;
- without them, ``TakeBackground.ambiguous`` marks pixels that differ from the median
  in 35 % or more of the samples: there the median is close to breaking down (the
  person stood there about half of the time), either way.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any, NamedTuple

import cv2
import numpy as np

from toolkit.checks import check_image, check_image_mask, check_nonnegative

__all__ = ["TakeBackground", "background_from_frames", "AMBIGUOUS_FRACTION"]

#: Pixels differing from the median in at least this fraction of the samples are flagged.
AMBIGUOUS_FRACTION = 0.35


class TakeBackground(NamedTuple):
    """A clean plate estimated from a take.

    Attributes
    ----------
    plate : (h, w, 3) uint8
        Per-pixel median of the samples (of the samples where the pixel was not
        person, when masks were given).
    uncovered : (h, w) bool
        False where the person covers the pixel in every sample (masks given), i.e.
        the plate there is the person; all True without masks.
    ambiguous : (h, w) bool
        Pixels that differ from the plate (by more than ``threshold`` levels) in
        :data:`AMBIGUOUS_FRACTION` of the samples or more.
    samples : int
        Images the median was taken over.
    """

    plate: np.ndarray
    uncovered: np.ndarray
    ambiguous: np.ndarray
    samples: int

    def report(self, cam: str) -> str | None:
        """One line saying where the plate is not trustworthy, or None if nowhere."""
        h, w = self.plate.shape[:2]
        parts = []
        bad = ~self.uncovered
        if bad.any():
            ys, xs = np.nonzero(bad)
            parts.append(f"the person never moved off {int(bad.sum())} px ({100 * bad.mean():.1f}% of the image, "
                         f"x {xs.min()}..{xs.max()}, y {ys.min()}..{ys.max()}): the plate there is a guess")
        amb = self.ambiguous & self.uncovered
        if amb.mean() > 0.001:
            n, lab, stats, _ = cv2.connectedComponentsWithStats(amb.astype(np.uint8), connectivity=8)
            big = 1 + int(np.argmax(stats[1:, cv2.CC_STAT_AREA]))
            x, y, bw, bh, area = (int(v) for v in stats[big])
            parts.append(f"{int(amb.sum())} px ({100 * amb.mean():.1f}% of the image; the largest region "
                         f"{area} px at x {x}..{x + bw - 1}, y {y}..{y + bh - 1}) differ from the estimated plate in "
                         f"{100 * AMBIGUOUS_FRACTION:.0f}%+ of {self.samples} frames: the person may have stood there "
                         "about half the take (or the scene changed)")
        return f"camera {cam!r}: " + "; ".join(parts) if parts else None


def background_from_frames(images: Sequence[Any], *, person_masks: Sequence[Any] | None = None,
                           threshold: float = 20.0, rows_per_chunk: int = 64) -> TakeBackground:
    """The studio behind a moving person: per-pixel median over ``images``.

    Parameters
    ----------
    images : sequence of (h, w, 3) uint8
        Frames of one camera sampled over the take (a few dozen spread over it are
        enough; the median breaks down where the person covers a pixel in half of them).
    person_masks : sequence of (h, w) bool, optional
        One per image: pixels to leave out of the median (the person, e.g. from a
        person segmentation, dilated a little).
    threshold : float
        Colour difference [levels] beyond which a sample counts as differing from the
        plate (for ``ambiguous``).
    rows_per_chunk : int
        Image rows processed at once (bounds the memory of the masked median).

    Returns
    -------
    TakeBackground
    """
    imgs = list(images)
    if not imgs:
        raise ValueError("images must hold at least one frame")
    first = check_image(imgs[0], name="images[0]")
    h, w = first.shape[:2]
    stack = np.empty((len(imgs), h, w, 3), np.uint8)
    for i, im in enumerate(imgs):
        a = np.asarray(im)
        if a.shape != first.shape:
            raise ValueError(f"images[{i}] must have shape {first.shape} like images[0], got {a.shape}")
        stack[i] = a if a.dtype == np.uint8 else np.clip(np.rint(a), 0, 255)
    thr = check_nonnegative(threshold, name="threshold")
    uncovered = np.ones((h, w), bool)
    if person_masks is None:
        plate = np.median(stack, axis=0).round().astype(np.uint8)
    else:
        pm = list(person_masks)
        if len(pm) != len(imgs):
            raise ValueError(f"person_masks must hold one mask per image ({len(imgs)}), got {len(pm)}")
        person = np.stack([check_image_mask(m, name=f"person_masks[{i}]", shape=(h, w)) for i, m in enumerate(pm)])
        uncovered = ~person.all(axis=0)
        plate = np.empty((h, w, 3), np.uint8)
        step = max(1, int(rows_per_chunk))
        for y0 in range(0, h, step):
            s = stack[:, y0:y0 + step].astype(np.float32)
            p = person[:, y0:y0 + step]
            # a pixel covered in every sample keeps its plain median (a guess, reported)
            p = p & ~p.all(axis=0, keepdims=True)
            s[p] = np.nan
            plate[y0:y0 + step] = np.rint(np.nanmedian(s, axis=0)).astype(np.uint8)
    diff = np.zeros((h, w), np.int32)
    for im in stack:
        d = np.linalg.norm(im.astype(np.float32) - plate, axis=2)
        diff += d > thr
    ambiguous = diff >= AMBIGUOUS_FRACTION * len(imgs)
    return TakeBackground(plate=plate, uncovered=uncovered, ambiguous=ambiguous, samples=len(imgs))

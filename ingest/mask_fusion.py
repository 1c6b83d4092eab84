"""Silhouettes of lossy footage averaged with the neighbouring frames' (beyond the paper).

A lossy codec (H.264's B-frames most) leaves each frame's outline a pixel off in its own
way: the fingers' colour replaced by the floor's, a limb's colour bled into the shadow
beside it. The person moves little between two frames, so the neighbours' evidence, moved
onto this frame by the optical flow between the frames, votes with this frame's: the
guided-filter evidence of :func:`ingest.background.foreground_evidence` of frames
``t - 1``, ``t`` and ``t + 1``, the neighbours warped by the dense optical flow of the luma
(DIS, Kroeger et al. 2016, ``cv2.DISOpticalFlow`` at its "medium" preset; Farneback's flow
gave worst frames within 0.002 at 1.6x the CPU), averaged with weights 1/4, 1/2, 1/4 and
thresholded at one half, then cleaned as :func:`ingest.background.subtract_background`
cleans (measured in ``docs/EXPERIMENTS.md``, issue 15). The flow is computed in the box
around the person's evidence in the three frames only.

:class:`MaskStream` runs this over one camera's frames in order, as the importer reads them:
a frame's mask is ready once its next frame has been read (or the footage has ended, or
the next frame was dropped).
"""

from __future__ import annotations

import inspect
from collections.abc import Mapping
from typing import Any

import cv2
import numpy as np

from .background import clean_mask, foreground_evidence, subtract_background

__all__ = ["fuse_evidence", "MaskStream", "CLEAN_OPTIONS"]

#: The options of :func:`ingest.background.subtract_background` that belong to its clean-up
#: (the keywords of :func:`ingest.background.clean_mask`); the others are :func:`foreground_evidence`'s.
CLEAN_OPTIONS = tuple(p.name for p in inspect.signature(clean_mask).parameters.values() if p.kind is p.KEYWORD_ONLY)

_MARGIN_PX = 16


def _flow(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """The dense optical flow from luma ``a`` to luma ``b``, ``(h, w, 2)`` float32 [px]."""
    return cv2.DISOpticalFlow_create(cv2.DISOPTICAL_FLOW_PRESET_MEDIUM).calc(a, b, None)


def _luma(image: np.ndarray) -> np.ndarray:
    return cv2.cvtColor(np.ascontiguousarray(image, dtype=np.uint8), cv2.COLOR_RGB2GRAY)


def _box(*evidence: np.ndarray) -> tuple[int, int, int, int] | None:
    """The bounding box of the evidence of all frames, grown by a margin, or None."""
    any_ = np.zeros(evidence[0].shape, bool)
    for e in evidence:
        any_ |= e > 0
    if not any_.any():
        return None
    ys, xs = np.nonzero(any_.any(axis=1))[0], np.nonzero(any_.any(axis=0))[0]
    h, w = any_.shape
    return (max(int(ys[0]) - _MARGIN_PX, 0), min(int(ys[-1]) + _MARGIN_PX + 1, h),
            max(int(xs[0]) - _MARGIN_PX, 0), min(int(xs[-1]) + _MARGIN_PX + 1, w))


def fuse_evidence(evidence: np.ndarray, luma: np.ndarray,
                  neighbours: list[tuple[np.ndarray, np.ndarray]], *, weight: float = 0.25) -> np.ndarray:
    """This frame's evidence averaged with its neighbours', moved onto this frame.

    Parameters
    ----------
    evidence : (h, w) float32
        This frame's :func:`ingest.background.foreground_evidence`.
    luma : (h, w) uint8
        This frame's luma.
    neighbours : list of ((h, w) float32, (h, w) uint8)
        The evidence and luma of the neighbouring frames (none, one or two).
    weight : float, default 0.25
        Each neighbour's weight; this frame's is 1/2, and the weights are normalized.

    Returns
    -------
    (h, w) float32
        The fused evidence; a pixel above one half is person.
    """
    if not neighbours:
        return evidence
    box = _box(evidence, *(e for e, _ in neighbours))
    if box is None:
        return evidence
    y0, y1, x0, x1 = box
    total = 0.5 * evidence[y0:y1, x0:x1]
    norm = 0.5 + weight * len(neighbours)
    gy, gx = np.mgrid[y0:y1, x0:x1].astype(np.float32)
    here = np.ascontiguousarray(luma[y0:y1, x0:x1])
    for e_n, luma_n in neighbours:
        # the flow from this frame to the neighbour: pixel (x, y) here is (x, y) + flow there
        flow = _flow(here, np.ascontiguousarray(luma_n[y0:y1, x0:x1]))
        warped = cv2.remap(e_n[y0:y1, x0:x1], gx - x0 + flow[..., 0], gy - y0 + flow[..., 1],
                           interpolation=cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE)
        total += weight * warped
    out = evidence.copy()
    out[y0:y1, x0:x1] = total / norm
    return out


class MaskStream:
    """Masks of one camera's frames, pushed in order, each fused with its neighbours'.

    Parameters
    ----------
    plate : (h, w, 3) uint8
        The camera's clean plate.
    options : mapping
        Options of :func:`ingest.background.subtract_background`.
    fuse : bool
        Fuse each frame with its neighbours (:func:`fuse_evidence`). Without it, or where
        the options do not refine the outline (``edge_radius_px`` 0: the evidence is 0 or
        1, lossless footage), a pushed frame's mask is ready at once and the same as
        :func:`ingest.background.subtract_background`'s.

    Examples
    --------
    ``for i, img in frames: for j, m in stream.push(i, img): write(j, m)``, then the same
    for ``stream.finish()``.
    """

    def __init__(self, plate: np.ndarray, options: Mapping[str, Any], *, fuse: bool = True) -> None:
        self.plate = plate
        self.options = dict(options)
        self.fuse = bool(fuse) and int(self.options.get("edge_radius_px", 0)) > 0
        self._clean = {k: self.options[k] for k in CLEAN_OPTIONS if k in self.options}
        self._evidence_options = {k: v for k, v in self.options.items() if k not in CLEAN_OPTIONS}
        # (index, evidence, luma): the frame read whose mask is not out yet, and the frame
        # just before it (None after a gap or at the start)
        self._pending: tuple[int, np.ndarray, np.ndarray] | None = None
        self._before: tuple[int, np.ndarray, np.ndarray] | None = None

    def push(self, index: int, image: np.ndarray) -> list[tuple[int, np.ndarray]]:
        """Read frame ``index``; returns the ``(frame, mask)`` pairs now ready."""
        if not self.fuse:
            return [(index, subtract_background(image, self.plate, **self.options))]
        out = []
        if self._pending is not None and self._pending[0] != index - 1:
            out += self.finish()  # a gap (a dropped frame): the pending frame has no next neighbour
        frame = (index, foreground_evidence(image, self.plate, **self._evidence_options), _luma(image))
        if self._pending is not None:
            out.append(self._emit(self._pending, frame))
            self._before = self._pending
        self._pending = frame
        return out

    def finish(self) -> list[tuple[int, np.ndarray]]:
        """The mask still pending (the last frame's, or after a gap the frame before it)."""
        if self._pending is None:
            return []
        out = [self._emit(self._pending, None)]
        self._pending = self._before = None
        return out

    def _emit(self, frame: tuple[int, np.ndarray, np.ndarray],
              after: tuple[int, np.ndarray, np.ndarray] | None) -> tuple[int, np.ndarray]:
        i, e, y = frame
        neighbours = [(n[1], n[2]) for n in (self._before, after) if n is not None]
        return i, clean_mask(fuse_evidence(e, y, neighbours) > 0.5, **self._clean)

"""Pixels for simulated cameras: frame sources and the bar code of the exposure index.

:class:`PatternSource` is a precomputed smooth texture shifted per frame, with the
exposure index encoded as a bar code in the top rows (cheap at 1004x1004: one copy per
frame; :func:`decode_frame_number` reads the index back, also after JPEG), and
:class:`TakeSource` serves the frames of an existing take. Both fill a buffer of the
camera's pool in place (:class:`FrameSource`). Used by
:class:`ingest.devices.simulated.SimulatedCamera` (paper Sect. 4, the recording studio,
simulated).
"""

from __future__ import annotations

from typing import Any, Protocol

import cv2
import numpy as np

from toolkit.checks import check_int, check_rng

__all__ = ["FrameSource", "PatternSource", "TakeSource", "decode_frame_number", "BAR_BITS"]

BAR_BITS = 24  # exposure index bits encoded in the pattern's top rows
_BAR_BITS = BAR_BITS


class FrameSource(Protocol):
    """Pixels for exposure ``index``: ``render(index, out)`` fills ``out`` in place."""

    size: tuple[int, int]
    channels: int

    def render(self, index: int, out: np.ndarray) -> None: ...


def _encode_bars(img: np.ndarray, value: int) -> None:
    h, w = img.shape[:2]
    bw = max(1, w // _BAR_BITS)
    bits = min(_BAR_BITS, w // bw)
    bh = max(1, min(8, h // 4))
    for b in range(bits):
        img[:bh, b * bw:(b + 1) * bw] = 255 if (value >> b) & 1 else 0


def decode_frame_number(image: Any) -> int:
    """The exposure index a :class:`PatternSource` encoded in ``image`` (also after JPEG).

    Parameters
    ----------
    image : (h, w, 3) or (h, w) uint8

    Returns
    -------
    int
        The index modulo ``2 ** bits`` where ``bits = min(24, w)``.
    """
    img = np.asarray(image)
    if img.ndim not in (2, 3) or img.dtype != np.uint8:
        raise ValueError(f"image must be (h, w) or (h, w, 3) uint8, got {img.shape} {img.dtype}")
    grey = img if img.ndim == 2 else img.mean(axis=2)
    h, w = grey.shape
    bw = max(1, w // _BAR_BITS)
    bits = min(_BAR_BITS, w // bw)
    bh = max(1, min(8, h // 4))
    value = 0
    for b in range(bits):
        if grey[:bh, b * bw:(b + 1) * bw].mean() > 127:
            value |= 1 << b
    return value


class PatternSource:
    """A smooth random texture shifted by ``step_px`` per frame, the exposure index in the top rows.

    Cheap at 1004x1004 RGB: the texture (twice the image width) is made once; each frame
    is one slice copy into the pool buffer plus the bar code.

    Parameters
    ----------
    size : (int, int)
        ``(width, height)`` [px].
    channels : {3, 1}
        3 for RGB8, 1 for Mono8.
    step_px : int
        Horizontal shift per frame [px].
    rng : Generator, int or None
        Seeds the texture.
    """

    def __init__(self, size: tuple[int, int], *, channels: int = 3, step_px: int = 7,
                 rng: np.random.Generator | int | None = 0) -> None:
        w, h = (check_int(int(s), name="size", minimum=1) for s in size)
        if channels not in (1, 3):
            raise ValueError(f"channels must be 1 or 3, got {channels!r}")
        self.size = (w, h)
        self.channels = channels
        self.step_px = check_int(step_px, name="step_px", minimum=0)
        gen = check_rng(rng)
        # smooth noise: coarse random grid upsampled (cv2.resize is the fast library path)
        coarse = gen.integers(0, 256, size=(max(2, h // 16), max(2, (2 * w) // 16), channels), dtype=np.uint8)
        tex = cv2.resize(coarse, (2 * w, h), interpolation=cv2.INTER_CUBIC)
        tex = tex.reshape(h, 2 * w, channels)
        ramp = (np.arange(2 * w) * 64 // max(1, 2 * w)).astype(np.uint8)
        tex = cv2.add(tex, np.broadcast_to(ramp[None, :, None], tex.shape).copy()).reshape(h, 2 * w, channels)
        self._texture = tex if channels == 3 else tex[..., 0].copy()

    def render(self, index: int, out: np.ndarray) -> None:
        w, _ = self.size
        off = (int(index) * self.step_px) % w
        np.copyto(out, self._texture[:, off:off + w])
        _encode_bars(out, int(index))

    def image(self, index: int) -> np.ndarray:
        """A new image of exposure ``index`` (``render`` into a fresh array)."""
        w, h = self.size
        out = np.empty((h, w, 3) if self.channels == 3 else (h, w), np.uint8)
        self.render(index, out)
        return out


class TakeSource:
    """The frames of one camera of an existing take (``ingest.take.Take``), looped.

    A frame the take's camera dropped comes out black.
    """

    def __init__(self, take: Any, cam: str, *, loop: bool = True) -> None:
        self.take = take
        self.cam = take._check_cam(cam)
        self.size = tuple(take.rig[cam].size)
        self.channels = 3
        self.loop = bool(loop)
        if take.frames == 0:
            raise ValueError(f"take {take.path} has no frames to serve")

    def render(self, index: int, out: np.ndarray) -> None:
        i = index % self.take.frames if self.loop else min(index, self.take.frames - 1)
        if self.take.has_image(self.cam, i):
            np.copyto(out, self.take.image(self.cam, i))
        else:
            out[...] = 0


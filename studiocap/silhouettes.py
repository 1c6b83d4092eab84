"""The silhouettes of a take, frame by frame (Sect. 4 input of the fit of Sect. 6).

:func:`frame_silhouettes` gives one frame's silhouettes: the take's ``masks/`` where
there are some, else background subtraction against the take's clean plates
(:func:`ingest.background.subtract_background`). :class:`SilhouetteCache` computes
them once per frame for every stage of the pipeline that reads the frame again.
"""

from __future__ import annotations

import time
from collections import OrderedDict
from collections.abc import Callable

import numpy as np

from ingest.take import Take

__all__ = ["SilhouetteCache", "frame_silhouettes"]


def frame_silhouettes(take: Take, frame: int) -> tuple[list[str], list[np.ndarray]]:
    """Silhouettes of every camera that recorded ``frame``.

    The take's mask where there is one, else background subtraction against the
    camera's clean plate.

    Returns
    -------
    camera_names : list of str
        Cameras with an image (or a mask) at ``frame``; dropped ones are left out.
    masks : list of (h, w) bool

    Raises
    ------
    ValueError
        If a camera has neither a mask nor a clean plate for the frame.
    """
    from ingest.background import subtract_background

    camera_names, masks = [], []
    for name in take.cameras:
        m = take.mask(name, frame)
        if m is None:
            if not take.has_image(name, frame):
                continue
            bg = take.background(name)
            if bg is None:
                raise ValueError(
                    f"{take.path}: camera {name!r} frame {frame} has no mask and the take has no "
                    f"background/{name}.png to subtract"
                )
            m = subtract_background(take.image(name, frame), bg)
        camera_names.append(name)
        masks.append(m)
    return camera_names, masks


class SilhouetteCache:
    """``cache(frame)``: :func:`frame_silhouettes` of the take, computed once per frame.

    Every stage asks for the same frames again (tracking, the key frames, the final
    pass, the report, the refinement), and background subtraction costs about 0.13 s
    per camera at 1004 x 1004 px. The masks are kept bit-packed (8 cameras at
    1004 x 1004 px: 1 MB per frame), the least recently used dropped beyond
    ``max_bytes`` (a longer take then computes some frames again, as without the
    cache). ``seconds`` and ``cpu_seconds`` add up the time spent computing them.
    ``compute(take, frame)`` makes a frame's silhouettes (default :func:`frame_silhouettes`;
    a distributed run reads those its per-frame tasks kept, :mod:`studiocap.chunks`).
    The cameras in ``exclude`` (a set, settable) are left out of what the cache returns.
    """

    def __init__(self, take: Take, *, max_bytes: int = 1 << 30,
                 compute: Callable[[Take, int], tuple[list[str], list[np.ndarray]]] | None = None) -> None:
        self._take = take
        self._compute = frame_silhouettes if compute is None else compute
        self._packed: OrderedDict[int, tuple[list[str], list[tuple[np.ndarray, tuple[int, int]]]]] = OrderedDict()
        self._bytes = 0
        self._max_bytes = max_bytes
        self.seconds = 0.0
        self.cpu_seconds = 0.0
        self.exclude: set[str] = set()

    def __call__(self, frame: int) -> tuple[list[str], list[np.ndarray]]:
        if frame in self._packed:
            self._packed.move_to_end(frame)
        else:
            t0, c0 = time.perf_counter(), time.process_time()
            names, masks = self._compute(self._take, frame)
            entry = (names, [(np.packbits(m, axis=None), m.shape) for m in masks])
            self._packed[frame] = entry
            self._bytes += sum(b.nbytes for b, _ in entry[1])
            while self._bytes > self._max_bytes and len(self._packed) > 1:
                _, (_, old) = self._packed.popitem(last=False)
                self._bytes -= sum(b.nbytes for b, _ in old)
            self.seconds += time.perf_counter() - t0
            self.cpu_seconds += time.process_time() - c0
        names, packed = self._packed[frame]
        kept = [(n, b, hw) for n, (b, hw) in zip(names, packed) if n not in self.exclude]
        return [n for n, _, _ in kept], [np.unpackbits(b, count=h * w).reshape(h, w).view(bool) for _, b, (h, w) in kept]

"""Which source frames a take is imported from: the frame range and per-camera frame offsets.

Part of the import of footage (:mod:`ingest.importer`): ``--frames A:B`` (half-open) and
``--frame-offsets CAM=D,...`` (per camera, the offset of its frame numbers against the others').
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from typing import Any

from toolkit.checks import check_int

from .footage import FootageError

__all__ = ["parse_frame_range", "check_frame_offsets", "parse_frame_offsets", "source_range"]


def parse_frame_range(text: Any) -> tuple[int, int | None]:
    """``'A:B'`` (half-open, either end may be left out) or a pair to ``(A, B or None)``.

    Raises
    ------
    ValueError
        If it is not a range of frame numbers with ``0 <= A < B``.
    """
    if isinstance(text, str):
        if ":" not in text:
            raise ValueError(f"frames must be A:B (source frames A to B-1), got {text!r}")
        a_s, b_s = text.split(":", 1)
        try:
            a, b = int(a_s) if a_s.strip() else 0, (int(b_s) if b_s.strip() else None)
        except ValueError:
            raise ValueError(f"frames must be A:B with whole numbers, got {text!r}") from None
    else:
        try:
            a, b = text
        except (TypeError, ValueError):
            raise ValueError(f"frames must be 'A:B' or a pair (A, B), got {text!r}") from None
        a = check_int(a, name="frames[0]", minimum=0)
        b = None if b is None else check_int(b, name="frames[1]", minimum=0)
    if a < 0 or (b is not None and b <= a):
        raise ValueError(f"frames must satisfy 0 <= A < B, got {text!r}")
    return a, b


def check_frame_offsets(offsets: Mapping[str, Any] | None, cameras: Sequence[str]) -> dict[str, int]:
    """Per-camera frame offsets (see :func:`import_footage`), checked against the rig's cameras.

    Returns
    -------
    dict of str to int
        Every camera of ``cameras``, 0 where ``offsets`` does not name it.

    Raises
    ------
    ValueError
        A camera the rig does not have, or an offset that is not a whole number.
    """
    out = {c: 0 for c in cameras}
    for name, d in (offsets or {}).items():
        if name not in out:
            raise ValueError(f"frame_offsets: the rig has no camera {name!r} (cameras: {list(cameras)})")
        out[name] = check_int(d, name=f"frame_offsets[{name!r}]")
    return out


def parse_frame_offsets(text: str) -> dict[str, int]:
    """``'cam03=3,cam01=-1'`` to ``{'cam03': 3, 'cam01': -1}``.

    Raises
    ------
    ValueError
        If an item is not ``CAM=D`` with a whole number ``D``.
    """
    out: dict[str, int] = {}
    for item in (x.strip() for x in str(text).split(",")):
        if not item:
            continue
        name, sep, d = item.partition("=")
        try:
            if not sep or not name.strip():
                raise ValueError
            off = int(d)
        except ValueError:
            raise ValueError(f"frame offsets must be CAM=D[,CAM=D...] with whole numbers D, got {item!r}") from None
        if name.strip() in out:
            raise ValueError(f"frame offsets name camera {name.strip()!r} twice ({text!r})")
        out[name.strip()] = off
    return out


def source_range(frames: Any, frame_offsets: Mapping[str, int] | None, cameras: Sequence[str],
                  say: Callable[[str], None]) -> tuple[int, int | None, dict[str, int], int]:
    """The source frames to import ``(start, stop)``, the checked per-camera offsets and
    ``lead`` (the first source frame every camera has); ``start`` is raised to ``lead``."""
    start, stop = (0, None) if frames is None else parse_frame_range(frames)
    offsets = check_frame_offsets(frame_offsets, cameras)
    lead = max(0, -min(offsets.values(), default=0))
    if start < lead:
        say(f"frame offsets {offsets}: the take starts at source frame {lead}, the first instant every camera has")
        if stop is not None and stop <= lead:
            raise FootageError(f"frames {start}:{stop}: with frame offsets {offsets} no instant in that range is "
                               f"filmed by every camera (the first is source frame {lead})")
        start = lead
    return start, stop, offsets, lead



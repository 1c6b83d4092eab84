"""Small helpers shared by the command modules."""

from __future__ import annotations

import argparse

__all__ = ["parse_size", "parse_frames"]


def parse_size(text: str) -> tuple[int, int]:
    """``'WxH'`` to ``(width, height)``; an ``argparse`` type."""
    try:
        w, h = (int(x) for x in text.lower().split("x"))
    except ValueError:
        raise argparse.ArgumentTypeError(f"size must be WxH, e.g. 512x512, got {text!r}") from None
    if w <= 0 or h <= 0:
        raise argparse.ArgumentTypeError(f"size must be positive, got {text!r}")
    return w, h


def parse_frames(text: str) -> tuple[int | None, int | None]:
    """``'A:B'`` (either end optional) to a half-open frame range; an ``argparse`` type."""
    a, sep, b = text.partition(":")
    try:
        if not sep:
            i = int(a)
            return i, i + 1
        return (int(a) if a else None), (int(b) if b else None)
    except ValueError:
        raise argparse.ArgumentTypeError(f"frames must be A:B, got {text!r}") from None

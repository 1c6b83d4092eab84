"""Small helpers shared by the command modules."""

from __future__ import annotations

import argparse

__all__ = ["add_cluster_options", "check_fps_option", "open_cluster", "parse_frames", "parse_size"]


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
            start, stop = int(a), int(a) + 1
        else:
            start, stop = (int(a) if a.strip() else None), (int(b) if b.strip() else None)
    except ValueError:
        raise argparse.ArgumentTypeError(f"frames must be A:B, got {text!r}") from None
    if (start is not None and start < 0) or (stop is not None and stop < 0):
        raise argparse.ArgumentTypeError(f"frames must be A:B with frame numbers >= 0 (a half-open range), got {text!r}")
    if start is not None and stop is not None and stop <= start:
        raise argparse.ArgumentTypeError(f"frames must be A:B with A < B (a half-open range: A:A+1 is frame A), got {text!r}")
    return start, stop


def check_fps_option(fps: float | None) -> float | None:
    """``--fps`` (None: not given) checked as every frame rate is
    (:func:`toolkit.checks.check_fps`: [0.1, 1000] frames per second), before any work."""
    from toolkit.checks import check_fps

    return None if fps is None else check_fps(fps, name="--fps")


def add_cluster_options(p: argparse.ArgumentParser, *, what: str) -> None:
    """``--workers N`` / ``--scheduler ADDRESS`` (one of them): where ``what`` runs."""
    dist = p.add_mutually_exclusive_group()
    dist.add_argument("--workers", type=int, default=None, metavar="N",
                      help=f"run {what} on a local Dask cluster of N worker processes")
    dist.add_argument("--scheduler", default=None, metavar="ADDRESS",
                      help=f"run {what} on an existing Dask cluster (tcp://host:8786); "
                           "the take and the outputs must be on a filesystem every worker sees at the same path")


def open_cluster(args: argparse.Namespace):  # -> contextlib.AbstractContextManager[Runner | None]
    """The runner of ``--workers`` / ``--scheduler`` as a context manager, yielding None
    without either (the run stays in this process, unchanged)."""
    import contextlib

    from ..scaleout import open_runner

    if args.workers is not None and not 1 <= args.workers <= 512:
        raise ValueError(f"--workers must be between 1 and 512, got {args.workers}")
    if args.workers is None and args.scheduler is None:
        return contextlib.nullcontext(None)
    return open_runner(workers=args.workers, scheduler=args.scheduler)

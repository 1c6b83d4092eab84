"""The per-frame intermediate files of a run in ``OUT/.work/`` (kept for ``--resume``)."""

from __future__ import annotations

import io
import os
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from toolkit.fileio import atomic_write

__all__ = ["WORK_DIR", "write_frame_silhouettes", "read_frame_silhouettes"]

#: Per-frame intermediate results inside the output folder (kept for ``--resume``).
WORK_DIR = ".work"


def _work_file(out_dir: Path, frame: int) -> Path:
    return out_dir / WORK_DIR / "refine" / f"{frame:06d}.npz"


def _read_work(path: Path, key: str, n: int) -> np.ndarray | None:
    """The displacement in a finished work file, or None (missing, stale or damaged)."""
    try:
        with np.load(path, allow_pickle=False) as z:
            if str(z["key"]) != key or z["displacement"].shape != (n,):
                return None
            return np.array(z["displacement"])
    except (OSError, ValueError, KeyError, EOFError):
        return None


def _silhouette_file(out_dir: Path, frame: int) -> Path:
    return out_dir / WORK_DIR / "silhouettes" / f"{frame:06d}.npz"


def write_frame_silhouettes(out_dir: str | os.PathLike, frame: int, names: Sequence[str],
                            masks: Sequence[np.ndarray]) -> Path:
    """Keep one frame's silhouettes in ``OUT/.work/silhouettes/<frame>.npz`` (bit-packed),
    so later per-frame tasks read them instead of subtracting the background again."""
    buf = io.BytesIO()
    shapes = np.array([m.shape for m in masks], dtype=np.int64).reshape(-1, 2)
    np.savez(buf, names=np.array(list(names), dtype=str), shapes=shapes,
             **{f"m{i}": np.packbits(np.asarray(m, dtype=bool), axis=None) for i, m in enumerate(masks)})
    path = _silhouette_file(Path(out_dir), frame)
    path.parent.mkdir(parents=True, exist_ok=True)
    return atomic_write(path, buf.getvalue())


def read_frame_silhouettes(out_dir: str | os.PathLike, frame: int) -> tuple[list[str], list[np.ndarray]] | None:
    """The silhouettes :func:`write_frame_silhouettes` kept, or None."""
    path = _silhouette_file(Path(out_dir), frame)
    try:
        with np.load(path, allow_pickle=False) as z:
            names = [str(n) for n in z["names"]]
            masks = [np.unpackbits(z[f"m{i}"], count=int(h * w)).reshape(h, w).astype(bool)
                     for i, (h, w) in enumerate(z["shapes"])]
    except (OSError, ValueError, KeyError, EOFError):
        return None
    return names, masks

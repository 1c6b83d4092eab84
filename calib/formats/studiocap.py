"""studiocap's own ``rig.toml`` (``../shared/FORMATS.md``), through :mod:`toolkit.camera`.

Metres, +Z up, OpenCV camera frames and distortion ``k1 k2 p1 p2 k3``: nothing is lost.
Files are recognised by ``[metadata] format = "studiocap-rig/..."``.
"""

from __future__ import annotations

import os
from pathlib import Path

from toolkit.camera import Rig
from toolkit.rig_file import RIG_FORMAT, read_rig, write_rig

__all__ = ["read_studiocap", "write_studiocap", "looks_like_studiocap"]


def read_studiocap(path: str | os.PathLike) -> Rig:
    """Read a ``rig.toml``; see :func:`toolkit.rig_file.read_rig`."""
    return read_rig(path)


def write_studiocap(rig: Rig, path: str | os.PathLike) -> Path:
    """Write ``rig`` as ``rig.toml``; returns the path written."""
    out = Path(path)
    out.parent.mkdir(parents=True, exist_ok=True)
    write_rig(rig, out)
    return out


def looks_like_studiocap(data: dict) -> bool:
    """True for a parsed TOML document tagged ``studiocap-rig/...``."""
    meta = data.get("metadata")
    fmt = meta.get("format") if isinstance(meta, dict) else None
    return isinstance(fmt, str) and fmt.split("/")[0] == RIG_FORMAT.split("/")[0]

"""Atomic writes and the strict JSON and TOML writers.

Part of :mod:`toolkit.fileio`; import from there.
"""

from __future__ import annotations

import json
import os
import threading
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np


def atomic_write(path: str | os.PathLike, data: bytes | str, *, fsync: bool = False) -> Path:
    """Write ``data`` to ``path`` whole or not at all.

    The data go to a hidden temporary file in the same folder, which is then renamed
    over ``path`` (``os.replace``, atomic on POSIX); on any failure the temporary file
    is removed and ``path`` is untouched. A ``str`` is written as UTF-8. A ``path`` that
    is a folder, a device, a FIFO or a socket is refused (``OSError``): renaming over it
    would replace the folder entry, not write to it. A symbolic link is replaced by the
    file, never written through.

    Parameters
    ----------
    path : path-like
    data : bytes or str
    fsync : bool, default False
        ``fsync`` the file before the rename (survives a power loss, not only a kill).

    Returns
    -------
    pathlib.Path
        ``path``.
    """
    p = Path(os.fspath(path))
    if p.is_dir() and not p.is_symlink():
        raise IsADirectoryError(f"{p}: is a folder; give a file name to write")
    if os.path.lexists(p) and not p.is_symlink() and not p.is_file():
        # a device, FIFO or socket: renaming over it would replace the node (/dev/null)
        raise OSError(f"{p}: not a regular file (a device, FIFO or socket); not replaced")
    raw = data.encode("utf-8") if isinstance(data, str) else bytes(data)
    tmp = p.with_name(f".{p.name}.tmp{os.getpid()}.{threading.get_ident()}")
    try:
        with open(tmp, "wb") as f:
            f.write(raw)
            if fsync:
                f.flush()
                os.fsync(f.fileno())
        os.replace(tmp, p)
    finally:
        if os.path.lexists(tmp):
            os.remove(tmp)
    return p


def json_safe(x: Any) -> Any:
    """``x`` ready for strict JSON: NaN and infinite floats as None, tuples and numpy
    arrays as lists, numpy scalars as Python numbers (dicts and lists recursively)."""
    if isinstance(x, dict):
        return {k: json_safe(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [json_safe(v) for v in x]
    if isinstance(x, (float, np.floating)):
        return float(x) if np.isfinite(x) else None
    if isinstance(x, np.integer):
        return int(x)
    if isinstance(x, np.bool_):
        return bool(x)
    if isinstance(x, np.ndarray):
        return json_safe(x.tolist())
    return x


def write_json(path: str | os.PathLike, doc: Any, *, indent: int | None = None) -> Path:
    """Write ``doc`` as strict JSON (:func:`json_safe`: no NaN or Infinity), atomically."""
    return atomic_write(path, json.dumps(json_safe(doc), indent=indent, allow_nan=False))


def write_toml(path: str | os.PathLike, doc: Mapping[str, Any], *, fsync: bool = False) -> Path:
    """Write the table ``doc`` as a TOML file (UTF-8), atomically (:func:`atomic_write`);
    the one TOML writer, as :func:`read_toml` is the one reader."""
    import tomli_w

    return atomic_write(path, tomli_w.dumps(doc), fsync=fsync)

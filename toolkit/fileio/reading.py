"""Safe reads: regular files only, strict JSON, TOML, PLY headers and format tags.

Part of :mod:`toolkit.fileio`; import from there.
"""

from __future__ import annotations

import json
import math
import os
import stat
import tomllib
from typing import Any


def read_bytes(path: str | os.PathLike, *, missing: str = "no such file",
               error: type[Exception] = ValueError) -> bytes:
    """The bytes of the regular file ``path``; every failure is ``error("<path>: <problem>")``.

    A path that is not a regular file (a folder, a named pipe, a device such as
    ``/dev/zero``, or a link to one) is refused without reading from it: opening uses
    ``O_NONBLOCK`` so a pipe cannot block, and the type is checked on the open file.
    """
    return _read_regular(os.fspath(path), missing=missing, error=error)[0]


def mode_problem(mode: int) -> str | None:
    """Why a file of this ``st_mode`` is not read as an input, or None for a regular file: a
    folder, or a pipe, socket or device (reading one could block)."""
    if stat.S_ISDIR(mode):
        return "cannot read: is a folder, not a file"
    if not stat.S_ISREG(mode):
        return "cannot read: not a regular file (a pipe, socket or device is not read)"
    return None


def _read_regular(p: str, *, missing: str, error: type[Exception], limit: int | None = None) -> tuple[bytes, int]:
    """``(the first limit bytes, or all, of the regular file p, its size)``: the one place that
    opens an input (:func:`read_bytes`, :func:`check_ply_header`)."""
    try:
        fd = os.open(p, os.O_RDONLY | getattr(os, "O_NONBLOCK", 0))
    except FileNotFoundError:
        raise error(f"{p}: {missing}") from None
    except IsADirectoryError:
        raise error(f"{p}: cannot read: is a folder, not a file") from None
    except OSError as exc:
        raise error(f"{p}: cannot read: {exc.strerror or exc}") from None
    try:
        st = os.fstat(fd)
        problem = mode_problem(st.st_mode)
        if problem:
            raise error(f"{p}: {problem}")
        if limit is not None:
            return os.pread(fd, limit, 0), st.st_size
        with os.fdopen(fd, "rb", closefd=False) as f:
            return f.read(), st.st_size
    except OSError as exc:
        raise error(f"{p}: cannot read: {exc.strerror or exc}") from None
    finally:
        os.close(fd)


def read_toml(path: str | os.PathLike, *, missing: str, error: type[ValueError] = ValueError) -> dict[str, Any]:
    """Load a TOML file (a regular file only); every failure is ``error("<path>: <problem>")``.

    Parameters
    ----------
    path : path
    missing : str
        The problem stated when the file does not exist, e.g. ``"no such rig file"``.
    error : ValueError subclass
        The exception raised.
    """
    p = os.fspath(path)
    data = read_bytes(p, missing=missing, error=error)
    try:
        return tomllib.loads(data.decode("utf-8"))
    except UnicodeDecodeError as exc:
        raise error(f"{p}: not valid TOML: not UTF-8 text (byte {exc.start})") from None
    except tomllib.TOMLDecodeError as exc:
        raise error(f"{p}: not valid TOML: {exc}") from None


def _no_constant(name: str) -> Any:
    raise ValueError(f"{name} is not a number of strict JSON")


def _finite_float(text: str) -> float:
    """A JSON number as a float; one beyond the float range (``1e400``, which Python reads as
    infinity) is refused as ``NaN`` and ``Infinity`` are."""
    x = float(text)
    if not math.isfinite(x):
        raise ValueError(f"the number {text[:40]} is beyond the range of a float")
    return x


def read_json(path: str | os.PathLike, *, missing: str = "no such file", error: type[ValueError] = ValueError,
              max_bytes: int = 1 << 30) -> Any:
    """Load a strict JSON file (a regular file only, UTF-8, no ``NaN`` or ``Infinity``).

    Every failure is ``error("<path>: <problem>")``: missing (``missing``), not a
    regular file, larger than ``max_bytes`` (checked before reading), not UTF-8, not
    JSON, or holding ``NaN``/``Infinity`` (which strict parsers refuse; studiocap never
    writes them, :func:`write_json`) or a number beyond the float range (``1e400``).
    """
    p = os.fspath(path)
    try:
        size = os.stat(p).st_size
    except OSError:
        size = 0
    if size > max_bytes:
        raise error(f"{p}: {size} bytes, more than the {max_bytes} a JSON file of studiocap may have")
    data = read_bytes(p, missing=missing, error=error)
    try:
        return json.loads(data.decode("utf-8"), parse_constant=_no_constant, parse_float=_finite_float)
    except UnicodeDecodeError as exc:
        raise error(f"{p}: not valid JSON: not UTF-8 text (byte {exc.start})") from None
    except json.JSONDecodeError as exc:
        raise error(f"{p}: not valid JSON: {exc.msg} (line {exc.lineno}, column {exc.colno})") from None
    except (ValueError, RecursionError) as exc:
        raise error(f"{p}: not valid JSON: {exc}") from None


def check_ply_header(path: str | os.PathLike, *, error: type[ValueError] = ValueError,
                     what: str = "not a readable mesh file") -> dict[str, int]:
    """Check a PLY file's header before a reader allocates for it; returns element -> count.

    The file must be a regular file starting with ``ply``, with a header ending in
    ``end_header`` within 64 KiB, and element counts the file can hold: every element
    takes at least one byte, so a header that announces more elements than the file
    has bytes (``element vertex 100000000000`` in a small file) is refused before a
    reader sizes its arrays by it. Raises ``error`` naming the file (``what`` says what a
    file that is not PLY at all is not).
    """
    p = os.fspath(path)
    head, size = _read_regular(p, missing="no such mesh file", error=error, limit=65536)
    end = head.find(b"end_header")
    if not head.startswith(b"ply") or end < 0:
        raise error(f"{p}: {what} (no 'ply' ... 'end_header' header in its first 64 KiB)")
    counts: dict[str, int] = {}
    for line in head[:end].decode("ascii", "replace").splitlines():
        parts = line.split()
        if len(parts) == 3 and parts[0] == "element":
            try:
                n = int(parts[2])
            except ValueError:
                raise error(f"{p}: PLY header: element {parts[1]!r} has no count ({parts[2]!r})") from None
            if n < 0 or n > size:
                raise error(f"{p}: PLY header announces {n} {parts[1]} elements, more than the file's "
                            f"{size} bytes can hold (a damaged or truncated file)")
            counts[parts[1]] = n
    return counts


def check_format_tag(tag: Any, expected: str, *, path: str | os.PathLike, key: str = "format",
                     error: type[ValueError] = ValueError) -> None:
    """Check a format tag against ``expected`` (``"kind/major"``): same kind, same major.

    Minor versions (``"kind/1.2"``) are accepted. Raises ``error`` naming the file,
    the key (e.g. ``"metadata.format"``) and the tag found.
    """
    kind, _, major = expected.partition("/")
    p = os.fspath(path)
    if tag is None:
        raise error(f"{p}: lacks the key {key!r} (expected {key} = \"{expected}\")")
    got_kind, _, got_major = str(tag).partition("/")
    if got_kind != kind:
        raise error(f"{p}: {key} is {tag!r}, not a {kind}")
    if got_major.split(".")[0] != major:
        raise error(f"{p}: {kind.removeprefix('studiocap-')} format version {tag!r} is not supported "
                    f"(this studiocap reads {expected})")

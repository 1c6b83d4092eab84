"""Reading studiocap's TOML files and checking their ``format = "kind/major"`` tags.

Every file format of ``../shared/FORMATS.md`` carries a tag such as
``"studiocap-rig/1"``; a reader refuses another kind or an unknown major version with
an error that names the file. The rig (``toolkit.camera``), board (``calib.boards``)
and take (``ingest.take``) readers share these two functions, each raising its own
``ValueError`` subclass.
"""

from __future__ import annotations

import os
import tomllib
from typing import Any

__all__ = ["read_toml", "check_format_tag"]


def read_toml(path: str | os.PathLike, *, missing: str, error: type[ValueError] = ValueError) -> dict[str, Any]:
    """Load a TOML file; every failure is ``error("<path>: <problem>")``.

    Parameters
    ----------
    path : path
    missing : str
        The problem stated when the file does not exist, e.g. ``"no such rig file"``.
    error : ValueError subclass
        The exception raised.
    """
    p = os.fspath(path)
    try:
        with open(p, "rb") as f:
            return tomllib.load(f)
    except FileNotFoundError:
        raise error(f"{p}: {missing}") from None
    except tomllib.TOMLDecodeError as exc:
        raise error(f"{p}: not valid TOML: {exc}") from None
    except OSError as exc:
        raise error(f"{p}: cannot read: {exc}") from None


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

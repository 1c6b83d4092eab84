"""Reading studiocap's TOML files and checking their format tags (kept for old imports).

The functions live in :mod:`toolkit.fileio`, the one file I/O module; this module
re-exports them so that ``from toolkit.fileformat import read_toml`` keeps working.
"""

from __future__ import annotations

from .fileio import check_format_tag, read_toml

__all__ = ["read_toml", "check_format_tag"]

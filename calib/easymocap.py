"""Former home of the EasyMocap camera files: now :mod:`calib.formats.easymocap` (kept importable)."""

from .formats.easymocap import read_easymocap, write_easymocap

__all__ = ["read_easymocap", "write_easymocap"]

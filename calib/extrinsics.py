"""Extrinsics: every camera in one frame, by a spanning tree of shared views and a bundle adjustment.

The three steps live in their own modules; this one keeps their public names in one place:

1. :mod:`calib.overlap` — the overlap matrix (shared board views per camera pair), the
   connectivity check and the maximum-weight spanning tree;
2. :mod:`calib.initial_poses` — camera and board poses along that tree;
3. :mod:`calib.bundle_adjustment` — the robust bundle adjustment over all of them.
"""

from __future__ import annotations

from .bundle_adjustment import BundleResult, Observations, bundle_adjust
from .initial_poses import initial_poses
from .overlap import format_overlap, overlap_matrix, require_connected, spanning_tree

__all__ = [
    "BundleResult",
    "Observations",
    "bundle_adjust",
    "format_overlap",
    "initial_poses",
    "overlap_matrix",
    "require_connected",
    "spanning_tree",
]

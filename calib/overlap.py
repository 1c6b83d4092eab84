"""The overlap graph of a rig: which cameras saw the board at the same instants.

The overlap matrix counts, for each pair of cameras, the frames in which both saw the
board. A disconnected overlap graph is an error naming the cameras cut off from the
reference camera; the maximum-weight spanning tree (most shared views first) orders the
initialisation of the camera poses (:mod:`calib.initial_poses`). Sect. 4 (calibration).
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np
from scipy.sparse.csgraph import (
    breadth_first_order,
    connected_components,
    minimum_spanning_tree,
)

from toolkit.checks import check_array

__all__ = ["format_overlap", "overlap_matrix", "require_connected", "spanning_tree"]


def overlap_matrix(frames: Sequence[Any], *, n_frames: int | None = None) -> np.ndarray:
    """Shared board views between cameras.

    Parameters
    ----------
    frames : sequence of (k_c,) int
        For each camera, the frames in which it saw the board.

    Returns
    -------
    (n, n) int64
        ``M[i, j]`` = frames seen by both i and j; the diagonal counts each camera's views.
    """
    sets = [np.unique(check_array(f, name="frames", dtype=np.int64).ravel()) for f in frames]
    n = len(sets)
    top = n_frames if n_frames is not None else 1 + max((int(s.max()) for s in sets if len(s)), default=-1)
    A = np.zeros((n, max(top, 0)), dtype=np.int64)
    for i, s in enumerate(sets):
        A[i, s] = 1
    return A @ A.T


def format_overlap(overlap: np.ndarray, names: Sequence[str]) -> str:
    """The overlap matrix as a text table (shared board views per camera pair)."""
    M = np.asarray(overlap)
    w = max(4, max(len(n) for n in names) + 1, len(str(int(M.max(initial=0)))) + 1)
    lines = [" " * w + "".join(f"{n:>{w}}" for n in names)]
    for i, n in enumerate(names):
        lines.append(f"{n:>{w}}" + "".join(f"{int(M[i, j]):>{w}}" for j in range(len(names))))
    return "\n".join(lines)


def require_connected(overlap: np.ndarray, names: Sequence[str], *, reference: int = 0, min_shared: int = 1) -> None:
    """Raise a ``ValueError`` naming the cameras not linked to ``reference`` by shared views.

    Two cameras are linked when they share at least ``min_shared`` frames.
    """
    M = np.asarray(overlap)
    n = len(names)
    if M.shape != (n, n):
        raise ValueError(f"overlap must have shape ({n}, {n}), got {M.shape}")
    adj = (M >= min_shared) & ~np.eye(n, dtype=bool)
    _, labels = connected_components(adj.astype(np.int8), directed=False)
    cut = [names[i] for i in range(n) if labels[i] != labels[reference]]
    if cut:
        groups: dict[int, list[str]] = {}
        for i in range(n):
            groups.setdefault(int(labels[i]), []).append(names[i])
        desc = "; ".join("{" + ", ".join(g) + "}" for g in groups.values())
        raise ValueError(
            f"the cameras' overlap graph is disconnected: camera(s) {', '.join(cut)} share no board view "
            f"(at least {min_shared} frame(s)) with the group of reference camera {names[reference]}; groups: {desc}. "
            "Record frames where the board is seen by a camera of each group at the same time"
        )


def spanning_tree(overlap: np.ndarray, *, reference: int = 0) -> list[tuple[int, int]]:
    """Edges ``(child, parent)`` of a maximum-weight spanning tree, in breadth-first order from ``reference``."""
    M = np.asarray(overlap, dtype=float)
    n = len(M)
    if n == 1:
        return []
    W = np.where((M > 0) & ~np.eye(n, dtype=bool), M.max() + 1.0 - M, 0.0)
    T = minimum_spanning_tree(W)
    T = T + T.T
    order, pred = breadth_first_order(T, reference, directed=False, return_predecessors=True)
    return [(int(c), int(pred[c])) for c in order[1:]]

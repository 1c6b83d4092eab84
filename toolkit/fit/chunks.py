"""Tracking in overlapping chunks: the plan and the stitching (pure parts).

Sect. 6.2 tracks the pose frame after frame, each fit starting from its neighbour's, so
a take is one sequential chain. To spread a long take over many workers it is cut into
overlapping chunks, each tracked on its own from a start pose (from keypoints where a
take has them, else the previous chunk's pose at the chunk's first frame, which makes
the chunks a chain again), and the chunks are stitched where their overlaps agree.

- :func:`plan_chunks`: the chunks of a span tracked outward from a start frame
  (forward to the end of the span, backward to its beginning, as
  :func:`toolkit.fit.tracking.track_from` does), consecutive chunks of one direction
  sharing ``overlap`` frames;
- :func:`stitch_chunks`: one pose per frame from the chunks' results; in each overlap
  the switch from the earlier chunk to the later one is made at the frame where the two
  agree best (smallest mean joint distance), and the disagreement over the overlap is
  reported (:class:`Overlap`).

The orchestration (tasks on a Dask cluster, their dependencies) is
:mod:`studiocap.chunks`.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import NamedTuple

import numpy as np

from ..checks import check_int

__all__ = ["Chunk", "Overlap", "StitchedTrack", "plan_chunks", "stitch_chunks"]


class Chunk(NamedTuple):
    """One chunk of a chunked tracking.

    Attributes
    ----------
    index : int
        Position in the plan (chunks of the forward direction first).
    frames : tuple of int
        The frames in tracking order (ascending forward, descending backward).
    anchor : int
        The frame whose pose starts the chunk: the chunk's first frame, except the first
        backward chunk, which starts from the start frame's pose (its frames begin one
        frame further out), like the backward pass of ``track_from``.
    previous : int or None
        The chunk holding ``anchor`` (the dependency when the start pose is not known
        beforehand); None for the first forward chunk, which starts from the given pose.
    """

    index: int  # type: ignore[assignment]  # a field, shadowing tuple.index (mypy)
    frames: tuple[int, ...]
    anchor: int
    previous: int | None


class Overlap(NamedTuple):
    """Where two consecutive chunks of one direction overlap.

    Attributes
    ----------
    chunks : (int, int)
        The earlier and the later chunk.
    frames : tuple of int
        The shared frames, in tracking order.
    disagreement_m : (o,) float64
        Mean distance between the two chunks' joints per shared frame [m].
    switch : int
        The frame from which on (in tracking order) the later chunk's poses are kept:
        the shared frame where the chunks agree best.
    """

    chunks: tuple[int, int]
    frames: tuple[int, ...]
    disagreement_m: np.ndarray
    switch: int


class StitchedTrack(NamedTuple):
    """Result of :func:`stitch_chunks`.

    Attributes
    ----------
    frames : (m,) int64
        Every frame of the plan, ascending.
    poses : (m, p) float64
    source : (m,) int64
        The chunk each frame's pose came from.
    overlaps : list of Overlap
    """

    frames: np.ndarray
    poses: np.ndarray
    source: np.ndarray
    overlaps: list[Overlap]


def plan_chunks(span: tuple[int, int], start_frame: int, *, length: int, overlap: int) -> list[Chunk]:
    """Overlapping chunks of ``span`` tracked outward from ``start_frame``.

    Forward chunks cover ``start_frame .. b - 1``: chunk ``j`` begins at
    ``start_frame + j * length`` and runs ``length + overlap`` frames (less at the end).
    Backward chunks cover ``start_frame - 1`` down to ``a`` the same way. A chunk whose
    frames would all lie in the previous chunk's overlap is not made.

    Parameters
    ----------
    span : (a, b) int
        Half-open range of frames; ``a <= start_frame < b``.
    start_frame : int
        Where tracking starts (an init frame).
    length : int
        Frames per chunk before the overlap, >= 1.
    overlap : int
        Frames a chunk shares with the next one of its direction, >= 0.

    Returns
    -------
    list of Chunk
        Forward chunks first, then backward ones, each direction in tracking order.
    """
    a = check_int(span[0], name="span start", minimum=0)
    b = check_int(span[1], name="span stop", minimum=a + 1)
    s = check_int(start_frame, name="start_frame", minimum=a, maximum=b - 1)
    n = check_int(length, name="length", minimum=1)
    o = check_int(overlap, name="overlap", minimum=0)
    chunks: list[Chunk] = []

    def direction(order: list[int], first_anchor: int, first_previous: int | None) -> None:
        prev, j = first_previous, 0
        while True:
            frames = tuple(order[j: j + n + o])
            chunks.append(Chunk(len(chunks), frames, frames[0] if j else first_anchor, prev))
            prev = len(chunks) - 1
            if j + n + o >= len(order):
                break
            j += n

    direction(list(range(s, b)), s, None)
    if s > a:
        direction(list(range(s - 1, a - 1, -1)), s, 0)
    return chunks


def stitch_chunks(chunks: Sequence[Chunk], poses: Sequence[np.ndarray], joints: Sequence[np.ndarray]) -> StitchedTrack:
    """One pose per frame from the chunks' poses, switching chunks where overlaps agree.

    Parameters
    ----------
    chunks : sequence of Chunk
        :func:`plan_chunks`'s plan.
    poses : sequence of (len(chunk.frames), p) float
        Each chunk's poses, in its tracking order.
    joints : sequence of (len(chunk.frames), J, 3) float
        The joints of those poses [m] (for the agreement).

    Returns
    -------
    StitchedTrack
    """
    if len(poses) != len(chunks) or len(joints) != len(chunks):
        raise ValueError(f"poses and joints must give one array per chunk ({len(chunks)}), "
                         f"got {len(poses)} and {len(joints)}")
    P = [np.asarray(p, dtype=np.float64) for p in poses]
    J = [np.asarray(j, dtype=np.float64) for j in joints]
    for c, p, j in zip(chunks, P, J):
        if p.ndim != 2 or len(p) != len(c.frames):
            raise ValueError(f"poses of chunk {c.index} must have shape ({len(c.frames)}, p), got {p.shape}")
        if j.ndim != 3 or len(j) != len(c.frames) or j.shape[2] != 3:
            raise ValueError(f"joints of chunk {c.index} must have shape ({len(c.frames)}, J, 3), got {j.shape}")
    chosen: dict[int, tuple[np.ndarray, int]] = {}
    overlaps: list[Overlap] = []
    # keep[k]: the position in chunk k's frames from which its poses are used
    keep = [0] * len(chunks)
    by_index = {c.index: i for i, c in enumerate(chunks)}
    for i, c in enumerate(chunks):
        if c.previous is None or c.anchor != c.frames[0]:
            continue  # the first chunk of a direction overlaps nothing of its direction
        pi = by_index[c.previous]
        prev = chunks[pi]
        pos = {f: k for k, f in enumerate(prev.frames)}
        shared = [(k, f) for k, f in enumerate(c.frames) if f in pos]
        if not shared:
            continue
        d = np.array([np.linalg.norm(J[i][k] - J[pi][pos[f]], axis=1).mean() for k, f in shared])
        best = int(np.argmin(d))
        keep[i] = shared[best][0]
        overlaps.append(Overlap((prev.index, c.index), tuple(f for _, f in shared), d, shared[best][1]))
    # the earlier chunk's poses stop where the later one takes over
    stop = [len(c.frames) for c in chunks]
    for ov in overlaps:
        pi, i = by_index[ov.chunks[0]], by_index[ov.chunks[1]]
        stop[pi] = min(stop[pi], chunks[pi].frames.index(ov.switch))
    for i, c in enumerate(chunks):
        for k in range(keep[i], stop[i]):
            chosen.setdefault(c.frames[k], (P[i][k], c.index))
    frames = np.array(sorted(chosen), dtype=np.int64)
    width = P[0].shape[1] if P else 0
    poses_out = np.array([chosen[int(f)][0] for f in frames]) if len(frames) else np.zeros((0, width))
    source = np.array([chosen[int(f)][1] for f in frames], dtype=np.int64)
    return StitchedTrack(frames, poses_out, source, overlaps)

"""Chunked pose tracking as tasks, and the silhouettes as per-frame tasks (Sect. 6.2 at scale).

The pose tracking of Sect. 6.2 is sequential: each frame's fit starts from its
neighbours'. For a long take (7,500 frames at 25 fps are 5 minutes) it is cut into
overlapping chunks (:func:`toolkit.fit.chunks.plan_chunks`), each tracked by one task
(:func:`track_chunk_task`, :func:`toolkit.fit.tracking.track_poses` over the chunk):

- a chunk whose first frame has a pose of its own (from keypoints:
  ``start_pose_of(frame)``, e.g. :func:`toolkit.fit.keypoint_start.pose_from_keypoints`
  of the frame's 3D keypoints) starts from it and depends on no other chunk, so chunks
  run side by side;
- otherwise it starts from the previous chunk's pose at its first frame, which that
  chunk tracks in its overlap: the task takes the previous task's result (a Dask future)
  as an argument, and the chunks of a direction form a chain, as serial tracking does.

The chunks are stitched where their overlaps agree best
(:func:`toolkit.fit.chunks.stitch_chunks`) and the overlap disagreement (mean joint
distance) is reported. The body shape is fitted once (skeleton adaptation, the
spatio-temporal FFD) and broadcast to the workers (:meth:`Runner.broadcast`, Dask's
``scatter(broadcast=True)``), never refitted per chunk.

Workers read the silhouettes a silhouette task kept in ``OUT/.work/silhouettes/``
(:func:`silhouette_task`, one per frame; the take's masks or background subtraction),
by path: the shared-filesystem assumption of :mod:`studiocap.scaleout`.

Each chunk draws its randomness from ``default_rng([seed, first frame])``: the result
does not depend on the worker, the order or the other chunks (given their results).
"""

from __future__ import annotations

import os
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any, NamedTuple

import numpy as np

from ingest.take import Take
from toolkit.body.model import BodyModel, BodyShape
from toolkit.checks import Progress
from toolkit.fit.chunks import Chunk, StitchedTrack, plan_chunks, stitch_chunks
from toolkit.fit.energy import SilhouetteEnergy
from toolkit.fit.tracking import DoubtOf, PoseOptions, ReinitOf, TrackResult, track_poses

from .scaleout import Runner, SerialRunner, count_tasks, read_frame_silhouettes, tally, write_frame_silhouettes

__all__ = ["KeptSilhouetteEnergy", "KeptSilhouettes", "ChunkResult", "ChunkedTracking", "silhouette_task",
           "silhouette_frames", "track_chunk_task", "track_chunked"]


# -- silhouettes, one task per frame ----------------------------------------------------
def silhouette_task(frame: int, take_path: str, out_dir: str) -> str:
    """One frame's silhouettes (:func:`studiocap.silhouettes.frame_silhouettes`: the take's
    masks, else background subtraction), kept in ``OUT/.work/silhouettes/<frame>.npz``
    (atomically). Returns that path."""
    from .silhouettes import frame_silhouettes

    names, masks = frame_silhouettes(Take.open(take_path), int(frame))
    return str(write_frame_silhouettes(out_dir, int(frame), names, masks))


def silhouette_frames(take: Take | str | os.PathLike, out_dir: str | os.PathLike, frames: Sequence[int], *,
                      runner: Runner | None = None, resume: bool = False,
                      progress: Progress | None = None) -> list[int]:
    """Keep the silhouettes of ``frames`` in ``OUT/.work/silhouettes/``, one task per frame.

    With ``resume`` frames already kept (readable) are skipped. Returns the frames
    computed in this call.
    """
    tk = take if isinstance(take, Take) else Take.open(take)
    todo = [int(f) for f in frames]
    run = runner if runner is not None else SerialRunner()
    if resume:
        todo = [f for f in todo if read_frame_silhouettes(out_dir, f) is None]
        count_tasks(run, len(frames) - len(todo))
    for j, (f, _) in enumerate(run.map(silhouette_task, todo, str(tk.path), str(out_dir), key="silhouettes"), start=1):
        if progress is not None:
            progress(f"silhouettes of frame {f} ({j}/{len(todo)}{tally(run)})")
    return todo


class KeptSilhouettes:
    """``compute(take, frame)`` of a :class:`studiocap.silhouettes.SilhouetteCache` in a
    distributed run: the silhouettes this run's per-frame tasks kept in
    ``OUT/.work/silhouettes/`` (:meth:`make`), else :func:`studiocap.silhouettes.frame_silhouettes`
    on the spot. The kept files hold the masks exactly (bit-packed), so every stage
    reads what a serial run computes.

    Parameters
    ----------
    out_dir : path-like
        The output folder.
    """

    def __init__(self, out_dir: str | os.PathLike) -> None:
        self.out_dir = Path(out_dir)
        self.frames: set[int] = set()  # only this run's frames: OUT may hold an earlier run's files

    def make(self, take: Take, frames: Sequence[int], *, runner: Runner, resume: bool = False,
             progress: Progress | None = None) -> list[int]:
        """The silhouettes of ``frames`` as one task per frame on ``runner``
        (:func:`silhouette_frames`); returns the frames computed."""
        done = silhouette_frames(take, self.out_dir, frames, runner=runner, resume=resume, progress=progress)
        self.frames.update(int(f) for f in frames)
        return done

    def __call__(self, take: Take, frame: int) -> tuple[list[str], list[np.ndarray]]:
        from .silhouettes import frame_silhouettes

        kept = read_frame_silhouettes(self.out_dir, frame) if int(frame) in self.frames else None
        return kept if kept is not None else frame_silhouettes(take, frame)


class KeptSilhouetteEnergy:
    """``energy(frame)``: the silhouette energy of a frame from the silhouettes kept in
    ``OUT/.work/silhouettes/`` (computed on the spot where none is kept); picklable, so a
    task can carry it to a worker.

    Parameters
    ----------
    take_path, out_dir : str
    n_levels : int
        Pyramid levels (:func:`studiocap.fit_stages.fit_levels`).
    coarsest_px : int, default 32
    """

    def __init__(self, take_path: str, out_dir: str, n_levels: int, *, coarsest_px: int = 32) -> None:
        self.take_path, self.out_dir = str(take_path), str(out_dir)
        self.n_levels, self.coarsest_px = int(n_levels), int(coarsest_px)
        self._take: Take | None = None

    def __getstate__(self) -> dict[str, Any]:
        return {**self.__dict__, "_take": None}

    def __call__(self, frame: int) -> SilhouetteEnergy:
        from .silhouettes import frame_silhouettes

        if self._take is None:
            self._take = Take.open(self.take_path)
        kept = read_frame_silhouettes(self.out_dir, frame)
        names, masks = kept if kept is not None else frame_silhouettes(self._take, frame)
        if not names:
            raise ValueError(f"{self._take.path}: frame {frame} has no image in any camera")
        by_name = {c.name: c for c in self._take.rig}
        return SilhouetteEnergy(masks, [by_name[n] for n in names], levels=self.n_levels, coarsest_px=self.coarsest_px,
                                closed=True)  # the body model's segments are closed


# -- chunked tracking -------------------------------------------------------------------
class ChunkResult(NamedTuple):
    """What one chunk's task returns (small: poses and joints of its frames)."""

    chunk: Chunk
    track: TrackResult  # rows in the chunk's tracking order
    joints: np.ndarray  # (len(chunk.frames), J, 3) [m]
    started_from: str  # 'given', 'keypoints' or 'previous chunk'


def track_chunk_task(chunk: Chunk, start: Any, energy: Callable[[int], SilhouetteEnergy], resolution: int,
                     shape: BodyShape, levels: list[int] | None, options: PoseOptions, seed: int,
                     started_from: str, continue_track: bool = True, reinit: ReinitOf | None = None,
                     doubt: DoubtOf | None = None) -> ChunkResult:
    """Track one chunk over its frames (in its tracking order) from ``start``.

    ``start`` is a pose ``(35,)``, or the previous chunk's :class:`ChunkResult` (a Dask
    future's result). A chunk continuing the previous one's track (its first frame is
    its anchor, inside the previous chunk's overlap) takes that chunk's poses of the
    two frames before the anchor as its history: its first frames are predicted as in
    one unbroken track (:func:`toolkit.fit.tracking.track_poses` ``history``), so a
    chain of chunks tracks what the serial run tracks. The first backward chunk starts
    from the pose at ``chunk.anchor`` (the start frame), as the serial backward pass does.
    With ``continue_track`` False every chunk starts from the pose at its anchor alone
    (no history: its first frames are predicted without velocity). ``reinit`` and
    ``doubt`` are :func:`toolkit.fit.tracking.track_poses`'.
    """
    history = None
    if isinstance(start, ChunkResult):
        rows = {int(f): i for i, f in enumerate(start.track.frames)}
        k = rows[chunk.anchor]
        pose0 = start.track.poses[k]
        if continue_track and chunk.anchor == chunk.frames[0] and k > 0:
            history = list(start.track.poses[max(0, k - 2):k])
    else:
        pose0 = np.asarray(start, dtype=np.float64)
    model = BodyModel(resolution=resolution)
    tr = track_poses(model, shape, energy, pose0, frames=list(chunk.frames), levels=levels, options=options,
                     rng=np.random.default_rng([int(seed), int(chunk.frames[0])]), history=history, reinit=reinit,
                     doubt=doubt)
    joints = np.array([model.evaluate(shape, p).joints for p in tr.poses])
    return ChunkResult(chunk, tr, joints, started_from)


class ChunkedTracking(NamedTuple):
    """Result of :func:`track_chunked`.

    Attributes
    ----------
    track : TrackResult
        The stitched poses, rows sorted by frame (``retried`` and ``xor_px`` from the
        chunk each frame's pose came from).
    stitched : StitchedTrack
        With the overlaps and their disagreement.
    chunks : list of ChunkResult
    """

    track: TrackResult
    stitched: StitchedTrack
    chunks: list[ChunkResult]

    def overlap_report(self) -> list[dict[str, Any]]:
        """Per overlap: the two chunks, the frames, the mean and the smallest joint
        disagreement [m] and the switch frame (strict-JSON-ready)."""
        return [{"chunks": list(o.chunks), "frames": [int(f) for f in o.frames],
                 "mean_disagreement_m": round(float(o.disagreement_m.mean()), 6),
                 "switch_disagreement_m": round(float(o.disagreement_m.min()), 6), "switch_frame": int(o.switch)}
                for o in self.stitched.overlaps]


def track_chunked(
    energy: Callable[[int], SilhouetteEnergy],
    resolution: int,
    shape: BodyShape,
    start_pose: np.ndarray,
    *,
    start_frame: int,
    span: tuple[int, int],
    length: int = 50,
    overlap: int = 5,
    levels: Sequence[int] | None = None,
    options: PoseOptions = PoseOptions(),
    seed: int = 0,
    start_pose_of: Callable[[int], np.ndarray | None] | None = None,
    runner: Runner | None = None,
    progress: Progress | None = None,
    continue_track: bool = True,
    reinit: ReinitOf | None = None,
    doubt: DoubtOf | None = None,
) -> ChunkedTracking:
    """Pose tracking over ``span`` in overlapping chunks, one task per chunk.

    Parameters
    ----------
    energy : callable ``frame -> SilhouetteEnergy``
        Picklable for a Dask runner (:class:`KeptSilhouetteEnergy`).
    resolution : int
        Body-model resolution (every task builds the model).
    shape : BodyShape
        The fitted shape, broadcast to the workers once.
    start_pose : (35,) float
        The pose of ``start_frame`` (the init-frame fit).
    start_frame : int
    span : (a, b) int
    length, overlap : int
        Frames per chunk and frames shared by consecutive chunks
        (:func:`toolkit.fit.chunks.plan_chunks`).
    levels, options
        As :func:`toolkit.fit.tracking.track_poses`.
    seed : int
        Chunk ``c`` draws from ``default_rng([seed, c.frames[0]])``.
    start_pose_of : callable ``frame -> (35,) or None``, optional
        A pose of a frame on its own (from its keypoints); a chunk whose first frame has
        one starts from it and waits for no other chunk.
    runner : Runner, optional
        Default in this process.
    progress : Progress, optional
    continue_track : bool, default True
        A chunk started from the previous chunk continues its track (the two poses
        before its first frame predict it, :func:`track_chunk_task`); False starts it
        from the pose at its first frame alone.
    reinit, doubt : callable, optional
        As :func:`toolkit.fit.tracking.track_poses` (a frame re-initialized from its own
        keypoints where its energy jumps or its pose contradicts them, e.g. the
        pipeline's ``studiocap.fit_stages`` check of the hip line); called in the tasks,
        so picklable for a Dask runner (closures are: Dask pickles with cloudpickle).

    Returns
    -------
    ChunkedTracking
    """
    run = runner if runner is not None else SerialRunner()
    plan = plan_chunks(span, start_frame, length=length, overlap=overlap)
    shared = run.broadcast(shape) if hasattr(run, "broadcast") else shape
    lv = None if levels is None else [int(x) for x in levels]
    handles: list[Any] = []
    for c in plan:
        start: Any
        if c.previous is None:
            start, how = np.asarray(start_pose, dtype=np.float64), "given"
        else:
            own = start_pose_of(c.anchor) if start_pose_of is not None and c.anchor != start_frame else None
            if own is not None:
                start, how = np.asarray(own, dtype=np.float64), "keypoints"
            elif c.anchor == start_frame:
                start, how = np.asarray(start_pose, dtype=np.float64), "given"
            else:
                start, how = handles[c.previous], "previous chunk"
        handles.append(run.submit(track_chunk_task, c, start, energy, int(resolution), shared, lv, options,
                                  int(seed), how, bool(continue_track), reinit, doubt,
                                  key=f"track-chunk-{c.index}-{c.frames[0]}"))
    results: list[ChunkResult] = []
    for j, h in enumerate(handles, start=1):
        r = run.result(h)
        results.append(r)
        if progress is not None:
            progress(f"tracked chunk {r.chunk.index} (frames {min(r.chunk.frames)}-{max(r.chunk.frames)}, "
                     f"from {r.started_from}; {j}/{len(plan)}{tally(run)})")
    st = stitch_chunks(plan, [r.track.poses for r in results], [r.joints for r in results])
    where = {(r.chunk.index, int(f)): i for r in results for i, f in enumerate(r.track.frames)}
    by_index = {r.chunk.index: r for r in results}
    rows = [where[(int(s), int(f))] for f, s in zip(st.frames, st.source)]

    def stitched(field: str, dtype: type) -> np.ndarray:
        """A per-frame field of the tracks, each frame's from the chunk its pose came from."""
        return np.array([getattr(by_index[int(s)].track, field)[i] for s, i in zip(st.source, rows)], dtype=dtype)

    reinit_kept = all(r.track.reinitialized is not None for r in results)
    track = TrackResult(st.poses, stitched("xor_px", np.int64), stitched("retried", bool),
                        sum(r.track.n_evals for r in results), st.frames,
                        stitched("reinitialized", bool) if reinit_kept else None)
    return ChunkedTracking(track, st, results)

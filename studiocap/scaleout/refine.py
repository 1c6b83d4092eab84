"""The dynamic refinement of Sect. 7, one task per frame (:mod:`studiocap.scaleout`)."""

from __future__ import annotations

import hashlib
import io
import os
from collections.abc import Callable, Sequence
from dataclasses import asdict
from pathlib import Path
from typing import NamedTuple

import numpy as np

from ingest.take import Take
from toolkit.fileio import atomic_write
from toolkit.mesh import displace_along_normals, per_vertex_normals, read_mesh, read_vertex_labels, write_mesh
from toolkit.refine import RefineOptions
from toolkit.temporal import gaussian_filter_time

from .runners import Runner, SerialRunner, count_tasks, tally
from .work import _read_work, _work_file, read_frame_silhouettes

__all__ = ["refinement_cameras", "refine_frame_task", "RefinedFrames", "refine_frames"]


def refinement_cameras(take: Take, frames: Sequence[int]) -> list[str]:
    """Cameras that recorded every frame of ``frames`` (the refinement needs one camera
    set for a whole sequence)."""
    dropped = take.dropped()
    lo, hi = min(frames), max(frames)
    names = [c.name for c in take.rig if not any(lo <= f <= hi for f in dropped[c.name])]
    if not names:
        raise ValueError(f"{take.path}: no camera recorded every frame of {lo}:{hi + 1}; cannot refine")
    return names


def _options_key(options: RefineOptions, seed: int, cameras: Sequence[str]) -> str:
    doc = repr((sorted(asdict(options).items()), int(seed), list(cameras))).encode()
    return hashlib.sha1(doc).hexdigest()[:16]


def refine_frame_task(frame: int, take_path: str, out_dir: str, cameras: list[str],
                      options: RefineOptions, seed: int) -> str:
    """Refine one frame of a reconstruction, reading and writing files only.

    Reads ``OUT/meshes_stc/<frame>.ply`` (the silhouette fit, with its ``segment``
    labels), the frame's colour-corrected images from the take, and its silhouettes
    (those the pipeline kept in ``OUT/.work/silhouettes/``, else the take's masks or
    background subtraction);
    writes the raw normal displacement to ``OUT/.work/refine/<frame>.npz``, atomically,
    with a key of the options, seed and cameras (a resumed run reuses only matching
    files). Returns that path.
    """
    from studiocap.silhouettes import frame_silhouettes
    from toolkit.refine import refine_surface

    take = Take.open(take_path)
    out = Path(out_dir)
    stc = out / "meshes_stc" / f"{frame:06d}.ply"
    mesh = read_mesh(stc)
    seg = read_vertex_labels(stc, name="segment")
    by_name = {c.name: c for c in take.rig}
    cams = [by_name[n] for n in cameras]
    kept = read_frame_silhouettes(out, frame)
    names, ms = kept if kept is not None else frame_silhouettes(take, frame)
    masks = dict(zip(names, ms))
    missing = [n for n in cameras if n not in masks]
    if missing:
        raise ValueError(f"{take.path}: frame {frame} has no silhouette in camera(s) {missing}")
    images = [c.apply_color_transform(take.image(c.name, frame)) for c in cams]
    from threadpoolctl import threadpool_limits

    # One BLAS thread: the refinement's small dense products gain nothing from more, and
    # threads fighting over two cores made a frame 1.5x slower (34 s -> 22 s for 4 frames
    # at 512 px, measured); several workers then share the cores without oversubscription.
    with threadpool_limits(limits=1, user_api="blas"):
        res = refine_surface(mesh.V, mesh.F, images, cams, [masks[n] for n in cameras], vertex_segment=seg,
                             options=options, rng=np.random.default_rng([int(seed), int(frame)]))
    buf = io.BytesIO()
    np.savez(buf, displacement=res.displacement, key=np.array(_options_key(options, seed, cameras)),
             n_seeds=np.array(res.stats.get("n_seeds", 0)))
    path = _work_file(out, frame)
    path.parent.mkdir(parents=True, exist_ok=True)
    atomic_write(path, buf.getvalue())
    return str(path)


class RefinedFrames(NamedTuple):
    """What :func:`refine_frames` did."""

    frames: list[int]
    computed: list[int]  # frames refined in this run (the others were resumed)
    displacement: np.ndarray  # (T, n) after the temporal filter [m]
    raw_displacement: np.ndarray  # (T, n) [m]


def refine_frames(
    take: Take | str | os.PathLike,
    out_dir: str | os.PathLike,
    frames: Sequence[int],
    *,
    runner: Runner | None = None,
    options: RefineOptions | None = None,
    seed: int = 0,
    sigma_frames: float = 1.0,
    resume: bool = False,
    exclude_cameras: Sequence[str] = (),
    progress: Callable[[str], None] | None = None,
) -> RefinedFrames:
    """The dynamic refinement (Sect. 7) of every frame of an output, one task per frame.

    Each frame's silhouette-fit mesh in ``OUT/meshes_stc/`` is refined by
    :func:`toolkit.refine.refine_surface` in a task (:func:`refine_frame_task`), on
    ``runner`` (default: in this process). Then the raw displacements are filtered over
    time (:func:`toolkit.temporal.gaussian_filter_time`, as
    :func:`toolkit.refine.refine_sequence` does) and ``OUT/meshes/<frame>.ply`` written.

    Parameters
    ----------
    take : Take or path-like
    out_dir : path-like
        The output folder, with ``meshes_stc/`` written.
    frames : sequence of int
        The frames to refine (every one must have a ``meshes_stc`` mesh).
    runner : Runner, optional
        :func:`open_runner`'s; default :class:`SerialRunner`.
    options : RefineOptions, optional
        Default :class:`toolkit.refine.RefineOptions` (the pipeline's).
    seed : int, default 0
        Frame ``f`` draws from ``default_rng([seed, f])``.
    sigma_frames : float, default 1.0
        Temporal Gaussian [frames]; 0 disables it.
    resume : bool, default False
        Reuse the raw displacements of frames already refined by an earlier run with
        the same options, seed and cameras (``OUT/.work/refine/``).
    exclude_cameras : sequence of str
        Cameras left out (``reconstruct`` leaves out a camera whose masks are all
        foreground).
    progress : callable(str), optional

    Returns
    -------
    RefinedFrames
    """
    tk = take if isinstance(take, Take) else Take.open(take)
    out = Path(out_dir)
    todo = sorted(int(f) for f in frames)
    if not todo:
        raise ValueError("no frames to refine")
    opt = options if options is not None else RefineOptions()
    run = runner if runner is not None else SerialRunner()
    cams = [c for c in refinement_cameras(tk, todo) if c not in set(exclude_cameras)]
    if not cams:
        raise ValueError(f"{tk.path}: every camera that recorded frames {todo[0]}:{todo[-1] + 1} is left out; cannot refine")
    key = _options_key(opt, seed, cams)
    first = read_mesh(out / "meshes_stc" / f"{todo[0]:06d}.ply")
    n = len(first.V)
    raw: dict[int, np.ndarray] = {}
    if resume:
        for f in todo:
            d = _read_work(_work_file(out, f), key, n)
            if d is not None:
                raw[f] = d
        count_tasks(run, len(raw))
        if raw and progress is not None:
            progress(f"resuming: {len(raw)} of {len(todo)} frames already refined")
    pending = [f for f in todo if f not in raw]
    for j, (f, path) in enumerate(run.map(refine_frame_task, pending, str(tk.path), str(out), cams, opt, int(seed),
                                          key="refine"), start=1):
        d = _read_work(Path(path), key, n)
        if d is None:
            raise ValueError(f"{path}: the refinement of frame {f} wrote no readable result")
        raw[f] = d
        if progress is not None:
            progress(f"refined frame {f} ({j}/{len(pending)}, {run.workers} worker(s){tally(run)})")
    R = np.stack([raw[f] for f in todo])
    D = gaussian_filter_time(R, sigma_frames=sigma_frames, axis=0)
    seg = read_vertex_labels(out / "meshes_stc" / f"{todo[0]:06d}.ply", name="segment")
    (out / "meshes").mkdir(parents=True, exist_ok=True)
    for t, f in enumerate(todo):
        m = first if t == 0 else read_mesh(out / "meshes_stc" / f"{f:06d}.ply")
        V = displace_along_normals(m.V, m.F, D[t], normals=per_vertex_normals(m.V, m.F, degenerate="zero"))
        write_mesh(out / "meshes" / f"{f:06d}.ply", V, m.F, labels=seg, label_name="segment")
    return RefinedFrames(todo, pending, D, R)

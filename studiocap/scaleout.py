"""Scale-out of the per-frame stages on Dask distributed.

A studio records minutes, not 24 frames; the per-frame stages (silhouettes and chunked
tracking in :mod:`studiocap.chunks`; here 2D keypoints, the dynamic refinement of
Sect. 7, free-viewpoint rendering) are independent from frame to frame and run as one
task per frame on a Dask cluster: a :class:`distributed.LocalCluster` of
worker processes on this machine (``--workers N``) or an existing cluster
(``--scheduler ADDRESS``). Without either, the same task functions run in this process,
one after the other (:class:`SerialRunner`), so a distributed run and a serial one
compute exactly the same thing.

Workers: a local cluster's workers are processes with one thread each; every worker of
a cluster (also one restarted after a crash) limits OpenCV and BLAS to one thread and
imports the heavy modules before its first task (a worker plugin: :func:`limit_threads`,
:func:`warm_up`). Measured on the project's 2-core VM, the serial refinement is
single-threaded already (the main thread does 98-99 % of its CPU time: the seed search
of Sect. 7.2, NumPy and SciPy's ``map_coordinates``; Open3D's ray casting threads add
about 1 %), so 2 workers could approach 2x on 2 free cores; the figures, with the other
jobs of the machine, are in ``docs/EXPERIMENTS.md``.

Shared-filesystem assumption: tasks receive **paths** (the take, the output folder), not
images. Every worker reads its frame's images, masks and meshes from the take and the
output folder itself and writes its result there, atomically (a temporary file renamed
over the target), so the scheduler never carries pixels and a worker lost mid-task loses
no finished frame: the task is simply run again elsewhere (``retries``). On a cluster
of several machines, the take and the output folder must therefore be on a filesystem
every worker mounts at the same path (NFS, a cluster filesystem).

Randomness: each frame's refinement draws its seeds from its own generator,
``numpy.random.default_rng([seed, frame])``, never from a stream shared across frames,
so a frame's result does not depend on which worker ran it, in which order, or which
frames came before it.

The temporal filter of Sect. 7.3 (a Gaussian over neighbouring frames' displacements)
couples frames; it runs on the client once every frame's raw displacement is on disk,
and is cheap (a few milliseconds per frame).
"""

from __future__ import annotations

import hashlib
import io
import os
from collections.abc import Callable, Iterator, Sequence
from contextlib import contextmanager
from dataclasses import asdict
from pathlib import Path
from typing import Any, NamedTuple, Protocol

import numpy as np

from ingest.take import Take
from toolkit.fileio import atomic_write
from toolkit.mesh import displace_along_normals, per_vertex_normals, read_mesh, read_vertex_labels, write_mesh
from toolkit.refine import RefineOptions
from toolkit.temporal import gaussian_filter_time

__all__ = ["Runner", "SerialRunner", "DaskRunner", "open_runner", "count_tasks", "tally", "limit_threads", "warm_up", "refine_frame_task",
           "write_frame_silhouettes", "read_frame_silhouettes",
           "RefinedFrames", "refine_frames", "refinement_cameras", "WORK_DIR",
           "render_frame_task", "render_frames", "keypoint_frame_task", "keypoint_frames"]

#: Per-frame intermediate results inside the output folder (kept for ``--resume``).
WORK_DIR = ".work"

#: Dask settings of a local cluster's workers. Dask starts workers with
#: ``MALLOC_TRIM_THRESHOLD_=65536``, which turns off glibc's adaptive mmap threshold: every
#: array above 128 kB is then a fresh ``mmap`` (page faults, zeroed pages), and a
#: refinement frame cost a worker 2.6x the CPU time it costs in this process (14.4 s
#: against 5.5 s, measured on the project's VM, docs/EXPERIMENTS.md). Workers here keep
#: glibc's defaults (and one OpenMP/BLAS thread), have no statistical profiler (a stack
#: sample every 10 ms), and a system monitor every 5 s instead of every 0.5 s.
WORKER_CONFIG = {
    "distributed.nanny.pre-spawn-environ": {"OMP_NUM_THREADS": 1, "MKL_NUM_THREADS": 1, "OPENBLAS_NUM_THREADS": 1},
    "distributed.worker.profile.enabled": False,
    "distributed.admin.system-monitor.interval": "5s",
}


class Runner(Protocol):
    """Runs tasks: one per item (:meth:`map`), or single ones depending on others' results
    (:meth:`submit`, whose handles may be arguments of later submits; :meth:`result`)."""

    workers: int

    def map(self, fn: Callable[..., Any], items: Sequence[Any], *args: Any, key: str = "task") -> Iterator[tuple[Any, Any]]:
        ...

    def submit(self, fn: Callable[..., Any], *args: Any, key: str) -> Any:
        ...

    def result(self, handle: Any) -> Any:
        ...

    def broadcast(self, value: Any) -> Any:
        ...

    def plan(self, n: int) -> None:
        ...


class _Tally:
    """The run's task count for the client's progress lines: :meth:`plan` adds the tasks
    a stage will run (or skip, resuming) to the run's total; each finished task counts
    (:func:`count_tasks`, :func:`tally`)."""

    planned = 0
    finished = 0

    def plan(self, n: int) -> None:
        """Add ``n`` tasks to the run's total."""
        self.planned += int(n)


class SerialRunner(_Tally):
    """The tasks in this process, one after the other (the default run)."""

    workers = 1

    def map(self, fn: Callable[..., Any], items: Sequence[Any], *args: Any, key: str = "task") -> Iterator[tuple[Any, Any]]:
        for item in items:
            r = fn(item, *args)
            self.finished += 1
            yield item, r

    def submit(self, fn: Callable[..., Any], *args: Any, key: str) -> Any:
        """Run ``fn(*args)`` now; the handle is the result itself."""
        return fn(*args)

    def result(self, handle: Any) -> Any:
        self.finished += 1
        return handle

    def broadcast(self, value: Any) -> Any:
        """``value`` itself (every task of this process shares it)."""
        return value


class DaskRunner(_Tally):
    """The tasks on a Dask cluster, each retried on another worker if its worker dies.

    Parameters
    ----------
    client : distributed.Client
    retries : int, default 3
        How often a task whose worker died (or that raised) is run again.
    """

    def __init__(self, client: Any, *, retries: int = 3) -> None:
        self.client = client
        self.retries = int(retries)

    @property
    def workers(self) -> int:
        return max(1, len(self.client.scheduler_info().get("workers", {})))

    def map(self, fn: Callable[..., Any], items: Sequence[Any], *args: Any, key: str = "task") -> Iterator[tuple[Any, Any]]:
        from distributed import as_completed

        # tasks take paths and small options, never images: nothing large to scatter
        futures = {}
        token = _token(fn, args)
        for item in items:
            fut = self.client.submit(fn, item, *args, key=f"{key}-{item}-{token}",
                                     retries=self.retries, pure=False)
            futures[fut] = item
        for fut in as_completed(futures):
            r = fut.result()
            self.finished += 1
            yield futures[fut], r

    def submit(self, fn: Callable[..., Any], *args: Any, key: str) -> Any:
        """A future of ``fn(*args)``; futures among ``args`` are dependencies (Dask waits
        for them and passes their results)."""
        return self.client.submit(fn, *args, key=f"{key}-{_token(fn, [a for a in args if not _is_future(a)])}",
                                  retries=self.retries, pure=False)

    def result(self, handle: Any) -> Any:
        r = handle.result()
        self.finished += 1
        return r

    def broadcast(self, value: Any) -> Any:
        """A future of ``value`` held by every worker (sent once, not with each task)."""
        # in a list: a tuple (a NamedTuple such as BodyShape) would be scattered field by field
        return self.client.scatter([value], broadcast=True, hash=False)[0]


def count_tasks(runner: Any, n: int = 1) -> None:
    """Count ``n`` tasks of the run as done without running them (frames a resumed run
    skips), so the run's progress total stays right."""
    if isinstance(runner, _Tally):
        runner.finished += int(n)


def tally(runner: Any) -> str:
    """``'; 12/48 tasks of the run'`` when the run planned its total
    (:meth:`DaskRunner.plan`), else ``''``: appended to each stage's progress line so the
    client shows one count for the whole run."""
    if not isinstance(runner, _Tally) or runner.planned <= 0:
        return ""
    return f"; {runner.finished}/{runner.planned} tasks of the run"


def _is_future(x: Any) -> bool:
    return type(x).__name__ == "Future"


def _token(fn: Callable[..., Any], args: Sequence[Any]) -> str:
    import cloudpickle  # as Dask pickles a task's arguments: closures included

    h = hashlib.sha1(fn.__name__.encode())
    h.update(cloudpickle.dumps(args))
    return h.hexdigest()[:10]


@contextmanager
def open_runner(*, workers: int | None = None, scheduler: str | None = None,
                memory_limit: str = "4GiB", retries: int = 3) -> Iterator[Runner]:
    """A runner for the per-frame stages.

    Parameters
    ----------
    workers : int, optional
        Start a :class:`distributed.LocalCluster` of this many worker processes (one
        thread each: the numerics below are single-threaded or release the GIL poorly).
    scheduler : str, optional
        The address of an existing cluster's scheduler (``tcp://host:8786``).
    memory_limit : str, default '4GiB'
        Per-worker memory limit of a local cluster (Dask pauses, then restarts, a worker
        beyond it).
    retries : int, default 3
        Task retries after a worker died.

    Yields
    ------
    Runner
        :class:`SerialRunner` when neither ``workers`` nor ``scheduler`` is given.
    """
    if workers is not None and scheduler is not None:
        raise ValueError("give workers or scheduler, not both")
    if workers is None and scheduler is None:
        yield SerialRunner()
        return
    try:
        from distributed import Client, LocalCluster
    except ImportError:  # pragma: no cover - dask is a core dependency
        raise ValueError("--workers and --scheduler need Dask: pip install 'dask[distributed]'") from None
    if workers is not None:
        if int(workers) < 1:
            raise ValueError(f"workers must be >= 1, got {workers}")
        import dask

        # the workers' statistical profiler (a stack sample every 10 ms) and a system monitor
        # at 2 Hz cost an idle worker 1.7 % of a core (measured, docs/EXPERIMENTS.md): off / slower
        with dask.config.set(WORKER_CONFIG):
            # no dashboard; the scheduler's HTTP server (health, metrics) still starts, on a free
            # port of this host rather than 8787 (which warned "Port 8787 is already in use"
            # whenever another cluster or a second run had it)
            cluster = LocalCluster(n_workers=int(workers), threads_per_worker=1, processes=True,
                                   memory_limit=memory_limit, dashboard_address=None,
                                   scheduler_kwargs={"dashboard_address": "127.0.0.1:0"})
        client = Client(cluster)
        try:
            _set_up_workers(client)
            yield DaskRunner(client, retries=retries)
        finally:
            client.close()
            cluster.close()
    else:
        try:
            client = Client(scheduler, timeout="20s")
        except OSError as exc:
            raise ValueError(f"cannot reach the Dask scheduler at {scheduler}: {exc}") from None
        try:
            _set_up_workers(client)
            yield DaskRunner(client, retries=retries)
        finally:
            client.close()


def limit_threads() -> None:
    """One thread for OpenCV and for BLAS in this process (a worker of a cluster whose
    workers share the cores; the refinement's numerics gain nothing from more, measured
    in ``docs/EXPERIMENTS.md``)."""
    import cv2
    from threadpoolctl import threadpool_limits

    cv2.setNumThreads(1)
    threadpool_limits(limits=1, user_api="blas")


def warm_up() -> None:
    """Import what the per-frame tasks need (Open3D alone takes 1-4 s) so that a worker's
    first task is not slower than the others."""
    import open3d  # noqa: F401

    import studiocap.silhouettes  # noqa: F401
    import toolkit.refine  # noqa: F401
    import toolkit.render  # noqa: F401


class _WorkerSetUp:
    """A Dask worker plugin: :func:`limit_threads` and :func:`warm_up` on every worker,
    including those started later (a restarted worker after a crash)."""

    name = "studiocap-set-up"

    def setup(self, worker: Any) -> None:
        limit_threads()
        warm_up()


def _set_up_workers(client: Any) -> None:
    from distributed import WorkerPlugin

    plugin = type("StudiocapSetUp", (_WorkerSetUp, WorkerPlugin), {})()
    client.register_plugin(plugin, name=_WorkerSetUp.name)


# -- the refinement of Sect. 7, per frame -----------------------------------------------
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


def _work_file(out_dir: Path, frame: int) -> Path:
    return out_dir / WORK_DIR / "refine" / f"{frame:06d}.npz"


def _read_work(path: Path, key: str, n: int) -> np.ndarray | None:
    """The displacement in a finished work file, or None (missing, stale or damaged)."""
    try:
        with np.load(path, allow_pickle=False) as z:
            if str(z["key"]) != key or z["displacement"].shape != (n,):
                return None
            return np.array(z["displacement"])
    except (OSError, ValueError, KeyError, EOFError):
        return None


def _silhouette_file(out_dir: Path, frame: int) -> Path:
    return out_dir / WORK_DIR / "silhouettes" / f"{frame:06d}.npz"


def write_frame_silhouettes(out_dir: str | os.PathLike, frame: int, names: Sequence[str],
                            masks: Sequence[np.ndarray]) -> Path:
    """Keep one frame's silhouettes in ``OUT/.work/silhouettes/<frame>.npz`` (bit-packed),
    so later per-frame tasks read them instead of subtracting the background again."""
    buf = io.BytesIO()
    shapes = np.array([m.shape for m in masks], dtype=np.int64).reshape(-1, 2)
    np.savez(buf, names=np.array(list(names), dtype=str), shapes=shapes,
             **{f"m{i}": np.packbits(np.asarray(m, dtype=bool), axis=None) for i, m in enumerate(masks)})
    path = _silhouette_file(Path(out_dir), frame)
    path.parent.mkdir(parents=True, exist_ok=True)
    return atomic_write(path, buf.getvalue())


def read_frame_silhouettes(out_dir: str | os.PathLike, frame: int) -> tuple[list[str], list[np.ndarray]] | None:
    """The silhouettes :func:`write_frame_silhouettes` kept, or None."""
    path = _silhouette_file(Path(out_dir), frame)
    try:
        with np.load(path, allow_pickle=False) as z:
            names = [str(n) for n in z["names"]]
            masks = [np.unpackbits(z[f"m{i}"], count=int(h * w)).reshape(h, w).astype(bool)
                     for i, (h, w) in enumerate(z["shapes"])]
    except (OSError, ValueError, KeyError, EOFError):
        return None
    return names, masks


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
    cams = refinement_cameras(tk, todo)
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


# -- free-viewpoint rendering and keypoints, per frame -------------------------------------
def render_frame_task(frame: int, out_dir: str, take_path: str, views_path: str, dest: str, mesh_dir: str,
                      supersample: int = 1) -> list[str]:
    """Render one frame of a reconstruction in every camera of the rig file
    ``views_path`` (:func:`studiocap.freeview.render_output` of that frame; each PNG
    written atomically). Returns the PNG paths."""
    from toolkit.camera import read_rig

    from .freeview import render_output

    views = read_rig(views_path)
    render_output(out_dir, take_path, views, dest, frames=(int(frame), int(frame) + 1), mesh_dir=mesh_dir, video=False,
                  supersample=supersample)
    return [str(Path(dest) / c.name / f"{int(frame):06d}.png") for c in views]


def render_frames(out_dir: str | os.PathLike, take: Take | str | os.PathLike, views_path: str | os.PathLike,
                  dest: str | os.PathLike, *, frames: Sequence[int] | None = None, mesh_dir: str = "meshes",
                  supersample: int = 1, video: bool = True, resume: bool = False, runner: Runner | None = None,
                  progress: Callable[[str], None] | None = None) -> list[int]:
    """Free-viewpoint renders of a reconstruction, one task per frame.

    Every frame of ``out_dir/mesh_dir`` (or ``frames``) is rendered by
    :func:`render_frame_task` into ``dest/<cam>/<frame>.png`` on ``runner``; then, on
    the client, one MP4 per camera from those PNGs
    (:func:`studiocap.freeview.write_video`). With ``resume`` frames whose PNGs are all
    there are not rendered again. Returns the frames rendered in this call.
    """
    from toolkit.camera import read_rig

    from .freeview import output_frames, write_video

    tk = take if isinstance(take, Take) else Take.open(take)
    views = read_rig(views_path)
    todo = sorted(int(f) for f in frames) if frames is not None else output_frames(out_dir, mesh_dir=mesh_dir)
    if not todo:
        raise ValueError(f"{Path(out_dir) / mesh_dir}: no meshes to render")
    pending = [f for f in todo if not (resume and all((Path(dest) / c.name / f"{f:06d}.png").is_file() for c in views))]
    run = runner if runner is not None else SerialRunner()
    for j, (f, _) in enumerate(run.map(render_frame_task, pending, str(out_dir), str(tk.path), str(views_path),
                                       str(dest), mesh_dir, int(supersample), key="render"), start=1):
        if progress is not None:
            progress(f"rendered frame {f} in {len(views)} view(s) ({j}/{len(pending)})")
    if video:
        import cv2

        for c in views:
            images = [cv2.cvtColor(cv2.imread(str(Path(dest) / c.name / f"{f:06d}.png"), cv2.IMREAD_UNCHANGED),
                                   cv2.COLOR_BGRA2RGBA) for f in todo]
            write_video(images, Path(dest) / f"{c.name}.mp4", fps=tk.fps)
    return pending


def keypoint_frame_task(frame: int, take_path: str, keypoint_dir: str) -> int:
    """Detect the keypoints of one frame in every camera (MediaPipe Pose, single-image
    mode; :func:`ingest.keypoints.take.detect_take` of that frame), one JSON per image
    written atomically. The detector is built once per worker. Returns the frame."""
    from ingest.keypoints.take import detect_take

    detect_take(Take.open(take_path), _worker_detector(), keypoint_dir, frames=[int(frame)])
    return int(frame)


def _worker_detector() -> Any:
    """This worker's MediaPipe Pose (built on its first keypoint task, kept on the worker)."""
    from distributed import get_worker

    from ingest.keypoints.mediapipe_pose import MediaPipePose

    w = get_worker()
    det = getattr(w, "_studiocap_pose", None)
    if det is None:
        det = MediaPipePose(tracking=False)
        setattr(w, "_studiocap_pose", det)
    return det


def keypoint_frames(take: Take | str | os.PathLike, keypoint_dir: str | os.PathLike, frames: Sequence[int], *,
                    runner: Runner | None = None, progress: Callable[[str], None] | None = None) -> list[int]:
    """2D keypoints of ``frames`` into the OpenPose-style folder ``keypoint_dir``
    (``studiocap keypoints``' format), where MediaPipe is installed.

    In this process (no runner, or the serial one) one detector runs over the frames,
    camera by camera (:func:`ingest.keypoints.take.detect_take`); on a Dask runner one
    task per frame (:func:`keypoint_frame_task`), each worker with its own detector, in
    single-image mode (a tracking detector needs a camera's frames in order).

    Raises
    ------
    ValueError
        If MediaPipe is not installed (the message says how to install it).
    """
    from ingest.keypoints.mediapipe_pose import MediaPipePose, mediapipe_available
    from ingest.keypoints.take import detect_take

    if not mediapipe_available():
        MediaPipePose()  # raises the ValueError that says how to install it
    tk = take if isinstance(take, Take) else Take.open(take)
    todo = [int(f) for f in frames]
    if runner is None or isinstance(runner, SerialRunner):
        with MediaPipePose(tracking=False) as det:
            detect_take(tk, det, keypoint_dir, frames=todo, progress=progress)
        return todo
    for j, (f, _) in enumerate(runner.map(keypoint_frame_task, todo, str(tk.path), str(keypoint_dir), key="keypoints"),
                               start=1):
        if progress is not None:
            progress(f"keypoints of frame {f} ({j}/{len(todo)})")
    return todo

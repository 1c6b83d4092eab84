"""Where the per-frame tasks run: in this process or on a Dask cluster (:mod:`studiocap.scaleout`)."""

from __future__ import annotations

import hashlib
from collections.abc import Callable, Iterator, Sequence
from contextlib import contextmanager
from typing import Any, Protocol

__all__ = ["Runner", "SerialRunner", "DaskRunner", "open_runner", "count_tasks", "tally", "limit_threads", "warm_up",
           "WORKER_CONFIG"]

#: Dask settings of a local cluster's workers. Dask starts workers with
#: ``MALLOC_TRIM_THRESHOLD_=65536``, which turns off glibc's adaptive mmap threshold: every
#: array above 128 kB is then a fresh ``mmap`` (page faults, zeroed pages), and a
#: refinement frame cost a worker 2.6x the CPU time it costs in this process (14.4 s
#: against 5.5 s, measured on the project's VM, docs/EXPERIMENTS.md). Workers here keep
#: glibc's defaults (and one OpenMP/BLAS thread), have no statistical profiler (a stack
#: sample every 10 ms), and a system monitor every 5 s instead of every 0.5 s. The event
#: loops' health tick runs every 0.5 s instead of 20 ms and the workers check their memory
#: every second instead of every 0.1 s: an idle two-worker cluster spent 0.105 s of CPU a
#: second, 0.018 s with both (``docs/EXPERIMENTS.md``, session 14).
WORKER_CONFIG = {
    "distributed.nanny.pre-spawn-environ": {"OMP_NUM_THREADS": 1, "MKL_NUM_THREADS": 1, "OPENBLAS_NUM_THREADS": 1},
    "distributed.worker.profile.enabled": False,
    "distributed.admin.system-monitor.interval": "5s",
    "distributed.admin.tick.interval": "500ms",
    "distributed.worker.memory.monitor-interval": "1s",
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

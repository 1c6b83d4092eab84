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

Where each part lives: :mod:`.runners` (the serial and Dask runners, the workers'
set-up), :mod:`.work` (the per-frame files in ``OUT/.work/``), :mod:`.refine` (the
refinement of Sect. 7 per frame), :mod:`.render` (free-viewpoint renders per frame) and
:mod:`.keypoints` (2D keypoints per frame); chunked tracking is :mod:`studiocap.chunks`.
"""

from __future__ import annotations

from .keypoints import keypoint_frame_task, keypoint_frames
from .refine import RefinedFrames, refine_frame_task, refine_frames, refinement_cameras
from .render import render_frame_task, render_frames
from .runners import DaskRunner, Runner, SerialRunner, count_tasks, limit_threads, open_runner, tally, warm_up
from .work import WORK_DIR, read_frame_silhouettes, write_frame_silhouettes

__all__ = ["Runner", "SerialRunner", "DaskRunner", "open_runner", "count_tasks", "tally", "limit_threads", "warm_up", "refine_frame_task",
           "write_frame_silhouettes", "read_frame_silhouettes",
           "RefinedFrames", "refine_frames", "refinement_cameras", "WORK_DIR",
           "render_frame_task", "render_frames", "keypoint_frame_task", "keypoint_frames"]

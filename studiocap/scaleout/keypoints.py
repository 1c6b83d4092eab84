"""2D keypoints of a take, one task per frame (:mod:`studiocap.scaleout`)."""

from __future__ import annotations

import os
from collections.abc import Callable, Sequence
from typing import Any

from ingest.take import Take

from .runners import Runner, SerialRunner, tally

__all__ = ["keypoint_frame_task", "keypoint_frames"]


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
    runner.plan(len(todo))  # the run's total (reconstruct planned its silhouette and refinement tasks)
    for j, (f, _) in enumerate(runner.map(keypoint_frame_task, todo, str(tk.path), str(keypoint_dir), key="keypoints"),
                               start=1):
        if progress is not None:
            progress(f"keypoints of frame {f} ({j}/{len(todo)}{tally(runner)})")
    return todo

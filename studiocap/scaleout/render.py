"""Free-viewpoint renders of a reconstruction, one task per frame (:mod:`studiocap.scaleout`)."""

from __future__ import annotations

import os
from collections.abc import Callable, Sequence
from pathlib import Path

from ingest.take import Take

from .runners import Runner, SerialRunner

__all__ = ["render_frame_task", "render_frames"]


def render_frame_task(frame: int, out_dir: str, take_path: str, views_path: str, dest: str, mesh_dir: str,
                      supersample: int = 1) -> list[str]:
    """Render one frame of a reconstruction in every camera of the rig file
    ``views_path`` (:func:`studiocap.freeview.render_output` of that frame; each PNG
    written atomically). Returns the PNG paths."""
    from toolkit.rig_file import read_rig

    from ..freeview import render_output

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
    from toolkit.rig_file import read_rig

    from ..freeview import output_frames, write_video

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

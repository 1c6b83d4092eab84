"""The state of a reconstruction run in its output folder: interrupted runs and ``--resume``.

``OUT/.work/run.json`` marks a run in progress (``running``), finished (``done``) or
stopped by a refused input (``failed``, with the reason) with the key of its take,
frames and options (:func:`run_key`); ``OUT/.work/fit.json``
holds a finished silhouette fit, which a resumed run reads back
(:func:`read_finished_fit`) instead of fitting again. See ``docs/FORMATS.md``
(interrupted runs).
"""

from __future__ import annotations

import dataclasses
import json
import os
import uuid
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from ingest.take import Take
from toolkit.body.model import BodyModel, BodyShape, PosedBody
from toolkit.fileio import check_output_location, check_real_folders, write_json

from .scaleout import WORK_DIR

if TYPE_CHECKING:
    from .reconstruct import FitConfig

__all__ = ["OUTPUT_FILES", "check_output_folder", "check_beside_output", "begin_run", "abandon_run", "finish_run", "read_finished_fit", "run_key"]


def run_key(take: Take, cfg: FitConfig, a: int, b: int, refine: bool, keypoints: Any = None) -> str:
    """What makes two runs the same run: the take (its take.toml and rig), the frames,
    the options (the keypoints among them)."""
    import hashlib

    h = hashlib.sha1()
    for name in ("take.toml", "rig.toml"):
        p = take.path / name
        h.update(p.read_bytes() if p.is_file() else b"")
    kp = keypoints if keypoints in (None, False, True, "auto") else str(Path(keypoints).resolve())
    h.update(repr((str(take.path.resolve()), a, b, bool(refine), sorted(dataclasses.asdict(cfg).items()))).encode())
    if kp not in (None, False):
        h.update(repr(("keypoints", kp)).encode())
    return h.hexdigest()[:16]


#: The runs this process has begun and not finished: output folder -> the token in its run.json.
_ACTIVE: dict[str, str] = {}

#: What a reconstruction writes into its output folder (besides ``overlays/`` and ``.work/``).
OUTPUT_FILES = ("body.json", "poses.json", "report.json", "keypoints3d.json", "meshes", "meshes_stc")


def check_output_folder(out: Path, *, inputs: dict[str, Any]) -> None:
    """Refuse an output folder a run would damage: the take or another input (or inside
    one, :func:`toolkit.fileio.check_output_location`), sub-folders that are links into
    another folder, and a folder that holds a reconstruction's files (``meshes/*.ply``,
    ``poses.json``, ...) but no run of studiocap's (no ``.work/run.json``): a run replaces
    those files and deletes meshes of frames it does not write.

    Raises
    ------
    ValueError
        Naming the folder and what is wrong.
    """
    check_output_location(out, inputs)
    check_real_folders(out, ("meshes", "meshes_stc", WORK_DIR, "overlays"))
    if not out.is_dir() or (out / WORK_DIR / "run.json").is_file():
        return
    found = [n for n in OUTPUT_FILES if (out / n).is_file() or any((out / n).glob("*.ply"))]
    if found:
        raise ValueError(f"{out}: holds {', '.join(found)} of no studiocap run (no .work/run.json); a reconstruction "
                         "would replace or delete them: give an empty or new folder")


def check_beside_output(target: str | os.PathLike, out: str | os.PathLike, **others: str | os.PathLike | None) -> Path:
    """Refuse a file that a command reading the reconstruction ``out`` would write over
    what it reads: one of ``out``'s :data:`OUTPUT_FILES`, anything inside its mesh
    folders or ``.work/``, or an input in ``others`` (name -> path: the truth, the take),
    or inside one. Beside them (``OUT/performance.glb``) is fine. Returns ``target``.

    Raises
    ------
    ValueError
        Naming ``target`` and the input.
    """
    o = Path(out)
    inputs: dict[str, Any] = {f"reconstruction's {n}": o / n for n in OUTPUT_FILES}
    inputs["reconstruction's work folder"] = o / WORK_DIR
    inputs.update({k.replace("_", " "): v for k, v in others.items()})
    return check_output_location(target, inputs)


def begin_run(out: Path, key: str, *, resume: bool) -> dict[str, Any] | None:
    """Mark ``out`` as holding a run in progress; return the finished fit to resume, if any.

    Raises
    ------
    ValueError
        ``out`` holds an interrupted run and ``resume`` is off, or ``resume`` is on and
        the interrupted run was another (other take, frames or options).
    """
    marker = out / WORK_DIR / "run.json"
    marker.parent.mkdir(parents=True, exist_ok=True)
    state = None
    if marker.is_file():
        try:
            state = json.loads(marker.read_text(encoding="utf-8"))
        except (OSError, ValueError):
            state = {"state": "running", "key": None}
    if state is not None and state.get("state") == "running" and not resume:
        raise ValueError(f"{out}: holds an interrupted reconstruction (.work/run.json); rerun with --resume to "
                         f"continue it, or write to another folder")
    if resume and state is not None and state.get("key") not in (None, key):
        raise ValueError(f"{out}: the run there used another take, frames or options; --resume cannot continue it")
    token = uuid.uuid4().hex
    write_json(marker, {"state": "running", "key": key, "run": token})
    _ACTIVE[str(out.resolve())] = token
    if not resume:
        return None
    fit = out / WORK_DIR / "fit.json"
    try:
        doc = json.loads(fit.read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return None
    return doc if doc.get("key") == key else None


def read_finished_fit(out: Path, model: BodyModel, frames: list[int], fit: dict[str, Any]) -> tuple[BodyShape, dict[int, PosedBody], dict[str, Any]]:
    """The silhouette fit a run finished: the shape, the posed bodies, the report's fit figures."""
    from toolkit.body.model import read_body_json, read_poses_json

    _, shape = read_body_json(out / "body.json")
    doc = read_poses_json(out / "poses.json")
    by_frame = {int(r["frame"]): np.asarray(r["values"], dtype=float) for r in doc["frames"]}
    missing = [f for f in frames if f not in by_frame]
    if missing:
        raise ValueError(f"{out / 'poses.json'}: lacks frames {missing[:5]} of the run to resume")
    poses = np.array([by_frame[f] for f in frames])
    posed = {f: model.evaluate(shape, p) for f, p in zip(frames, poses)}
    info = {k: v for k, v in fit.items() if k != "key"}
    info["poses"] = poses
    return shape, posed, info


def abandon_run(out: Path, reason: str) -> None:
    """Mark the run this process began in ``out`` as ``failed`` (a refused input, not an
    interruption), so that the next run is not taken for one to resume; a run begun by
    another process or call is left as it is."""
    token = _ACTIVE.pop(str(Path(out).resolve()), None)
    marker = Path(out) / WORK_DIR / "run.json"
    try:
        state = json.loads(marker.read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return
    if token is not None and state.get("run") == token and state.get("state") == "running":
        write_json(marker, {**state, "state": "failed", "reason": reason})


def finish_run(out: Path, key: str, frames: list[int]) -> None:
    """Remove meshes of frames this run did not write (an earlier, longer run's), then
    mark the run done."""
    keep = {f"{f:06d}.ply" for f in frames}
    for sub in ("meshes", "meshes_stc"):
        d = out / sub
        if d.is_dir():
            for p in d.glob("*.ply"):
                if p.name not in keep and not p.is_symlink():
                    p.unlink()
    _ACTIVE.pop(str(out.resolve()), None)
    write_json(out / WORK_DIR / "run.json", {"state": "done", "key": key})

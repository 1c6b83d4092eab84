"""OpenPose-style per-frame keypoint JSON: what Pose2Sim and EasyMocap read and write.

The layout of FORMATS.md (``studiocap keypoints TAKE --out DIR``)::

    DIR/names.json                 # {"format": "studiocap-keypoint-names/1", "names": [...]}
    DIR/<cam>/<frame>.json         # frame written %06d
        {"version": 1.3, "people": [{"person_id": [-1], "pose_keypoints_2d": [x, y, c, ...]}]}

Positions are pixels with (0, 0) the centre of the top-left pixel; a keypoint that was
not found is written ``0, 0, 0`` (OpenPose's convention) and read back as missing. The
reader also takes other tools' folders: a frame's index is the last run of digits in the
file name (OpenPose writes ``<video>_000000000012_keypoints.json``), ``names.json`` may
be a plain list or absent (the names of a known model are then taken from the count),
and of several people the one with the largest summed confidence is used.
"""

from __future__ import annotations

import json
import os
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from toolkit.fileio import atomic_write, frame_number, read_json

from .protocol import Keypoints2D, check_keypoints, names_for_count

__all__ = [
    "NAMES_FORMAT",
    "write_openpose_frame",
    "read_openpose_frame",
    "write_names",
    "read_names",
    "OpenPoseFolder",
    "frame_path",
]

NAMES_FORMAT = "studiocap-keypoint-names/1"


def _write_text(path: Path, text: str) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    atomic_write(path, text)


def write_openpose_frame(path: str | os.PathLike, people: Sequence[Keypoints2D]) -> None:
    """Write one image's keypoints as an OpenPose JSON file.

    Parameters
    ----------
    path : path
        The file (parent folders are created).
    people : sequence of Keypoints2D
        One entry per person (empty: no person found).
    """
    out = []
    for i, kp in enumerate(people):
        kp = check_keypoints(kp.uv, kp.confidence, name=f"people[{i}]")
        arr = np.column_stack([np.nan_to_num(kp.uv), kp.confidence])
        arr[kp.confidence <= 0] = 0.0
        out.append({"person_id": [-1], "pose_keypoints_2d": [round(float(v), 3) for v in arr.ravel()],
                    "face_keypoints_2d": [], "hand_left_keypoints_2d": [], "hand_right_keypoints_2d": []})
    _write_text(Path(path), json.dumps({"version": 1.3, "people": out}, allow_nan=False))


def read_openpose_frame(path: str | os.PathLike, *, n_keypoints: int | None = None) -> list[Keypoints2D]:
    """Read the people of an OpenPose JSON file.

    Parameters
    ----------
    path : path
    n_keypoints : int, optional
        Expected number of keypoints per person.

    Returns
    -------
    list of Keypoints2D
        One per person, in file order; a keypoint with confidence 0 is missing (NaN).

    Raises
    ------
    ValueError
        Naming the file: not JSON, no ``people`` list, a ``pose_keypoints_2d`` whose
        length is not a multiple of 3 or not ``3 * n_keypoints``, a coordinate that is
        infinite or beyond :data:`~ingest.keypoints.protocol.MAX_KEYPOINT_PX` (a keypoint
        with confidence 0 is missing, whatever its coordinates).
    """
    p = Path(path)
    data = read_json(p, missing="no such keypoint file")
    people = data.get("people") if isinstance(data, dict) else None
    if not isinstance(people, list):
        raise ValueError(f"{p}: no 'people' list (an OpenPose keypoint file has {{\"people\": [...]}})")
    out = []
    for i, person in enumerate(people):
        flat = person.get("pose_keypoints_2d") if isinstance(person, dict) else None
        if not isinstance(flat, list) or len(flat) % 3 or not all(isinstance(v, (int, float)) for v in flat):
            raise ValueError(f"{p}: people[{i}].pose_keypoints_2d must be a list of numbers x, y, c, ...")
        if n_keypoints is not None and len(flat) != 3 * n_keypoints:
            raise ValueError(f"{p}: people[{i}] has {len(flat) // 3} keypoints, expected {n_keypoints}")
        a = np.asarray(flat, dtype=np.float64).reshape(-1, 3)
        conf = np.clip(a[:, 2], 0.0, 1.0)
        uv = a[:, :2].copy()
        uv[conf <= 0] = np.nan
        out.append(check_keypoints(uv, conf, name=f"{p}: people[{i}]"))
    return out


def write_names(folder: str | os.PathLike, names: Sequence[str]) -> Path:
    """Write ``folder/names.json``; returns its path."""
    names = [str(n) for n in names]
    path = Path(folder) / "names.json"
    _write_text(path, json.dumps({"format": NAMES_FORMAT, "names": names}, indent=1))
    return path


def read_names(folder: str | os.PathLike) -> tuple[str, ...] | None:
    """The landmark names of ``folder/names.json`` (an object with ``names`` or a plain
    list), or None if the file is absent."""
    path = Path(folder) / "names.json"
    if not path.is_file():
        return None
    data = read_json(path, missing="no such names file")
    if isinstance(data, dict):
        fmt = data.get("format", NAMES_FORMAT)
        if not isinstance(fmt, str) or fmt.split("/")[0] != NAMES_FORMAT.split("/")[0] or fmt.split("/")[-1] != "1":
            raise ValueError(f"{path}: unknown format {fmt!r} (this version reads {NAMES_FORMAT!r})")
        data = data.get("names")
    if not isinstance(data, list) or not data or not all(isinstance(n, str) and n for n in data):
        raise ValueError(f"{path}: names must be a non-empty list of strings")
    return tuple(data)


class OpenPoseFolder:
    """A :class:`~ingest.keypoints.protocol.KeypointSource` over a folder of OpenPose JSON files.

    Parameters
    ----------
    folder : path
        ``folder/<cam>/*.json`` (and ``folder/names.json``).
    names : sequence of str, optional
        The landmark names when ``names.json`` is absent; by default taken from the
        keypoint count of the first file (33, 25 or 17).

    Raises
    ------
    ValueError
        If the folder does not exist, or two files of a camera carry the same frame index.
    """

    def __init__(self, folder: str | os.PathLike, *, names: Sequence[str] | None = None) -> None:
        self.folder = Path(folder)
        if not self.folder.is_dir():
            raise ValueError(f"{self.folder}: no such keypoint folder")
        self._files: dict[str, dict[int, Path]] = {}
        for cam_dir in sorted(p for p in self.folder.iterdir() if p.is_dir()):
            files: dict[int, Path] = {}
            for f in sorted(cam_dir.glob("*.json")):
                i = frame_number(f.name)
                if i is None:
                    continue
                if i in files:
                    raise ValueError(f"{f}: frame {i} already read from {files[i].name}")
                files[i] = f
            self._files[cam_dir.name] = files
        stored = read_names(self.folder)
        self._names = tuple(names) if names is not None else stored

    @property
    def cameras(self) -> list[str]:
        """The camera folders found."""
        return list(self._files)

    @property
    def names(self) -> tuple[str, ...]:
        if self._names is None:
            first = next((f for files in self._files.values() for f in files.values()), None)
            if first is None:
                raise ValueError(f"{self.folder}: no keypoint files and no names.json")
            people = read_openpose_frame(first)
            if not people:
                raise ValueError(f"{self.folder}: no names.json, and {first} holds no person to count keypoints from")
            self._names = names_for_count(len(people[0].uv))
        return self._names

    def frames(self, cam: str) -> list[int]:
        """Frame indices with a file for ``cam``, ascending."""
        return sorted(self._files.get(cam, {}))

    def keypoints(self, cam: str, frame: int) -> Keypoints2D | None:
        """The most confident person of ``cam`` at ``frame``; None if no file or nobody."""
        f = self._files.get(cam, {}).get(int(frame))
        if f is None:
            return None
        people = read_openpose_frame(f, n_keypoints=len(self.names))
        if not people:
            return None
        return max(people, key=lambda kp: float(kp.confidence.sum()))


def frame_path(folder: str | os.PathLike, cam: str, frame: int) -> Path:
    """``folder/<cam>/<frame>.json`` with the frame written %06d."""
    return Path(folder) / cam / f"{int(frame):06d}.json"


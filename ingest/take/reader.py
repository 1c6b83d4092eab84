"""Reading a take folder lazily: :class:`Take` (``docs/FORMATS.md``, paper Sect. 4).

Nothing but ``take.toml`` and ``rig.toml`` is read at :meth:`Take.open`; images, masks
and clean plates are read and checked (regular files, decodable, size equal to the
rig's camera size) when asked for. :meth:`Take.open` checks what a take may
reference: plain camera names (:func:`toolkit.checks.check_camera_name`) and a ``rig``
file inside the take. :func:`write_mask` adds silhouettes to an existing take.

Images in memory are RGB ``(h, w, 3)`` uint8; masks ``(h, w)`` bool.
"""

from __future__ import annotations

import os
from collections.abc import Iterator, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from toolkit.camera import Rig
from toolkit.rig_file import RigFileError, read_rig
from toolkit.checks import check_camera_name, check_fps, check_image_mask, check_int
from toolkit.fileio import atomic_write, read_image, read_toml

from .format import (
    TAKE_IMAGE_EXTENSIONS,
    DroppedFrameError,
    TakeError,
    TakeSummary,
    check_rig_reference,
    check_take_format,
    encode_mask,
    frame_file_name,
    frame_index,
    parse_sync_csv,
)

__all__ = ["Take", "write_mask"]


class Take:
    """A take folder, read lazily: nothing but ``take.toml`` and ``rig.toml`` at open.

    Use :meth:`Take.open`. Images are read and checked (decodable, size equal to the
    rig's camera size) only when asked for; :meth:`validate` checks everything at once.

    Attributes
    ----------
    path : pathlib.Path
        The take folder.
    rig : toolkit.camera.Rig
        The take's rig; its camera names equal :attr:`cameras`.
    cameras : list of str
        Camera (folder) names, in rig order.
    frames : int
        Number of frame indices, ``0 .. frames - 1``.
    fps : float
        Frame rate [1/s].
    init_frames : list of int
        Frames that show the initialization pose.
    sync : dict or None
        The ``[sync]`` table of ``take.toml`` (a recorded take), else None.
    """

    def __init__(self, path: str | os.PathLike, *, _meta: dict[str, Any], _rig: Rig) -> None:
        self.path = Path(path)
        take = _meta["take"]
        self.rig = _rig
        self.cameras: list[str] = list(take["cameras"])
        self.frames: int = int(take["frames"])
        self.fps: float = float(take["fps"])
        self.init_frames: list[int] = [int(i) for i in take.get("init_frames", [])]
        self.sync: dict[str, Any] | None = dict(_meta["sync"]) if "sync" in _meta else None
        self.metadata: dict[str, Any] = {k: v for k, v in take.items()
                                         if k not in ("format", "fps", "frames", "cameras", "rig", "init_frames")}

    # -- opening ------------------------------------------------------------------
    @classmethod
    def open(cls, path: str | os.PathLike) -> "Take":
        """Open the take folder ``path``.

        Raises
        ------
        TakeError
            Naming the file and the problem: no folder or ``take.toml``, bad TOML,
            unknown format version, missing or bad keys, missing or bad rig, cameras
            that do not match the rig, camera folders in ``images/`` that the rig lacks.
        """
        root = Path(os.fspath(path))
        if not root.is_dir():
            raise TakeError(f"{root}: no such take folder")
        toml_path = root / "take.toml"
        meta = read_toml(toml_path, missing="no take.toml in the take folder", error=TakeError)
        take = meta.get("take")
        if not isinstance(take, dict):
            raise TakeError(f"{toml_path}: no [take] table")
        check_take_format(take.get("format"), toml_path)
        for key in ("fps", "frames", "cameras"):
            if key not in take:
                raise TakeError(f"{toml_path}: [take] lacks the key {key!r}")
        try:
            if isinstance(take["fps"], bool) or not isinstance(take["fps"], (int, float)):
                raise TypeError(f"fps must be a number, got {type(take['fps']).__name__} {take['fps']!r}")
            check_fps(take["fps"], name="fps")
            check_int(take["frames"], name="frames", minimum=0)
        except (TypeError, ValueError) as exc:
            raise TakeError(f"{toml_path}: [take] {exc}") from None
        cams = take["cameras"]
        if not isinstance(cams, list) or not cams or not all(isinstance(c, str) and c for c in cams):
            raise TakeError(f"{toml_path}: [take] cameras must be a non-empty list of names, got {cams!r}")
        for c in cams:
            try:
                check_camera_name(c, name="camera name")
            except ValueError as exc:
                raise TakeError(f"{toml_path}: [take] cameras: {exc}") from None
        if len(set(cams)) != len(cams):
            raise TakeError(f"{toml_path}: [take] cameras repeat a name: {cams!r}")
        init = take.get("init_frames", [])
        if not isinstance(init, list) or not all(isinstance(i, int) and not isinstance(i, bool) and i >= 0 for i in init):
            raise TakeError(f"{toml_path}: [take] init_frames must be a list of frame indices >= 0, got {init!r}")
        if any(b <= a for a, b in zip(init, init[1:])):
            raise TakeError(f"{toml_path}: [take] init_frames must be increasing frame indices, got {init!r}")
        if init and init[-1] >= int(take["frames"]):
            raise TakeError(f"{toml_path}: [take] init_frames {init!r} go beyond the take's "
                            f"{int(take['frames'])} frames (0 .. {int(take['frames']) - 1})")
        if "rig" in take and not isinstance(take["rig"], str):
            raise TakeError(f"{toml_path}: [take] rig must be a file name inside the take, got {take['rig']!r}")
        if "sync" in meta and not isinstance(meta["sync"], dict):
            raise TakeError(f"{toml_path}: sync must be a table")
        rig_path = check_rig_reference(take.get("rig", "rig.toml"), root=root, toml_path=toml_path)
        if not os.path.lexists(rig_path):
            raise TakeError(f"{rig_path}: the take's rig file is missing ({toml_path.name}: rig = {take.get('rig', 'rig.toml')!r})")
        try:
            rig = read_rig(rig_path)
        except RigFileError as exc:
            raise TakeError(str(exc)) from None
        if rig.names != cams:
            raise TakeError(f"{toml_path}: [take] cameras {cams} do not match the rig's cameras {rig.names} ({rig_path})")
        dropped = meta.get("sync", {}).get("dropped")
        if dropped is not None and not (isinstance(dropped, dict) and all(
                c in cams and isinstance(n, int) and not isinstance(n, bool) and n >= 0 for c, n in dropped.items())):
            raise TakeError(f"{toml_path}: [sync] dropped must be a table of the take's cameras and frame counts >= 0, "
                            f"got {dropped!r}"[:300])
        images = root / "images"
        if images.is_dir():
            extra = sorted(p.name for p in images.iterdir() if p.is_dir() and p.name not in cams)
            if extra:
                raise TakeError(f"{images}: camera folders {extra} are not cameras of the rig {rig.names}")
        if int(take["frames"]) > 0:
            absent = [c for c in cams if not (images / c).is_dir()]
            if absent:
                raise TakeError(f"{images}: no folder for the rig's camera(s) {absent}")
            # frames counts frame sets up to the last image, and beyond it only the sets
            # every camera dropped, which a recorded take counts in [sync] dropped: a count
            # beyond that is a damaged take.toml (checked before any per-frame list is
            # allocated)
            top = max((i for c in cams for i in map(frame_index, os.listdir(images / c)) if i is not None), default=-1)
            sync = meta.get("sync")
            dropped = sync.get("dropped") if isinstance(sync, dict) else None
            counts = [v for v in dropped.values() if isinstance(v, int) and not isinstance(v, bool) and v >= 0] \
                if isinstance(dropped, dict) else []
            limit = top + 1 + max(counts, default=0)
            if int(take["frames"]) > limit:
                raise TakeError(f"{toml_path}: [take] frames = {int(take['frames'])} but the last image in "
                                f"{images} is of frame {top}" + (f" and [sync] drops at most {max(counts)} per camera"
                                                                  if counts else "") + f" (at most {limit} frames)")
        return cls(root, _meta=meta, _rig=rig)

    def __repr__(self) -> str:
        return f"Take({str(self.path)!r}, cameras={len(self.cameras)}, frames={self.frames}, fps={self.fps:g})"

    def __len__(self) -> int:
        return self.frames

    # -- paths --------------------------------------------------------------------
    def _check_cam(self, cam: str) -> str:
        if cam not in self.cameras:
            raise ValueError(f"cam must be one of the take's cameras {self.cameras}, got {cam!r}")
        return cam

    def _check_frame(self, frame: int) -> int:
        return check_int(frame, name="frame", minimum=0, maximum=self.frames - 1) if self.frames else \
            check_int(frame, name="frame", minimum=0, maximum=-1)

    def _find(self, folder: Path, frame: int) -> Path | None:
        for ext in TAKE_IMAGE_EXTENSIONS:
            p = folder / f"{frame:06d}{ext}"
            if os.path.lexists(p):
                return self._inside(p)
        return None

    def _inside(self, p: Path) -> Path:
        """``p`` if it is a file of the take: a link is followed only to a file inside the
        take folder (a take references nothing outside itself); a pipe or device is
        refused when read (:func:`toolkit.fileio.read_bytes`)."""
        if p.is_symlink():
            target = Path(os.path.realpath(p))
            root = Path(os.path.realpath(self.path))
            if root != target and root not in target.parents:
                raise TakeError(f"{p}: a link to {target}, outside the take; a take's files must be inside its folder "
                                "(copy the file in)")
        return p

    def image_path(self, cam: str, frame: int) -> Path | None:
        """Path of the image of ``cam`` at ``frame``, or None if the camera dropped it."""
        return self._find(self.path / "images" / self._check_cam(cam), self._check_frame(frame))

    def has_image(self, cam: str, frame: int) -> bool:
        """Whether ``cam`` has an image at ``frame`` (False for a dropped frame)."""
        return self.image_path(cam, frame) is not None

    def _expected_hw(self, cam: str) -> tuple[int, int]:
        w, h = self.rig[cam].size
        return h, w

    def _sized(self, img: np.ndarray, cam: str, path: Path) -> np.ndarray:
        h, w = self._expected_hw(cam)
        if img.shape[:2] != (h, w):
            raise TakeError(f"{path}: size {img.shape[1]}x{img.shape[0]} differs from the rig's size {w}x{h} of camera {cam!r}")
        return img

    # -- images -------------------------------------------------------------------
    def image(self, cam: str, frame: int) -> np.ndarray:
        """The image of ``cam`` at ``frame``.

        Returns
        -------
        (h, w, 3) uint8
            RGB; a grey (Mono8) file is returned as grey RGB.

        Raises
        ------
        DroppedFrameError
            If the camera dropped the frame (no file).
        TakeError
            If the file is unreadable or its size differs from the rig's.
        ValueError
            If ``cam`` is not a camera of the take or ``frame`` is out of range.
        """
        path = self.image_path(cam, frame)
        if path is None:
            raise DroppedFrameError(
                f"{self.path / 'images' / cam / frame_file_name(frame)}: camera {cam!r} dropped frame {frame} (no image file)"
            )
        return self._sized(read_image(path, error=TakeError), cam, path)

    def mask(self, cam: str, frame: int) -> np.ndarray | None:
        """The silhouette of ``cam`` at ``frame``: ``(h, w)`` bool (> 127 is person), or None if absent."""
        path = self._find(self.path / "masks" / self._check_cam(cam), self._check_frame(frame))
        if path is None:
            return None
        m = read_image(path, grey=True, error=TakeError)
        return check_image_mask(self._sized(m, cam, path), name=str(path))

    def has_masks(self) -> bool:
        """Whether the take has a ``masks/`` folder with at least one mask."""
        d = self.path / "masks"
        return d.is_dir() and any(any(frame_index(f) is not None for f in os.listdir(d / c))
                                  for c in self.cameras if (d / c).is_dir())

    def background(self, cam: str) -> np.ndarray | None:
        """The clean plate of ``cam``: ``(h, w, 3)`` uint8 RGB, or None if the take has none."""
        self._check_cam(cam)
        for ext in TAKE_IMAGE_EXTENSIONS:
            p = self.path / "background" / f"{cam}{ext}"
            if os.path.lexists(p):
                return self._sized(read_image(self._inside(p), error=TakeError), cam, p)
        return None

    # -- drops and iteration ------------------------------------------------------
    def frame_indices(self, cam: str) -> list[int]:
        """Sorted frame indices in ``0 .. frames - 1`` for which ``cam`` has an image file."""
        d = self.path / "images" / self._check_cam(cam)
        if not d.is_dir():
            return []
        got = {i for i in map(frame_index, os.listdir(d)) if i is not None and i < self.frames}
        return sorted(got)

    def dropped(self) -> dict[str, list[int]]:
        """Frames each camera dropped: ``{cam: [frame, ...]}`` (every camera present, maybe empty)."""
        out = {}
        for c in self.cameras:
            have = set(self.frame_indices(c))
            out[c] = [i for i in range(self.frames) if i not in have]
        return out

    def complete_frames(self) -> list[int]:
        """Frames that every camera has an image for."""
        drop = set().union(*map(set, self.dropped().values()))
        return [i for i in range(self.frames) if i not in drop]

    def images(self, frame: int) -> dict[str, np.ndarray | None]:
        """All cameras' images at ``frame``: ``{cam: (h, w, 3) uint8 RGB or None if dropped}``."""
        self._check_frame(frame)
        return {c: (self.image(c, frame) if self.has_image(c, frame) else None) for c in self.cameras}

    def iter_frames(self, *, start: int = 0, stop: int | None = None,
                    cameras: Sequence[str] | None = None) -> Iterator[tuple[int, dict[str, np.ndarray | None]]]:
        """Yield ``(frame, {cam: RGB or None})`` for ``start <= frame < stop``, reading lazily."""
        stop = self.frames if stop is None else min(int(stop), self.frames)
        cams = list(self.cameras) if cameras is None else [self._check_cam(c) for c in cameras]
        for i in range(check_int(start, name="start", minimum=0), stop):
            yield i, {c: (self.image(c, i) if self.has_image(c, i) else None) for c in cams}

    def iter_images(self, cam: str, *, start: int = 0, stop: int | None = None) -> Iterator[tuple[int, np.ndarray]]:
        """Yield ``(frame, RGB)`` for the frames ``cam`` has, skipping its dropped frames."""
        stop = self.frames if stop is None else min(int(stop), self.frames)
        for i in self.frame_indices(cam):
            if start <= i < stop:
                yield i, self.image(cam, i)

    def read_sync_csv(self) -> list[tuple[int, str, int, int]]:
        """Rows of ``sync.csv`` as ``(frame, cam, timestamp_ns, device_frame_id)``; empty if absent.

        Rows for frames >= :attr:`frames` (a recording cut short) are left out.
        """
        p = self.path / "sync.csv"
        if not os.path.lexists(p):
            return []
        return parse_sync_csv(p, frames=self.frames)

    def validate(self) -> TakeSummary:
        """Read every image, mask and clean plate and check it; return what was checked.

        Raises
        ------
        TakeError
            Listing every problem found (unreadable or mis-sized files, bad ``sync.csv``,
            init frames out of range, a ``[sync] dropped`` count that disagrees with the
            missing files).
        """
        problems: list[str] = []
        n_img = n_mask = 0
        for i in self.init_frames:
            if i >= self.frames:
                problems.append(f"{self.path / 'take.toml'}: init frame {i} >= frames {self.frames}")
        dropped = self.dropped()
        for c in self.cameras:
            for i in self.frame_indices(c):
                try:
                    self.image(c, i)
                    n_img += 1
                except TakeError as exc:
                    problems.append(str(exc))
            if (self.path / "masks" / c).is_dir():
                for f in sorted(os.listdir(self.path / "masks" / c)):
                    i = frame_index(f)
                    if i is None or i >= self.frames:
                        continue
                    try:
                        self.mask(c, i)
                        n_mask += 1
                    except TakeError as exc:
                        problems.append(str(exc))
            try:
                self.background(c)
            except TakeError as exc:
                problems.append(str(exc))
        if self.sync is not None and isinstance(self.sync.get("dropped"), dict):
            for c in self.cameras:
                claimed = self.sync["dropped"].get(c)
                if claimed is not None and int(claimed) != len(dropped[c]):
                    problems.append(f"{self.path / 'take.toml'}: [sync] dropped.{c} = {claimed} but "
                                    f"{len(dropped[c])} frame files of {c} are missing")
        try:
            self.read_sync_csv()
        except TakeError as exc:
            problems.append(str(exc))
        if problems:
            more = f" (and {len(problems) - 5} more)" if len(problems) > 5 else ""
            raise TakeError("; ".join(problems[:5]) + more)
        return TakeSummary(len(self.cameras), self.frames, n_img, sum(map(len, dropped.values())), n_mask)



def write_mask(take: Take, cam: str, frame: int, mask: Any) -> Path:
    """Write (or replace) the silhouette of ``cam`` at ``frame`` in an existing take.

    For adding masks to a take after the fact (background subtraction over a recorded
    take); :meth:`TakeWriter.write_mask` is the same for a take being written.

    Parameters
    ----------
    take : Take
    cam : str
    frame : int
        In ``0 .. take.frames - 1``.
    mask : (h, w) bool or uint8
        > 127 (uint8) or True is person; ``(h, w)`` must match the rig's camera size.

    Returns
    -------
    pathlib.Path
        ``masks/<cam>/<frame>.png``, written atomically (temporary file renamed).
    """
    if not isinstance(take, Take):
        raise TypeError(f"take must be a Take, got {type(take).__name__}")
    take._check_cam(cam)
    frame = take._check_frame(frame)
    w, h = take.rig[cam].size
    m = check_image_mask(mask, name="mask", shape=(h, w))
    d = take.path / "masks" / cam
    d.mkdir(parents=True, exist_ok=True)
    path = d / frame_file_name(frame, ".png")
    atomic_write(path, encode_mask(m))
    return path


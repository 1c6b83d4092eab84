"""Footage into a take: a folder per camera (or a video per camera) plus clean plates.

The import half of the paper's recording step (Sect. 4) for footage recorded
elsewhere: ``SOURCE_DIR`` holds, for every camera of the rig,

- ``<cam>/`` with one image per frame (PNG, JPEG, BMP or TIFF), matched across cameras
  by the number in the file name (``frame7.png`` is the frame numbered 7; the smallest
  number of any camera is the take's frame 0; a number a camera lacks is a gap, written
  as dropped and reported), or ``<cam>.mp4`` (also ``.avi``, ``.mov``, ``.mkv``,
  ``.webm``; the n-th decoded frame is frame n);
- ``background/<cam>.png`` (or ``.jpg``), a clean plate of the empty studio, or
  ``background/<cam>/`` with several images of it, or ``background/<cam>.mp4`` (any
  video extension) filming it, whose per-pixel median is the plate (of at most
  :data:`PLATE_FRAMES` frames spread over the video).

Without clean plates, ``background='take'`` estimates each camera's plate from the take
itself (:func:`ingest.background_model.background_from_frames`, the person moving) and
``background='segment'`` takes MediaPipe's person segmentation
(:mod:`ingest.segmentation`, keypoint extra). ``frames=(A, B)`` imports source frames
A..B-1 only (video frames before A are skipped without conversion, none after B is
decoded). The frame rate is the videos' own unless ``fps`` is given (a differing
``fps`` or videos disagreeing among themselves is warned of). Masks are cleaned to the
person afterwards (:mod:`ingest.mask_cleanup`: components consistent across cameras
through the rig, by default).

:func:`import_footage` writes a take (``ingest.take.TakeWriter``): images, clean plates,
optionally the rig's colour transforms applied (then the take's rig carries none, its
images being in the reference colour space already) and silhouettes by background
subtraction (:func:`ingest.background.subtract_background`; for lossy footage each frame's
fused with its neighbours', :mod:`ingest.mask_fusion`). Problems are named with the
file or folder: a rig camera without footage, or an unreadable plate, is an error; a
frame that cannot be read or has the wrong size is reported, written as dropped, and the
import carries on.

The import's parts, one module each: :mod:`ingest.footage` (each camera's images or video,
found and read), :mod:`ingest.plates` (clean plates, read or estimated),
:mod:`ingest.frame_ranges` (``frames`` and ``frame_offsets``); this module runs them and
writes the take.
"""

from __future__ import annotations

import os
from collections.abc import Callable, Iterator, Mapping
from dataclasses import replace
from pathlib import Path
from typing import Any, NamedTuple

import numpy as np

from toolkit.camera import Camera, Rig
from toolkit.rig_file import read_rig
from toolkit.checks import check_fps, check_progress
from toolkit.fileio import IMAGE_EXTENSIONS, PLATES_FOLDER, VIDEO_EXTENSIONS, VideoReader, align_footage, check_output_location

from .background import LOSSY_OPTIONS, subtract_background
from .mask_fusion import MaskStream
from .footage import Footage, FootageError, find_footage, footage_frames, footage_sizes
from .frame_ranges import check_frame_offsets, parse_frame_offsets, parse_frame_range, source_range
from .mask_cleanup import PERSON_MODES, clean_take_masks
from .plates import PLATE_FRAMES, camera_plate, plate_from_take, require_plates
from .take import TakeWriter

__all__ = ["ImportSummary", "FootageError", "find_footage", "import_footage", "IMAGE_EXTENSIONS", "VIDEO_EXTENSIONS",
           "BACKGROUND_MODES", "PLATE_FRAMES", "parse_frame_range", "parse_frame_offsets",
           "check_frame_offsets", "footage_sizes"]

#: Where silhouettes come from: clean plates, a plate estimated from the take, a person segmentation.
BACKGROUND_MODES = ("plate", "take", "segment")


class ImportSummary(NamedTuple):
    """What :func:`import_footage` did.

    Attributes
    ----------
    take : pathlib.Path
        The take folder written.
    frames : int
        Frame indices in the take.
    cameras : list of str
    dropped : dict of str to list of int
        Per camera, frames written as dropped (unreadable, mis-sized, or missing at the end).
    problems : list of str
        One line per frame that could not be imported, naming the file and the problem.
    masks : int
        Silhouettes written.
    warnings : list of str
        Doubtful but imported: frame rates that disagree, plates estimated where the
        person never moved away.
    fps : float
        The take's frame rate [1/s].
    """

    take: Path
    frames: int
    cameras: list[str]
    dropped: dict[str, list[int]]
    problems: list[str]
    masks: int
    warnings: list[str] = []
    fps: float = 25.0


def _container_rate(footage: Mapping[str, Footage], given: float | None, warnings: list[str]) -> float:
    """The take's frame rate: ``given``, else the videos' own (25 for image folders)."""
    rates = {}
    for c, f in footage.items():
        if f.kind == "video":
            try:
                r = VideoReader(f.path, reader="opencv", error=FootageError).fps
            except FootageError:
                r = 0.0
            if r > 0:
                rates[c] = r
    if rates:
        lo, hi = min(rates.values()), max(rates.values())
        if hi > lo * 1.001:
            warnings.append(f"the videos' frame rates differ: {', '.join(f'{c} {r:g}' for c, r in rates.items())} "
                            "(frames are matched by number, not by time)")
    if given is not None:
        rate = check_fps(given, name="fps")
        off = {c: r for c, r in rates.items() if abs(r - rate) > 0.001 * rate}
        if off:
            warnings.append(f"fps {rate:g} differs from the frame rate of the video(s) "
                            f"{', '.join(f'{c} ({r:g})' for c, r in off.items())}: the take says {rate:g}")
        return rate
    if rates:
        try:
            return check_fps(float(np.median(list(rates.values()))), name="their frame rate")
        except ValueError as exc:  # a container's 90000 (a broken header): not the camera's rate
            raise FootageError(f"{', '.join(str(footage[c].path) for c in rates)}: {exc}; give the take's frame "
                               "rate (--fps)") from None
    return 25.0


def _check_subtraction_options(options: Mapping[str, Any]) -> None:
    """Refuse bad background-subtraction options before anything is written: the
    subtraction itself checks them, run once on a tiny blank image pair (lossy
    footage's defaults included)."""
    blank = np.zeros((8, 8, 3), np.uint8)
    for opts in (dict(options), {**LOSSY_OPTIONS, **options}):
        try:
            subtract_background(blank, blank, **opts)
        except (TypeError, ValueError) as exc:
            raise FootageError(f"background options: {exc}; nothing written") from None


def _subtraction_options(f: Footage, options: Mapping[str, Any]) -> dict[str, Any]:
    """Background-subtraction options for one camera's footage: lossy footage (video,
    JPEG) blurs colour at the person's border, so it gets :data:`LOSSY_OPTIONS` first."""
    lossy = f.kind == "video" or any(p.suffix.lower() in (".jpg", ".jpeg") for p in f.files[:1])
    return {**LOSSY_OPTIONS, **options} if lossy else dict(options)


def _write_camera(w: TakeWriter, cam: Camera, src: Iterator[tuple[np.ndarray | None, str]], *,
                  color: Callable[[Camera, np.ndarray], np.ndarray], plate: np.ndarray | None, segmenter: Any,
                  options: Mapping[str, Any], fuse: bool, problems: list[str],
                  say: Callable[[str], None]) -> tuple[int, int]:
    """Write one camera's frames (and, with a ``plate`` or a ``segmenter``, its masks)
    into the take; a frame that cannot be read or has the wrong size is marked dropped.
    Returns ``(frames seen, masks written)``."""
    n_here = n_masks = 0
    if segmenter is not None:
        segmenter.reset()
    # lossy footage's masks are fused with the neighbouring frames' (ingest.mask_fusion): a
    # frame's mask is written once the next frame has been read
    stream = MaskStream(plate, options, fuse=fuse) if segmenter is None and plate is not None else None
    for i, (img, where) in enumerate(src):
        n_here = i + 1
        if img is not None and tuple(img.shape[1::-1]) != tuple(cam.size):
            problems.append(f"{where}: size {img.shape[1]}x{img.shape[0]} differs from the rig's size "
                            f"{cam.width}x{cam.height} of camera {cam.name!r}")
            img = None
        if img is None:
            say(f"{problems[-1]}: frame {i} of camera {cam.name!r} written as dropped")
            w.mark_dropped(cam.name, i)
            continue
        w.write_image(cam.name, i, color(cam, img))
        # masks on the camera's own colours: a colour transform can clip, and
        # subtraction compares a camera only with its own plate
        if segmenter is not None:
            w.write_mask(cam.name, i, segmenter.mask(img))
            n_masks += 1
        elif stream is not None:
            for j, m in stream.push(i, img):
                w.write_mask(cam.name, j, m)
                n_masks += 1
    if stream is not None:
        for j, m in stream.finish():
            w.write_mask(cam.name, j, m)
            n_masks += 1
    return n_here, n_masks


def import_footage(
    source_dir: str | os.PathLike,
    rig: Rig | str | os.PathLike,
    out: str | os.PathLike,
    *,
    apply_color: bool = False,
    masks: bool = True,
    fps: float | None = None,
    frames: Any = None,
    frame_offsets: Mapping[str, int] | None = None,
    init_frames: Any = (),
    overwrite: bool = False,
    background: str = "plate",
    person: str = "auto",
    background_options: Mapping[str, Any] | None = None,
    fuse_masks: bool = True,
    progress: bool | Callable[[str], None] = False,
) -> ImportSummary:
    """Import multi-view footage into a take.

    Parameters
    ----------
    source_dir : path
        ``<cam>/`` image folders or ``<cam>.mp4`` videos per rig camera, and
        ``background/<cam>.png``, ``background/<cam>/`` or ``background/<cam>.mp4``
        clean plates.
    rig : Rig or path of a ``rig.toml``
        The cameras; the take gets their names, sizes and geometry.
    out : path
        The take folder to write.
    apply_color : bool
        Map every image and plate through the camera's ``color_transform`` (the
        reference colour space of a colour-calibrated rig, Sect. 4); the take's rig then
        has no colour transforms. An error if the rig has none.
    masks : bool
        Extract silhouettes (see ``background``).
    fps : float, optional
        Frame rate of the footage [1/s] (written to ``take.toml``). Default: the videos'
        own rate (their median), 25 for image folders. A given rate that differs from
        the videos' is used, with a warning.
    frames : 'A:B' or (A, B), optional
        Import only source frames ``A <= n < B`` (B None: to the end); they become the
        take's frames 0..B-A-1 (``take.toml`` records ``source_frames = [A, B]``).
        ``init_frames`` count in the take's numbering.
    frame_offsets : mapping of str to int, optional
        Per camera, by how many frames its footage is late: its source frame ``n + d``
        shows the instant the other cameras show at ``n`` (negative: early; cameras not
        named: 0). Unsynchronized cameras need it; ``studiocap keypoints`` estimates it
        from the person's motion (:func:`toolkit.fit.triangulate.estimate_frame_offsets`).
        Camera ``c`` contributes source frames ``A + d_c`` onward; ``A`` is raised to
        ``-min(d)`` where an early camera has no frame at ``A + d_c`` (said in the
        progress), and ``take.toml`` records ``frame_offsets``.
    init_frames : sequence of int
        Frames that show the initialization pose.
    overwrite : bool
        Replace an existing take at ``out``.
    background : {'plate', 'take', 'segment'}
        Where silhouettes come from: background subtraction against every camera's
        clean plate ('plate', default: an error if one is missing); against the plate
        where given, else a plate estimated from the take's frames ('take'); MediaPipe's
        person segmentation ('segment', keypoint extra).
    person : {'auto', 'hull', 'largest', 'keypoints', 'none'}
        How masks are cleaned to the person (:func:`ingest.mask_cleanup.clean_take_masks`);
        'auto' is 'hull' (components consistent across cameras) with 2 or more
        cameras, else 'largest'. 'keypoints' detects MediaPipe keypoints in every image.
    background_options : mapping, optional
        Keyword options of :func:`ingest.background.subtract_background`; for video
        and JPEG footage they default to :data:`ingest.background.LOSSY_OPTIONS`.
    fuse_masks : bool, default True
        Where the outline is refined (lossy footage), average each frame's silhouette
        evidence with its neighbouring frames', moved onto it by the optical flow
        (:mod:`ingest.mask_fusion`); False gives each frame's own.
    progress : bool or callable
        True prints progress lines to stderr; a callable receives them.

    Returns
    -------
    ImportSummary

    Raises
    ------
    FootageError
        Naming the folder or file: missing footage for a camera, missing or unreadable
        plates (with ``masks`` and ``background='plate'``), ``apply_color`` without
        colour transforms in the rig, a range with no frame in it.
    """
    rig_obj = rig if isinstance(rig, Rig) else read_rig(rig)
    if fps is not None:
        check_fps(fps, name="fps")
    if background not in BACKGROUND_MODES:
        raise ValueError(f"background must be one of {BACKGROUND_MODES}, got {background!r}")
    if person != "auto" and person not in PERSON_MODES:
        raise ValueError(f"person must be 'auto' or one of {PERSON_MODES}, got {person!r}")
    say = check_progress(progress)
    # with overwrite the take folder is swapped in whole: it must not hold the footage it reads
    check_output_location(out, {"footage folder": source_dir}, replaces=True, error=FootageError)
    start, stop, offsets, lead = source_range(frames, frame_offsets, rig_obj.names, say)
    root = Path(os.fspath(source_dir))
    footage = find_footage(root, rig_obj)
    warnings: list[str] = []
    rate = _container_rate(footage, fps, warnings)
    for line in warnings:
        say(f"warning: {line}")
    known = set(rig_obj.names) | {PLATES_FOLDER}
    extra = sorted(p.name for p in root.iterdir() if p.is_dir() and p.name not in known)
    if extra:
        say(f"ignoring folders that are not cameras of the rig: {extra}")
    if apply_color:
        lacking = [c.name for c in rig_obj if c.color_transform is None]
        if lacking:
            raise FootageError(f"apply_color: the rig has no color_transform for camera(s) {lacking}; "
                               "calibrate the rig's colours first or import without --apply-color")
    plates: dict[str, np.ndarray | None] = {c.name: camera_plate(root, c) for c in rig_obj}
    if masks and background == "plate":
        require_plates(root, plates)
    aligned = align_footage({c: f.numbers for c, f in footage.items() if f.kind == "images"}, error=FootageError,
                            where=root)
    announced = max(len(aligned.frames[c]) if f.kind == "images" else f.n_frames for c, f in footage.items())
    if announced and start >= announced:
        raise FootageError(f"{root}: frames {start}:{'' if stop is None else stop} start after the footage's "
                           f"{announced} frames")
    opts = dict(background_options or {})
    if masks and background != "segment":
        _check_subtraction_options(opts)
    if announced:
        n_take = (announced if stop is None else min(stop, announced)) - start
        late = [int(i) for i in init_frames if isinstance(i, (int, np.integer)) and not isinstance(i, bool) and i >= n_take]
        if late:
            raise FootageError(f"init_frames {late}: the take will have {n_take} frames (0:{n_take}); nothing written")
    segmenter = None
    if masks and background == "segment":
        from .segmentation import PersonSegmenter

        segmenter = PersonSegmenter()
    if masks and background == "take":
        for c in rig_obj:
            if plates[c.name] is None:
                d = offsets.get(c.name, 0)
                plates[c.name] = plate_from_take(c, footage[c.name], aligned.frames.get(c.name), start + d,
                                                  None if stop is None else stop + d, say, warnings)

    def color(cam: Camera, img: np.ndarray) -> np.ndarray:
        return cam.apply_color_transform(img) if apply_color else img

    out_rig = Rig(tuple(replace(c, color_transform=None) for c in rig_obj), error_px=rig_obj.error_px,
                  metadata=dict(rig_obj.metadata)) if apply_color else rig_obj
    plates_ref = {c.name: (None if plates[c.name] is None else color(c, plates[c.name])) for c in rig_obj}
    problems: list[str] = []
    n_masks = 0
    got: dict[str, int] = {}
    span = f" (source frames {start}:{'' if stop is None else stop} of {announced})" if frames is not None else ""
    count = f"{n_take} frames" if announced else "the frames"
    say(f"importing {len(rig_obj)} cameras, {count}{span} from {root} into {out}")
    meta: dict[str, Any] = {}
    if frames is not None or lead:
        meta["source_frames"] = [start, -1 if stop is None else stop]
    if any(offsets.values()):
        meta["frame_offsets"] = {c: d for c, d in offsets.items() if d}
        say(f"frame offsets: {', '.join(f'{c} {d:+d}' for c, d in meta['frame_offsets'].items())} frames")
    try:
        with TakeWriter(out, out_rig, fps=rate, init_frames=init_frames, overwrite=overwrite, metadata=meta) as w:
            for c in rig_obj:
                if plates_ref[c.name] is not None:
                    w.write_background(c.name, plates_ref[c.name])
            for c in rig_obj:
                f = footage[c.name]
                d = offsets.get(c.name, 0)
                src = footage_frames(f, problems, aligned.frames.get(c.name), aligned.first, start + d,
                              None if stop is None else stop + d)
                got[c.name], n_cam = _write_camera(w, c, src, color=color, plate=plates[c.name] if masks else None,
                                                   segmenter=segmenter if masks else None,
                                                   options=_subtraction_options(f, opts), fuse=bool(fuse_masks),
                                                   problems=problems, say=say)
                n_masks += n_cam
                say(f"{c.name}: {got[c.name]} frames from {f.path}" + (f", {n_masks} masks so far" if masks else ""))
            # a video may hold more (or fewer) frames than its container announced: the take
            # spans the longest footage, shorter cameras get their missing frames as dropped
            n_frames = max(got.values())
            if n_frames == 0:
                raise FootageError(f"{root}: no frame of the footage lies in frames {start}:"
                                   f"{'' if stop is None else stop}")
            for c in rig_obj:
                d = offsets.get(c.name, 0)
                why = (f"its footage has {got[c.name]} frames" if not d else
                       f"with its frame offset {d:+d} its footage gives {got[c.name]} frames")
                for i in range(got[c.name], n_frames):
                    problems.append(f"{footage[c.name].path}: camera {c.name!r} has no frame {i} ({why})")
                    w.mark_dropped(c.name, i)
            w.close(frames=n_frames)
            dropped = w.dropped()
            warnings.extend(w.content_warnings())  # black or saturated images, empty or full masks
    finally:
        if segmenter is not None:
            segmenter.close()
    if masks and n_masks:
        mode = person if person != "auto" else ("hull" if len(rig_obj) >= 2 else "largest")
        kp = None
        if mode == "keypoints":
            kp = _keypoint_source(out, say)
        clean_take_masks(out, mode=mode, keypoints=kp, progress=say)
    say(f"done: {n_frames} frames, {sum(map(len, dropped.values()))} dropped, {n_masks} masks")
    return ImportSummary(take=Path(os.fspath(out)), frames=n_frames, cameras=rig_obj.names, dropped=dropped,
                         problems=problems, masks=n_masks, warnings=warnings, fps=rate)


def _keypoint_source(take: Any, say: Callable[[str], None]) -> Any:
    """MediaPipe keypoints of every image of ``take``, detected on demand."""
    from .keypoints import DetectingSource, MediaPipePose
    from .take import Take

    say("detecting body keypoints (MediaPipe) to clean the masks")
    return DetectingSource(Take.open(take), MediaPipePose())

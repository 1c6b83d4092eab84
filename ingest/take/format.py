"""The take folder format of ``docs/FORMATS.md``: names, tags, errors and small codecs.

What the reader (:mod:`ingest.take.reader`) and the writer (:mod:`ingest.take.writer`)
share: the format tag, the file naming of frames (``%06d`` + extension), the
``sync.csv`` columns (read and written with the :mod:`csv` module, so a camera name
can never break a row), the mask encoding, the rule for what a take may reference
(its ``rig`` is a relative path inside the take) and the take's errors.
"""

from __future__ import annotations

import csv
import io
import os
from collections.abc import Iterable, Mapping
from pathlib import Path, PurePosixPath
from typing import Any, NamedTuple

import numpy as np

from toolkit.checks import check_int
from toolkit.fileio import check_format_tag

__all__ = [
    "TAKE_FORMAT",
    "SYNC_CSV_HEADER",
    "TAKE_IMAGE_EXTENSIONS",
    "TakeError",
    "DroppedFrameError",
    "TakeSummary",
    "frame_file_name",
    "frame_index",
    "check_take_format",
    "check_rig_reference",
    "format_sync_rows",
    "parse_sync_csv",
    "encode_mask",
    "toml_value",
]

TAKE_FORMAT = "studiocap-take/1"
SYNC_CSV_HEADER = ("frame", "cam", "timestamp_ns", "device_frame_id")
#: The image files of a take (the format allows PNG and JPEG only).
TAKE_IMAGE_EXTENSIONS = (".png", ".jpg", ".jpeg")


class TakeError(ValueError):
    """A take that cannot be read or written: the message names the file and the problem."""


class DroppedFrameError(TakeError, LookupError):
    """The requested frame has no image file: the camera dropped it."""


class TakeSummary(NamedTuple):
    """What :meth:`Take.validate` checked.

    Attributes
    ----------
    cameras : int
        Number of cameras.
    frames : int
        Number of frame indices.
    images : int
        Image files read and checked.
    missing : int
        Frames without an image file, summed over cameras (the dropped frames).
    masks : int
        Mask files read and checked.
    """

    cameras: int
    frames: int
    images: int
    missing: int
    masks: int


def frame_file_name(frame: int, ext: str = ".png") -> str:
    """The file name of ``frame`` (``%06d`` + ``ext``), e.g. ``000042.png``."""
    frame = check_int(frame, name="frame", minimum=0)
    return f"{frame:06d}{ext}"


def frame_index(file_name: str) -> int | None:
    """The frame of a take's image file name (``000042.png`` -> 42), None for other names."""
    stem, ext = os.path.splitext(file_name)
    if ext.lower() in TAKE_IMAGE_EXTENSIONS and len(stem) == 6 and stem.isdigit():
        return int(stem)
    return None


def check_take_format(fmt: Any, path: str | os.PathLike) -> None:
    """Check the ``[take] format`` tag (TakeError naming ``path``)."""
    check_format_tag(fmt, TAKE_FORMAT, path=path, error=TakeError)


def check_rig_reference(value: Any, *, root: Path, toml_path: Path) -> Path:
    """The path of a take's rig file from ``[take] rig``: a relative path inside the take.

    An absolute path, a ``..`` part, an empty value or a non-string is refused
    (TakeError naming ``take.toml``): a take references nothing outside its folder.
    """
    if not isinstance(value, str) or not value.strip():
        raise TakeError(f"{toml_path}: [take] rig must be a file name inside the take, got {value!r}")
    pure = PurePosixPath(value.replace("\\", "/"))
    if pure.is_absolute() or os.path.isabs(value) or ".." in pure.parts or (pure.parts and ":" in pure.parts[0]):
        raise TakeError(f"{toml_path}: [take] rig = {value!r} points outside the take; it must be a relative path "
                        "inside the take folder (e.g. \"rig.toml\")")
    return root.joinpath(*pure.parts)


def format_sync_rows(rows: Iterable[tuple[int, str, int, int]], *, header: bool = False) -> str:
    """``sync.csv`` text of ``rows`` (``csv`` module quoting), with the header line if asked."""
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    if header:
        w.writerow(SYNC_CSV_HEADER)
    w.writerows(rows)
    return buf.getvalue()


def parse_sync_csv(path: Path, *, frames: int) -> list[tuple[int, str, int, int]]:
    """Rows of the ``sync.csv`` at ``path`` as ``(frame, cam, timestamp_ns, device_frame_id)``.

    Rows for frames >= ``frames`` (a recording cut short) are left out; a last line cut
    short by a crash is ignored. TakeError naming the file and line otherwise.
    """
    from toolkit.fileio import read_bytes

    try:
        text = read_bytes(path, error=TakeError).decode("utf-8")
    except UnicodeDecodeError:
        raise TakeError(f"{path}: not UTF-8 text") from None
    lines = text.splitlines(keepends=True)
    reader = csv.reader(lines)
    header = next(reader, None)
    if header is None:
        return []
    if tuple(header) != SYNC_CSV_HEADER:
        raise TakeError(f"{path}: header must be {','.join(SYNC_CSV_HEADER)}, got {','.join(header)[:80]!r}")
    rows = []
    n_lines = len(lines)
    for r in reader:
        n = reader.line_num
        if not r:
            continue
        try:
            if len(r) != 4:
                raise ValueError
            row = (int(r[0]), str(r[1]), int(r[2]), int(r[3]))
        except ValueError:
            if n > 2 and n == n_lines:  # a last line cut short by a crash
                break
            raise TakeError(f"{path}: line {n} is not frame,cam,timestamp_ns,device_frame_id: {r!r}") from None
        if row[0] < frames:
            rows.append(row)
    return rows


def encode_mask(m: np.ndarray) -> bytes:
    """A ``(h, w)`` bool mask as PNG bytes (0 background, 255 person)."""
    import cv2

    ok, buf = cv2.imencode(".png", m.astype(np.uint8) * 255, [cv2.IMWRITE_PNG_COMPRESSION, 3])
    if not ok:  # pragma: no cover - cv2 encodes any (h, w) uint8
        raise TakeError("cannot encode a mask")
    return buf.tobytes()


def toml_value(x: Any) -> Any:
    """``x`` with numpy scalars and arrays turned into plain Python values for TOML."""
    if isinstance(x, Mapping):
        return {str(k): toml_value(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [toml_value(v) for v in x]
    if isinstance(x, np.generic):
        return x.item()
    if isinstance(x, np.ndarray):
        return x.tolist()
    return x

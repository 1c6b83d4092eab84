"""Shared file input and output: atomic writes, safe reads, format tags, footage folders.

One home for what every reader and writer of studiocap's files needs (issue 12, "one
copy of each piece of logic"; issue 19, hardening):

- :func:`atomic_write`: a file written whole or not at all (a temporary file in the same
  folder renamed over the target), so a crash never leaves half a file.
- :func:`write_json` and :func:`write_toml`: the one strict JSON writer and TOML writer.
- :func:`read_bytes`, :func:`read_toml` and :func:`read_json`: inputs are read only when they are
  *regular files* (a named pipe, ``/dev/zero`` or a link to one is refused at once,
  never read), every failure an error naming the file.
- :func:`check_format_tag`: the ``format = "kind/major"`` tag of every file format
  of ``docs/FORMATS.md``.
- :data:`IMAGE_EXTENSIONS`, :data:`VIDEO_EXTENSIONS`: the one list of each.
- :func:`scan_footage`: a folder with ``<cam>/`` image folders or ``<cam>.mp4`` videos,
  cameras in natural order (``c2`` before ``c10``); image frames are matched by the
  number in their file name (``000007.png``, ``frame_7.jpg`` and ``7.png`` are frame
  7), never by their position in a listing, and gaps are reported
  (:func:`align_footage`).
- :func:`read_image` and :func:`iter_video_frames`: the one frame reader for image
  files (decoded from bytes: missing and undecodable files give different messages)
  and videos (PyAV where installed, else OpenCV).
- :func:`replace_folder`: write a new folder beside an old one, then swap them (an
  ``--overwrite`` that leaves no stale file and survives a crash with the old folder
  intact; links inside the old folder are removed, never followed).
- :class:`OutputLock`: one writer per output folder (a lock file ``.NAME.lock`` beside
  it, held with ``fcntl.flock``): a second command into the same folder refuses while the
  first runs; the lock of a process that died is free again (the kernel drops it).

Images in memory are RGB ``(h, w, 3)`` uint8 or grey ``(h, w)`` uint8; OpenCV's BGR
appears only at the cv2 call.

The modules, one job each: :mod:`.writing` (atomic writes, the JSON and TOML writers),
:mod:`.reading` (safe reads, format tags, PLY headers), :mod:`.footage` (footage folders and
their cameras and frames), :mod:`.frames` (image and video frames), :mod:`.outputs` (where an
output may go, whole-folder overwrite, the output lock). Import from ``toolkit.fileio``.
"""

from .footage import (IMAGE_EXTENSIONS, PLATES_FOLDER, VIDEO_EXTENSIONS, AlignedFootage, CameraFootage,
                      align_footage, camera_footage, frame_number, natural_key, scan_footage, scan_image_folder)
from .frames import VideoReader, iter_video_frames, png_params, read_image, read_video_frame
from .outputs import (OutputLock, OutputLocked, check_output_location, check_real_folders, explain_os_error,
                      file_in_the_way, replace_folder)
from .reading import check_format_tag, check_ply_header, read_bytes, read_json, read_toml
from .writing import atomic_write, json_safe, write_json, write_toml

__all__ = [
    "IMAGE_EXTENSIONS",
    "VIDEO_EXTENSIONS",
    "atomic_write",
    "json_safe",
    "write_json",
    "write_toml",
    "read_bytes",
    "read_toml",
    "read_json",
    "check_ply_header",
    "check_format_tag",
    "check_output_location",
    "check_real_folders",
    "file_in_the_way",
    "explain_os_error",
    "natural_key",
    "frame_number",
    "CameraFootage",
    "AlignedFootage",
    "scan_footage",
    "camera_footage",
    "scan_image_folder",
    "align_footage",
    "read_image",
    "VideoReader",
    "iter_video_frames",
    "png_params",
    "read_video_frame",
    "replace_folder",
    "OutputLock",
    "OutputLocked",
]


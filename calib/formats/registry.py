"""The rig formats by name, and which one a file is.

Every format has a reader ``(path) -> Rig`` and a writer ``(rig, path) -> Path``. A format
is guessed from the file (its name, then its content) when not given; a path that fits no
format, or two, is refused with a one-line error naming it.
A rig import, not a paper method (the paper assumes a calibrated rig, Sect. 4).
"""

from __future__ import annotations

import os
from collections.abc import Callable
from pathlib import Path
from typing import Any, NamedTuple

from toolkit.camera import Rig
from toolkit.checks import check_camera_name
from toolkit.fileio import read_toml

from . import anipose, biocv, caliscope, easymocap, opencap, opencv, qualisys, studiocap, vicon

__all__ = ["RigFormat", "FORMATS", "FORMAT_NAMES", "guess_format", "guess_output_format", "read_rig_any", "write_rig_any"]


class RigFormat(NamedTuple):
    """One rig file format: its name, reader, writer and a one-line description."""

    name: str
    read: Callable[[Path], Rig]
    write: Callable[[Rig, Path], Any]
    description: str


FORMATS: dict[str, RigFormat] = {
    f.name: f
    for f in (
        RigFormat("studiocap", studiocap.read_studiocap, studiocap.write_studiocap, "studiocap rig.toml"),
        RigFormat("anipose", anipose.read_anipose, anipose.write_anipose,
                  "anipose / aniposelib / Pose2Sim calibration.toml, FreeMoCap *_camera_calibration.toml (read)"),
        RigFormat("caliscope", caliscope.read_caliscope, caliscope.write_caliscope, "caliscope camera_array.toml"),
        RigFormat("easymocap", easymocap.read_easymocap, lambda rig, p: Path(easymocap.write_easymocap(rig, p)[0]).parent,
                  "EasyMocap folder with intri.yml and extri.yml"),
        RigFormat("opencv", opencv.read_opencv, opencv.write_opencv, "OpenCV FileStorage XML/YAML, one file per camera or a folder"),
        RigFormat("qualisys", qualisys.read_qualisys, qualisys.write_qualisys, "Qualisys .qca.txt (XML)"),
        RigFormat("vicon", vicon.read_vicon, vicon.write_vicon, "Vicon .xcp (XML)"),
        RigFormat("opencap", opencap.read_opencap, opencap.write_opencap, "OpenCap .pickle per camera, or a folder of them"),
        RigFormat("biocv", biocv.read_biocv, biocv.write_biocv, "bioCV / mc_dev .calib text per camera, or a folder of them"),
    )
}
FORMAT_NAMES: tuple[str, ...] = tuple(FORMATS)


def _check_name(fmt: str, *, name: str) -> str:
    if fmt not in FORMATS:
        raise ValueError(f"{name} must be one of {', '.join(FORMATS)}, got {fmt!r}")
    return fmt


def _toml_kind(path: Path) -> str:
    data = read_toml(path, missing="no such rig file")  # a regular file, UTF-8: a one-line error naming it
    if studiocap.looks_like_studiocap(data):
        return "studiocap"
    if isinstance(data.get("cameras"), dict):
        return "caliscope"
    cams = [v for k, v in data.items() if k.startswith("cam_") and isinstance(v, dict)]
    if cams and all("name" not in v and ("port" in v or "cam_id" in v) for v in cams):
        return "caliscope"  # older caliscope config.toml: [cam_<port>] tables
    if cams or anipose.looks_like_anipose(data):  # FreeMoCap names its tables by camera
        return "anipose"
    raise ValueError(f"{path}: a TOML file that is no rig format studiocap knows (no [cam_i] or [cameras.N] sections)")


def _rig_files(root: Path) -> list[Path]:
    found = [root / n for n in ("rig.toml", "calibration.toml", "camera_array.toml") if (root / n).is_file()]
    return found + sorted(p for p in root.iterdir() if p.is_file() and p.name.lower().endswith((".qca.txt", ".qca", ".xcp")))


def _resolve(path: Path) -> Path:
    """A folder that holds exactly one rig file (and is no EasyMocap folder) stands for that file."""
    if path.is_dir() and not ((path / "intri.yml").is_file() and (path / "extri.yml").is_file()):
        found = _rig_files(path)
        if len(found) == 1:
            return found[0]
        if found:
            raise ValueError(f"{path}: a folder with several rig files; give one ({', '.join(p.name for p in found)})")
    return path


def _guess_folder(root: Path) -> str:
    if (root / "intri.yml").is_file() and (root / "extri.yml").is_file():
        return "easymocap"
    if opencap.looks_like_opencap_folder(root):
        return "opencap"
    if biocv.looks_like_biocv_folder(root):
        return "biocv"
    if any(p.suffix.lower() in opencv.SUFFIXES for p in root.iterdir() if p.is_file()):
        return "opencv"
    raise ValueError(f"{root}: a folder with no rig files (intri.yml/extri.yml, OpenCV .xml/.yml, OpenCap .pickle or "
                     "bioCV .calib per camera, rig.toml, calibration.toml, camera_array.toml, .qca.txt or .xcp)")


def guess_format(path: str | os.PathLike) -> str:
    """The format of an existing rig file or folder, from its name and content.

    A folder is an EasyMocap folder (``intri.yml`` and ``extri.yml``), else stands for the
    one rig file it holds (``rig.toml``, ``calibration.toml``, ``camera_array.toml``,
    ``*.qca.txt``, ``*.xcp``), else is a folder of camera files (OpenCap ``.pickle``, bioCV
    ``.calib``, OpenCV ``.xml``/``.yml``).

    Raises
    ------
    ValueError
        The path does not exist or fits no format; the message names it.
    """
    p = _resolve(Path(path))
    if p.is_dir():
        return _guess_folder(p)
    if os.path.lexists(p) and not p.is_file():
        raise ValueError(f"{p}: not a regular file (a device, FIFO or broken link is not read as a rig)")
    if not p.is_file():
        raise ValueError(f"{p}: no such rig file or folder")
    low = p.name.lower()
    if qualisys.looks_like_qualisys(p):
        return "qualisys"
    if vicon.looks_like_vicon(p):
        return "vicon"
    if low.endswith(".toml"):
        return _toml_kind(p)
    if low in ("intri.yml", "extri.yml"):
        return "easymocap"
    if p.suffix.lower() == opencap.SUFFIX:
        return "opencap"
    if biocv.looks_like_biocv(p):
        return "biocv"
    if p.suffix.lower() in (".xml", ".yml", ".yaml", ".json"):
        return "opencv"
    if p.suffix.lower() in (".cal", ".mcal"):
        raise ValueError(f"{p}: OptiTrack Motive calibrations are not read; write the cameras as a Pose2Sim "
                         "calibration.toml, as Pose2Sim advises (docs/FORMATS.md, 'Rig formats')")
    raise ValueError(f"{p}: cannot tell the rig format from the file; give it (one of {', '.join(FORMATS)})")


def guess_output_format(path: str | os.PathLike) -> str:
    """The format to write ``path`` in, from its name alone (the file need not exist)."""
    p = Path(path)
    low = p.name.lower()
    if low.endswith((".qca.txt", ".qca")):
        return "qualisys"
    if p.suffix.lower() in (".xcp", opencap.SUFFIX, biocv.SUFFIX):
        return {".xcp": "vicon", opencap.SUFFIX: "opencap", biocv.SUFFIX: "biocv"}[p.suffix.lower()]
    if low == "camera_array.toml":
        return "caliscope"
    if low == "calibration.toml":
        return "anipose"
    if low.endswith(".toml"):
        return "studiocap"
    if low in ("intri.yml", "extri.yml"):
        return "easymocap"
    if p.suffix.lower() in (".xml", ".yml", ".yaml"):
        return "opencv"
    raise ValueError(f"{p}: cannot tell which rig format to write from the name; give it (one of {', '.join(FORMATS)})")


def read_rig_any(path: str | os.PathLike, fmt: str | None = None) -> Rig:
    """Read a rig in any known format (``fmt`` from :data:`FORMAT_NAMES`, guessed when ``None``).

    The Rig is in studiocap's conventions: OpenCV camera frames, ``X_cam = R X_world + t``,
    metres. Units and axes are converted where the format fixes them and are not checked
    here: see :func:`calib.formats.check_rig_axes`.

    Raises
    ------
    ValueError
        An unknown format name, an unreadable or broken file; one line naming the file.
    """
    p = _resolve(Path(path)) if fmt not in ("easymocap", "opencv", "opencap", "biocv") else Path(path)
    fmt = guess_format(p) if fmt is None else _check_name(fmt, name="fmt")
    try:
        rig = FORMATS[fmt].read(p)
    except (TypeError, ValueError) as exc:  # a reader's checks (Camera, Rig) need not know the file
        raise ValueError(str(exc) if str(exc).startswith(str(p)) else f"{p}: {exc}") from None
    return _plain_names(rig, p)


def _plain_names(rig: Rig, path: Path) -> Rig:
    """``rig`` if every camera name is a plain name (:func:`toolkit.checks.check_camera_name`):
    names become file and folder names (an OpenCV file per camera, ``images/<cam>/``), so a
    name such as ``../x`` from a foreign file must never reach a writer."""
    for c in rig:
        try:
            check_camera_name(c.name, name="camera name")
        except (TypeError, ValueError) as exc:
            raise ValueError(f"{path}: {exc}") from None
    return rig


def write_rig_any(rig: Rig, path: str | os.PathLike, fmt: str | None = None) -> Path:
    """Write ``rig`` in a format (guessed from the name of ``path`` when ``None``); returns the path written."""
    if not isinstance(rig, Rig):
        raise TypeError(f"rig must be a Rig, got {type(rig).__name__}")
    fmt = guess_output_format(path) if fmt is None else _check_name(fmt, name="fmt")
    _plain_names(rig, Path(path))
    return Path(FORMATS[fmt].write(rig, Path(path)))

"""Rig files of other tools in and out: one module per format, a registry that guesses the format.

- :mod:`calib.formats.studiocap` — ``rig.toml``;
- :mod:`calib.formats.anipose` — aniposelib / Pose2Sim ``calibration.toml`` (FreeMoCap's too, read);
- :mod:`calib.formats.caliscope`, :mod:`calib.formats.easymocap`, :mod:`calib.formats.opencv`;
- :mod:`calib.formats.qualisys` — Qualisys Track Manager ``.qca.txt``;
- :mod:`calib.formats.vicon` — Vicon ``.xcp``; :mod:`calib.formats.opencap` — OpenCap ``.pickle``
  (a restricted unpickler); :mod:`calib.formats.biocv` — bioCV / mc_dev ``.calib``;
- :mod:`calib.formats.common` — what several of them share (folders of camera files);
- :mod:`calib.formats.registry` — :func:`read_rig_any`, :func:`write_rig_any`, format guessing;
- :mod:`calib.formats.axes` — :func:`check_rig_axes`: millimetres, +Z down, +Z not up.

Every reader returns a :class:`toolkit.camera.Rig` in studiocap's conventions (OpenCV camera
frames, ``X_cam = R X_world + t``, metres). A rig import, not a paper method (the paper
assumes a calibrated rig, Sect. 4). Each module's docstring states its file's axes, units,
distortion model and what a conversion loses; ``docs/FORMATS.md`` ("Rig formats") sums up.
"""

from .axes import AxisProblem, camera_up_vectors, check_rig_axes
from .registry import FORMAT_NAMES, FORMATS, RigFormat, guess_format, guess_output_format, read_rig_any, write_rig_any

__all__ = [
    "read_rig_any",
    "write_rig_any",
    "guess_format",
    "guess_output_format",
    "check_rig_axes",
    "camera_up_vectors",
    "AxisProblem",
    "FORMATS",
    "FORMAT_NAMES",
    "RigFormat",
]

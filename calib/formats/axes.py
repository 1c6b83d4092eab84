"""Checks that a rig is in studiocap's world frame: metres, +Z up (``../shared/FORMATS.md``).

Foreign rigs come in millimetres (Qualisys, Vicon, many OpenCV stereo files), with +Y up
(OpenGL, Blender) or +Z down, or in the frame of one of their cameras (caliscope,
anipose before a floor is set). Nothing in a rig file says so reliably, so the geometry is
checked: where the cameras sit and which way their image "up" points in the world.
A rig import, not a paper method (the paper assumes a calibrated rig, Sect. 4).
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from toolkit.camera import Rig
from toolkit.checks import check_positive

__all__ = ["AxisProblem", "check_rig_axes", "camera_up_vectors"]


class AxisProblem(NamedTuple):
    """One doubt about a rig's world frame.

    ``kind`` is one of ``"millimetres"`` (distances too large for metres), ``"z_down"``
    (the world's +Z points down: the floor would be above the cameras; a reconstruction
    must refuse it) and ``"z_not_up"`` (+Z is neither clearly up nor down: often a rig
    left in one camera's frame). ``message`` is one line for the user.
    """

    kind: str
    message: str


def camera_up_vectors(rig: Rig) -> np.ndarray:
    """The image "up" direction (camera -y) of every camera in the world, ``(n, 3)`` unit."""
    if not isinstance(rig, Rig):
        raise TypeError(f"rig must be a Rig, got {type(rig).__name__}")
    return np.array([-np.asarray(c.R)[1] for c in rig])


def check_rig_axes(rig: Rig, *, max_distance_m: float = 100.0, min_up: float = 0.3) -> list[AxisProblem]:
    """The problems with ``rig``'s units and axes; an empty list when it looks right.

    Parameters
    ----------
    rig : Rig
    max_distance_m : float, keyword-only
        A camera centre further than this from the origin [m] means the distances are
        probably millimetres.
    min_up : float, keyword-only
        The mean camera up vector must have a z of at least this (cameras held upright
        in a +Z-up world give 0.7 .. 1); at most ``-min_up``, or every camera centre
        below z = 0, means +Z is down.

    Returns
    -------
    list of AxisProblem
        In the order millimetres, z_down, z_not_up.
    """
    check_positive(max_distance_m, name="max_distance_m")
    check_positive(min_up, name="min_up")
    up = camera_up_vectors(rig)
    centres = np.array([c.centre for c in rig])
    problems = []
    far = float(np.linalg.norm(centres, axis=1).max())
    if far > max_distance_m:
        problems.append(AxisProblem("millimetres", f"camera centres lie up to {far:.4g} from the origin: "
                                    "distances look like millimetres (a rig must be in metres)"))
    mean_up = up.mean(axis=0)
    u = ", ".join(f"{x:.2f}" for x in mean_up)
    if mean_up[2] <= -min_up:
        problems.append(AxisProblem("z_down", f"the cameras' mean up vector ({u}) points to -Z: "
                                    "+Z is down, the floor would be above the cameras"))
    elif np.all(centres[:, 2] < 0):
        problems.append(AxisProblem("z_down", f"every camera centre is below z = 0 (highest z = {centres[:, 2].max():.3g}): "
                                    "+Z is down or the floor is above the cameras"))
    elif mean_up[2] < min_up:
        problems.append(AxisProblem("z_not_up", f"the cameras' mean up vector ({u}) is far from +Z: "
                                    "the world's +Z is not up (a rig in one camera's frame has +Y down)"))
    return problems

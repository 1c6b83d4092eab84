"""Compare a calibrated rig with a reference (true) rig: the figures of issue 6.

The calibrated world frame need not equal the reference's (see :mod:`calib.world`), so
the calibrated rig is first mapped onto the reference by the similarity transform
(``cv2.estimateAffine3D`` with ``force_rotation``, Umeyama's method) that best aligns
the camera centres; errors are measured after that alignment.
"""

from __future__ import annotations

from typing import NamedTuple

import cv2
import numpy as np

from toolkit.camera import Rig

__all__ = ["RigErrors", "compare_rigs"]


class RigErrors(NamedTuple):
    """Per-camera errors of a calibrated rig against a reference, after alignment.

    Attributes
    ----------
    focal_rel : (n,) float64
        ``|fx - fx_ref| / fx_ref`` (the larger of fx and fy).
    centre_m : (n,) float64
        Camera centre error [m].
    rotation_deg : (n,) float64
        Angle of ``R_ref.T @ R`` [deg].
    scale : float
        Scale of the aligning similarity (1 = metric scale right).
    up_deg : float
        Angle between the calibrated and the reference +Z before alignment [deg].
    """

    focal_rel: np.ndarray
    centre_m: np.ndarray
    rotation_deg: np.ndarray
    scale: float
    up_deg: float

    def summary(self) -> str:
        """One line with the worst camera's errors (focal [%], centre [mm], rotation [deg])."""
        return (f"focal {100 * self.focal_rel.max():.3f} %, centre {1000 * self.centre_m.max():.2f} mm, "
                f"rotation {self.rotation_deg.max():.3f} deg (worst camera)")


def compare_rigs(rig: Rig, reference: Rig) -> RigErrors:
    """Errors of ``rig`` against ``reference`` (same camera names, any order)."""
    if not isinstance(rig, Rig) or not isinstance(reference, Rig):
        raise TypeError("rig and reference must be Rig objects")
    missing = sorted(set(reference.names) - set(rig.names))
    if missing:
        raise ValueError(f"rig lacks cameras of the reference: {missing}")
    cams = [rig[nm] for nm in reference.names]
    C = np.array([c.centre for c in cams])
    Cr = np.array([c.centre for c in reference])
    if len(C) >= 3:
        # Returns [R | t] and the scale s separately: X_ref = s R X + t.
        M, scale = cv2.estimateAffine3D(C, Cr, force_rotation=True)
        Ra, tt, s = M[:, :3], M[:, 3], float(scale)
    else:
        Ra, s, tt = np.eye(3), 1.0, Cr.mean(0) - C.mean(0)
    focal = np.array([max(abs(c.K[0, 0] - r.K[0, 0]) / r.K[0, 0], abs(c.K[1, 1] - r.K[1, 1]) / r.K[1, 1]) for c, r in zip(cams, reference)])
    centre = np.linalg.norm(C @ (s * Ra).T + tt - Cr, axis=1)
    rot = []
    for c, r in zip(cams, reference):
        Rc = c.R @ Ra.T  # the aligned camera: X_cam = R (Ra^T (X - tt) / s) + t
        cosang = (np.trace(r.R.T @ Rc) - 1) / 2
        rot.append(np.degrees(np.arccos(np.clip(cosang, -1, 1))))
    up = np.degrees(np.arccos(np.clip(Ra[2, 2], -1, 1)))
    return RigErrors(focal_rel=focal, centre_m=centre, rotation_deg=np.array(rot), scale=s, up_deg=float(up))

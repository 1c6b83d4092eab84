"""Pose priors added to the silhouette energy (Sect. 6): the limb-twist prior.

A silhouette hardly shows a limb's twist about its own long axis, so EF alone lets
the upper arms' and legs' twists drift while their neighbours compensate (on the
simulated walk, a root heading 0.2 rad off with the hips twisted 0.2 rad back).
:func:`twist_penalty` holds those twists near neutral, as the pose priors of body
trackers do; the pose fit (:mod:`.pose`) adds it to EF in every block that moves a
twist (``twist_weight``), and reports EF itself. Its measured effect is in
``docs/EXPERIMENTS.md``.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from ..body.skeleton import PARAM_NAMES
from .energy import SilhouetteEnergy

__all__ = ["TWIST_INDICES", "TWIST_PARAMS", "twist_penalty"]

#: The limbs' twists about their own long axes (upper arm, leg). A silhouette barely
#: shows them: a round limb looks the same however it is turned, so the fit drifts
#: along them and the neighbours compensate (a tracked heading off while the hips
#: twist the other way to make up for it). ``twist_weight`` of
#: :func:`toolkit.fit.pose.fit_pose` holds them near neutral.
TWIST_PARAMS: tuple[str, ...] = ("shoulder_l_rz", "shoulder_r_rz", "hip_l_rz", "hip_r_rz")

#: Their indices in :data:`toolkit.body.skeleton.PARAM_NAMES`.
TWIST_INDICES = np.asarray([PARAM_NAMES.index(n) for n in TWIST_PARAMS], dtype=np.int64)


def twist_penalty(pose: Any, energy: SilhouetteEnergy, *, level: int = 0, weight: float = 0.0) -> float:
    """The twist prior of a pose at ``level`` [px]: ``weight * outline_px * sum(twist**2)``.

    Parameters
    ----------
    pose : (35,) float
        Pose [m], [rad]; only the :data:`TWIST_PARAMS` count.
    energy : SilhouetteEnergy
        Gives the outline length at ``level`` (:meth:`SilhouetteEnergy.outline_px`).
    level : int
    weight : float
        [1 / rad**2]: a twist of 1 rad costs as much as ``weight`` pixels of error
        along every outline; 0 disables the prior.

    Returns
    -------
    float
        [px], comparable with EF at ``level``.
    """
    if weight == 0.0:
        return 0.0
    p = np.asarray(pose, dtype=float)
    return float(weight) * energy.outline_px(level) * float(np.sum(p[TWIST_INDICES] ** 2))

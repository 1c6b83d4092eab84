"""What every simulated actor gives the session: posed surfaces and truth joints per frame."""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

__all__ = ["ActorFrame"]


class ActorFrame(NamedTuple):
    """One posed frame of an actor.

    Attributes
    ----------
    V : (n, 3) float64
        Surface with the dynamic detail [m].
    V_nodetail : (n, 3) float64
        The same vertices without it [m].
    joints : (17, 3) float64
        True joint positions in :data:`toolkit.body.skeleton.JOINT_NAMES` order [m].
    """

    V: np.ndarray
    V_nodetail: np.ndarray
    joints: np.ndarray

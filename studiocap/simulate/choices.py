"""The simulated studio's named motions, on their own so that the command line can list
them without loading the body model (:mod:`.motion` makes them)."""

from __future__ import annotations

__all__ = ["MOTIONS"]

#: What :func:`studiocap.simulate.motion.actor_motion` can make after the initialization pose.
MOTIONS = ("both", "walk", "taichi", "squat", "still")

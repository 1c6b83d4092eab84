"""Actors of the simulated studio, one module per kind (issue 13).

- ``template`` (:mod:`.template`): the body model's own template, reshaped by seed: the
  identity test, a fit can represent it exactly;
- ``base-mesh`` (:mod:`.base_mesh`): an independent body, a third party's rigged and
  skinned CC0 mesh with its own topology, skeleton and weights, proportions varied by
  seed.

Every actor has ``name``, ``F`` (faces), ``n_vertices``, ``rest_points`` and ``albedo``
(the texture for :class:`toolkit.scene.StudioRenderer`), ``rest_pose()`` (the body model
pose of its initialization pose), ``leg_lengths_m``, ``frame(pose, time_s=, detail=)``
(an :class:`.common.ActorFrame`), ``write_mesh(path, V)``, ``write_truth(truth_dir)``
and ``description()``. Both are driven by the body model's 35 pose parameters
(:mod:`studiocap.simulate.motion`).
"""

from __future__ import annotations

from typing import Any

import numpy as np

from toolkit.checks import check_choice

from .common import ActorFrame

__all__ = ["ACTORS", "ActorFrame", "make_actor"]

#: The actors ``studiocap simulate --actor`` knows.
ACTORS = ("template", "base-mesh")


def make_actor(name: str, *, resolution: int = 32, rng: np.random.Generator | int | None = 0) -> Any:
    """Build the actor ``name`` (one of :data:`ACTORS`).

    Parameters
    ----------
    name : {'template', 'base-mesh'}
    resolution : int
        Template resolution of the ``template`` actor.
    rng : Generator, int or None
        Draws the actor's shape (template) or proportions (base-mesh).

    Raises
    ------
    ValueError
        Unknown name.
    OSError
        ``base-mesh`` without its mesh file (one line naming it).
    """
    check_choice(name, ACTORS, name="actor")
    if name == "template":
        from .template import TemplateActor

        return TemplateActor(resolution, rng=rng)
    from .base_mesh import BaseMeshActor

    return BaseMeshActor(rng=rng)

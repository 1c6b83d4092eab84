"""The template actor (``template``): the body model's own template, reshaped by seed.

The identity test of the pipeline (Sect. 5-7): the actor is the body model
(:class:`toolkit.body.model.BodyModel`) with the true shape of
:func:`studiocap.simulate.actor.true_shape` (bone scales, FFD values), the dynamic detail
of :func:`studiocap.simulate.actor.dynamic_detail` and the clothing of
:func:`studiocap.simulate.actor.actor_albedo`, posed by the model itself, so a fit can
represent the truth exactly. Its truth joints are the model's joints (each at the
anatomical joint centre of the model's skeleton) and its shape is written to
``truth/body.json``.
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any

import numpy as np

from toolkit.body.model import BodyModel, BodyShape, write_body_json
from toolkit.body.skeleton import check_pose
from toolkit.mesh import write_mesh

from ..actor import actor_albedo, dynamic_detail, true_shape
from .common import ActorFrame

__all__ = ["TemplateActor"]


class TemplateActor:
    """The ``template`` actor (module docstring).

    Parameters
    ----------
    resolution : int
        Body template resolution (``BodyModel(resolution)``).
    rng : Generator, int or None
        Draws the true shape.
    """

    name = "template"

    def __init__(self, resolution: int = 32, *, rng: np.random.Generator | int | None = 0) -> None:
        self.model = BodyModel(resolution)
        self.shape = true_shape(self.model, rng=rng)
        self.F = self.model.faces
        self.albedo = actor_albedo(self.model)

    @property
    def n_vertices(self) -> int:
        return self.model.n_vertices

    @property
    def rest_points(self) -> np.ndarray:
        """Per-vertex attribute for the albedo (template rest positions [m])."""
        return self.model.rest_vertices

    @property
    def leg_lengths_m(self) -> None:
        """None: the motions' default leg proportions are the model's."""
        return None

    def rest_pose(self) -> np.ndarray:
        """The initialization pose (35,), feet on the floor at the origin."""
        return self.model.rest_pose(self.shape)

    def frame(self, pose: Any, *, time_s: float = 0.0, detail: bool = True) -> ActorFrame:
        """Pose the actor: the surface with and without detail and the 17 model joints."""
        p = check_pose(pose)
        m, s = self.model, self.shape
        disp = dynamic_detail(m, p, time_s=time_s) if detail else np.zeros(m.n_vertices)
        posed = m.evaluate(BodyShape(s.bone_scales, s.ffd, disp), p)
        plain = m.evaluate(s, p)
        return ActorFrame(V=posed.V, V_nodetail=plain.V, joints=posed.joints)

    def write_mesh(self, path: str | os.PathLike, V: np.ndarray) -> None:
        """Write one frame's surface as binary PLY with the per-vertex ``segment`` label."""
        write_mesh(path, V, self.F, labels=self.model.vertex_segment, label_name="segment")

    def write_truth(self, truth_dir: Path) -> None:
        """``truth/body.json``: the actor's true shape parameters."""
        write_body_json(Path(truth_dir) / "body.json", self.model, self.shape)

    def description(self) -> dict:
        return {"actor": self.name, "vertices": self.n_vertices, "faces": int(len(self.F))}

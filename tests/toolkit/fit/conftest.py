"""A small synthetic studio for the fitting tests: 8 cameras at 128 x 128, a coarse body."""

import numpy as np
import pytest

from studiocap.simulate.rig import studio_rig
from toolkit.body.model import BodyModel, BodyShape
from toolkit.body.skeleton import PARAM_NAMES, Skeleton
from toolkit.fit.energy import SilhouetteEnergy
from toolkit.render import rasterize_silhouette


class Scene:
    def __init__(self, size=128, resolution=12):
        self.cameras = list(studio_rig(size=(size, size)))
        self.model = BodyModel(resolution=resolution)
        self.shape = BodyShape.identity(self.model)

    def pose(self, x=0.2, y=-0.1, yaw=0.5):
        p = self.model.rest_pose(self.shape)
        p[0:2] = x, y
        p[5] = yaw
        return p

    def masks(self, pose, shape=None):
        V = self.model.evaluate(self.shape if shape is None else shape, pose).V
        return [rasterize_silhouette(V, self.model.faces, c) for c in self.cameras]

    def energy(self, pose, shape=None, levels=3):
        return SilhouetteEnergy(self.masks(pose, shape), self.cameras, levels=levels)

    def joints(self, pose, shape=None):
        return self.model.evaluate(self.shape if shape is None else shape, pose).joints


@pytest.fixture(scope="session")
def scene():
    return Scene()


@pytest.fixture(scope="module")
def skeleton():
    return Skeleton.default()


P = {n: i for i, n in enumerate(PARAM_NAMES)}


def _sample_pose(heading=0.0, seated=False):
    p = np.zeros(len(PARAM_NAMES))
    p[0:3] = 0.4, -0.3, 0.95
    p[P["root_rz"]] = heading
    p[P["shoulder_r_rx"]], p[P["elbow_r_rx"]], p[P["shoulder_l_ry"]] = 0.8, 1.1, -0.4
    if seated:
        p[2] = 0.55
        for s in "lr":
            p[P[f"hip_{s}_rx"]], p[P[f"knee_{s}_rx"]] = 1.45, -1.5
    return p


@pytest.fixture(scope="session")
def sample_pose():
    """``sample_pose(heading=0.0, seated=False)``: a (35,) pose off-centre, turned by
    ``heading``, the arms moved; ``seated``: hips and knees bent (the keypoint tests)."""
    return _sample_pose

"""A small synthetic studio for the fitting tests: 8 cameras at 128 x 128, a coarse body."""

import pytest

from studiocap.simulate.rig import studio_rig
from toolkit.body.model import BodyModel, BodyShape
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

"""Tests of toolkit.fit.surface_offsets: the static displacement layer from the outlines."""

import numpy as np
import pytest

from toolkit.body.skeleton import SEGMENT_NAMES
from toolkit.fit.shape_block import replace_shape
from toolkit.fit.surface_offsets import fit_surface_offsets


def test_a_fatter_thorax_is_found(scene):
    seg = scene.model.vertex_segment
    thorax = seg == SEGMENT_NAMES.index("thorax")
    d = np.where(thorax, 0.02, 0.0)
    true = replace_shape(scene.shape, displacements=d)
    poses = [scene.pose(), scene.pose(x=-0.1, yaw=-0.7)]
    E = [scene.energy(p, true) for p in poses]
    r = fit_surface_offsets(scene.model, scene.shape, poses, E, level=0, rounds=2)
    assert r.xor_px[-1] < r.xor_px[0] / 2
    got = r.shape.displacements
    assert got[thorax].mean() > 0.01
    assert np.abs(got[~thorax]).mean() < 0.004
    assert r.measured.shape == (scene.model.n_vertices,)


def test_the_true_shape_stays(scene):
    p = scene.pose()
    E = [scene.energy(p)]
    r = fit_surface_offsets(scene.model, scene.shape, [p], E, level=0, rounds=1)
    assert r.xor_px[-1] <= r.xor_px[0]
    if r.shape.displacements is not None:
        assert np.abs(r.shape.displacements).max() < 0.01


def test_bad_arguments(scene):
    p = scene.pose()
    with pytest.raises(ValueError, match="equal length"):
        fit_surface_offsets(scene.model, scene.shape, [p, p], [scene.energy(p)])
    with pytest.raises(ValueError, match="rounds"):
        fit_surface_offsets(scene.model, scene.shape, [p], [scene.energy(p)], rounds=0)

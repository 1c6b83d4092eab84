"""Tests of toolkit.consistency (Sect. 7.1, Eqs. 1-2)."""

import numpy as np
import pytest

from toolkit.camera import Camera, look_at
from toolkit.consistency import Consistency, color_consistency, consistency_from_samples, inconsistent_vertices, sample_vertex_colors
from toolkit.mesh import icosphere, per_vertex_normals
from toolkit.scene import Light, StudioRenderer


def axis_camera(name="c", size=(4, 4)):
    # u = 10 x / z, v = 10 y / z: a vertex (0.15, 0.1, 1) projects to (1.5, 1.0)
    return Camera(name=name, size=size, K=np.array([[10.0, 0, 0], [0, 10.0, 0], [0, 0, 1]]))


def ramp_image(h=4, w=4):
    u, v = np.meshgrid(np.arange(w, dtype=float), np.arange(h, dtype=float))
    return np.stack([10 * u, 10 * v, 100 + 0 * u], axis=2)


def test_bilinear_sample_by_hand():
    V = np.array([[0.15, 0.1, 1.0], [0.0, 0.0, 1.0], [0.25, 0.35, 1.0]])
    s = sample_vertex_colors(V, [ramp_image()], [axis_camera()], np.ones((1, 3), bool))
    # the last vertex projects to v = 3.5, half a pixel past the last row: clamped to it
    np.testing.assert_allclose(s[0], [[15.0, 10.0, 100.0], [0.0, 0.0, 100.0], [25.0, 30.0, 100.0]], atol=1e-12)


def test_not_visible_behind_or_outside_is_nan():
    V = np.array([[0.15, 0.1, 1.0], [0.1, 0.1, -1.0], [0.5, 0.1, 1.0], [0.1, 0.1, 1.0]])
    vis = np.array([[True, True, True, False]])
    s = sample_vertex_colors(V, [ramp_image()], [axis_camera()], vis)
    assert np.all(np.isfinite(s[0, 0]))
    assert np.all(np.isnan(s[0, 1:]))  # behind, outside (u = 5 > 3.5), not visible


def test_energy_of_two_constant_views_by_hand():
    cams = [axis_camera("a"), axis_camera("b")]
    imgs = [np.full((4, 4, 3), [10.0, 20.0, 30.0]), np.full((4, 4, 3), [14.0, 20.0, 24.0])]
    V = np.array([[0.1, 0.1, 1.0]])
    c = color_consistency(V, imgs, cams, np.ones((2, 1), bool))
    assert isinstance(c, Consistency)
    np.testing.assert_allclose(c.mean, [[12.0, 20.0, 27.0]])
    # deviations (+-2, 0, +-3): squared, summed over RGB, averaged over the 2 views = 4 + 9
    np.testing.assert_allclose(c.energy, [13.0])
    np.testing.assert_array_equal(c.n_visible, [2])


def test_fewer_than_min_cameras_is_nan_and_never_inconsistent():
    cams = [axis_camera("a"), axis_camera("b"), axis_camera("c")]
    imgs = [np.full((4, 4, 3), v, float) for v in (0.0, 30.0, 90.0)]
    V = np.array([[0.1, 0.1, 1.0]] * 3)
    vis = np.array([[True, True, False], [True, False, False], [True, False, False]])  # (camera, vertex)
    c = color_consistency(V, imgs, cams, vis)
    np.testing.assert_array_equal(c.n_visible, [3, 1, 0])
    assert np.isfinite(c.energy[0]) and np.isnan(c.energy[1]) and np.isnan(c.energy[2])
    np.testing.assert_allclose(c.mean[1], [0.0] * 3)  # one camera: its colour
    assert np.all(np.isnan(c.mean[2]))
    assert c.energy[0] == pytest.approx(3 * np.var([0.0, 30.0, 90.0]))
    assert not inconsistent_vertices(c.energy, 0.0)[1:].any()
    c1 = color_consistency(V, imgs, cams, vis, min_cameras=1)
    assert c1.energy[1] == 0.0


def test_inconsistent_vertices_threshold():
    e = np.array([0.0, 100.0, 100.5, np.nan, 300.0])
    np.testing.assert_array_equal(inconsistent_vertices(e, 100.0), [False, False, True, False, True])
    assert inconsistent_vertices(np.zeros(0), 1.0).shape == (0,)


def ring_cameras(k=10, size=(96, 96)):
    # the 0.4 m sphere at 2 m is about 24 px in radius in a 96 px image
    cams = []
    for i in range(k):
        a = 2 * np.pi * i / k
        eye = np.array([2.0 * np.cos(a), 2.0 * np.sin(a), 1.0 + 0.8 * (-1) ** i])
        cams.append(look_at(f"c{i}", eye, [0.0, 0.0, 1.0], size=size, focal_px=80.0 * size[0] / 64))
    return cams


def convex_visibility(V, F, cams, cos_min=0.35):
    """Visibility on a convex mesh: front-facing, about 1.5 px or more inside the silhouette rim."""
    N = per_vertex_normals(V, F)
    vis = []
    for c in cams:
        d = c.centre - V
        vis.append(np.einsum("ij,ij->i", N, d) > cos_min * np.linalg.norm(d, axis=1))
    return np.array(vis)


def render(cams, V, F, albedo, attributes=None):
    r = StudioRenderer(cams, light=Light(intensity=0.0, ambient=1.0))
    return [x.radiance for x in r.render(V, F, albedo=albedo, attributes=attributes, shadows=False)]


def test_uniform_lambertian_sphere_is_consistent():
    V, F = icosphere(2, radius=0.4, centre=(0.0, 0.0, 1.0))
    cams = ring_cameras()
    rgb = np.array([0.6, 0.4, 0.2])
    imgs = render(cams, V, F, lambda a, f: np.tile(rgb, (len(a), 1)))
    c = color_consistency(V, imgs, cams, convex_visibility(V, F, cams))
    seen = c.n_visible >= 2
    assert seen.mean() > 0.8
    np.testing.assert_allclose(c.energy[seen], 0.0, atol=1e-9)
    np.testing.assert_allclose(c.mean[seen], np.tile(255 * rgb, (seen.sum(), 1)), atol=1e-9)


def test_textured_sphere_consistent_at_truth_not_when_misplaced():
    V, F = icosphere(3, radius=0.4, centre=(0.0, 0.0, 1.0))
    cams = ring_cameras()

    def albedo(p, f):  # smooth texture on the surface
        s = 0.5 + 0.4 * np.sin(9 * p[:, 0]) * np.cos(7 * p[:, 1] + 5 * p[:, 2])
        return np.stack([s, 1 - s, 0.5 + 0 * s], axis=1)

    imgs = render(cams, V, F, albedo)
    vis = convex_visibility(V, F, cams, cos_min=0.5)
    true = color_consistency(V, imgs, cams, vis).energy
    Vs = (V - [0, 0, 1.0]) * 1.06 + [0, 0, 1.0]  # surface 2.4 cm too far out
    wrong = color_consistency(Vs, imgs, cams, vis).energy
    ok = np.isfinite(true) & np.isfinite(wrong)
    assert np.nanmedian(true[ok]) < 0.25 * np.nanmedian(wrong[ok])
    flagged = inconsistent_vertices(wrong, np.nanmedian(true[ok]) * 4)
    assert flagged.mean() > 0.3


@pytest.mark.parametrize(
    "kwargs, match",
    [
        (dict(images=[ramp_image()] * 2), r"images must hold one image per camera \(1\), got 2"),
        (dict(images=[np.zeros((4, 4))]), r"images\[0\] must have shape \(h, w, 3\)"),
        (dict(images=[np.zeros((5, 4, 3))]), r"images\[0\] must be \(h, w\) = \(4, 4\)"),
        (dict(visibility=np.ones((1, 2), bool)), r"visibility must have shape \(n_cameras, n\) = \(1, 1\)"),
        (dict(visibility=np.ones((1, 1))), "visibility must be a boolean array"),
        (dict(cameras=["c"]), "cameras must hold Camera objects"),
        (dict(V=np.zeros((1, 2))), r"V must have shape \(k, 3\)"),
        (dict(min_cameras=0), "min_cameras must be >= 1"),
    ],
)
def test_bad_input(kwargs, match):
    args = dict(V=np.array([[0.1, 0.1, 1.0]]), images=[ramp_image()], cameras=[axis_camera()], visibility=np.ones((1, 1), bool))
    args.update(kwargs)
    extra = {"min_cameras": args.pop("min_cameras")} if "min_cameras" in args else {}
    with pytest.raises((ValueError, TypeError), match=match):
        color_consistency(args["V"], args["images"], args["cameras"], args["visibility"], **extra)


@pytest.mark.parametrize(
    "energy, t, match",
    [
        (np.zeros((2, 2)), 1.0, r"energy must have shape \(k,\)"),
        (np.array([np.inf]), 1.0, "energy must not hold infinite"),
        (np.zeros(2), -1.0, "t_lod must be >= 0"),
        (np.zeros(2), [1.0, 2.0], r"t_lod must have shape \(\)"),
    ],
)
def test_inconsistent_bad_input(energy, t, match):
    with pytest.raises(ValueError, match=match):
        inconsistent_vertices(energy, t)


def test_consistency_from_samples_by_hand():
    # (camera, vertex, rgb): vertex 0 seen by both cameras, vertex 1 by one, vertex 2 by none
    s = np.full((2, 3, 3), np.nan)
    s[0, 0], s[1, 0] = [10.0, 20.0, 30.0], [14.0, 20.0, 24.0]
    s[1, 1] = [5.0, 5.0, 5.0]
    c = consistency_from_samples(s)
    np.testing.assert_allclose(c.energy[0], 13.0)
    assert np.isnan(c.energy[1]) and np.isnan(c.energy[2])
    np.testing.assert_allclose(c.mean[:2], [[12.0, 20.0, 27.0], [5.0, 5.0, 5.0]])
    np.testing.assert_array_equal(c.n_visible, [2, 1, 0])
    assert consistency_from_samples(s, min_cameras=1).energy[1] == 0.0
    # E_I does not depend on the order of the cameras
    np.testing.assert_allclose(consistency_from_samples(s[::-1]).energy, c.energy, equal_nan=True)


@pytest.mark.parametrize(
    "samples, kwargs, match",
    [
        (np.zeros((2, 3)), {}, r"samples must have shape \(k, k, 3\)"),
        (np.full((1, 1, 3), np.inf), {}, "samples must not hold infinite"),
        (np.zeros((1, 1, 3)), dict(min_cameras=0), "min_cameras must be >= 1"),
    ],
)
def test_consistency_from_samples_bad_input(samples, kwargs, match):
    with pytest.raises(ValueError, match=match):
        consistency_from_samples(samples, **kwargs)

"""Tests of toolkit/scene.py: the studio renderer (ray-cast, Lambert-lit, textured)."""

from __future__ import annotations

import numpy as np
import pytest

from toolkit.camera import Camera, look_at
from toolkit.mesh import icosphere
from toolkit.scene import (
    Backdrop,
    Light,
    StudioRenderer,
    barycentric_interpolate,
    lambert_radiance,
    sensor_image,
    studio_backdrop,
)

RED = lambda a, f: np.tile([0.8, 0.2, 0.1], (len(a), 1))  # noqa: E731


def floor_backdrop(albedo: float = 0.5, half: float = 20.0) -> Backdrop:
    V = np.array([[-half, -half, 0], [half, -half, 0], [half, half, 0], [-half, half, 0]], float)
    F = np.array([[0, 1, 2], [0, 2, 3]])
    return Backdrop(V=V, F=F, albedo=lambda p, f: np.full((len(p), 3), albedo))


def down_camera(size: int = 64, height: float = 5.0, focal: float = 60.0) -> Camera:
    return look_at("top", [0, 0, height], [0, 0, 0], size=(size, size), focal_px=focal, up=(0, 1, 0))


# -- shading --------------------------------------------------------------------------


def test_lambert_radiance_hand_worked():
    light = Light(direction=np.array([0.0, 0.0, 1.0]), intensity=0.6, ambient=0.4)
    a = np.array([[0.5, 0.5, 0.5], [1.0, 0.0, 0.5], [0.5, 0.5, 0.5]])
    n = np.array([[0, 0, 1.0], [0, 0, 1.0], [0, 0, -1.0]])
    out = lambert_radiance(a, n, light)
    np.testing.assert_allclose(out[0], [127.5] * 3)  # 255 * 0.5 * (0.4 + 0.6)
    np.testing.assert_allclose(out[1], [255.0, 0.0, 127.5])
    np.testing.assert_allclose(out[2], [51.0] * 3)  # facing away: ambient only
    shadowed = lambert_radiance(a, n, light, lit=np.array([False, True, True]))
    np.testing.assert_allclose(shadowed[0], [51.0] * 3)
    # 60 degrees off the light: cos = 0.5
    n60 = np.array([[np.sin(np.pi / 3), 0, np.cos(np.pi / 3)]])
    np.testing.assert_allclose(lambert_radiance([[1, 1, 1]], n60, light), [[255 * 0.7] * 3])


def test_lambert_radiance_bad_input():
    light = Light()
    with pytest.raises(ValueError, match="normals must have shape"):
        lambert_radiance(np.ones((2, 3)), np.ones((3, 3)), light)
    with pytest.raises(ValueError, match="lit must have shape"):
        lambert_radiance(np.ones((2, 3)), np.ones((2, 3)), light, lit=[True])
    with pytest.raises(ValueError, match="light.direction must be a non-zero"):
        lambert_radiance(np.ones((1, 3)), np.ones((1, 3)), Light(direction=np.zeros(3)))
    with pytest.raises(ValueError, match="light.ambient must be >= 0"):
        lambert_radiance(np.ones((1, 3)), np.ones((1, 3)), Light(ambient=-0.1))


def test_barycentric_interpolate_matches_open3d_convention():
    vals = np.array([[0.0, 0.0], [1.0, 0.0], [0.0, 1.0], [5.0, 5.0]])
    F = np.array([[0, 1, 2], [3, 1, 2]])
    out = barycentric_interpolate(vals, F, np.array([0, 1]), np.array([[0.2, 0.3], [0.0, 0.0]]))
    np.testing.assert_allclose(out, [[0.2, 0.3], [5.0, 5.0]])


# -- sensor ---------------------------------------------------------------------------


def test_sensor_image_exact_without_noise():
    rad = np.array([[[10.2, 100.5, 300.0], [-4.0, 0.0, 254.6]]])
    np.testing.assert_array_equal(sensor_image(rad, noise_sigma=0), [[[10, 101, 255], [0, 0, 255]]])
    A = np.array([[2.0, 0, 0, 1.0], [0, 0.5, 0, 0], [0, 0, 1.0, -10.0]])
    np.testing.assert_array_equal(sensor_image(rad, response=A, noise_sigma=0), [[[21, 50, 255], [0, 0, 245]]])


def test_sensor_image_noise_is_seeded_and_has_sigma():
    rad = np.full((64, 64, 3), 128.0)
    a = sensor_image(rad, noise_sigma=3.0, rng=5)
    b = sensor_image(rad, noise_sigma=3.0, rng=5)
    np.testing.assert_array_equal(a, b)
    assert a.dtype == np.uint8
    assert abs(a.astype(float).std() - np.sqrt(3.0**2 + 1 / 12)) < 0.15
    assert abs(a.astype(float).mean() - 128.0) < 0.1


def test_sensor_image_bad_input():
    with pytest.raises(ValueError, match="radiance must have shape"):
        sensor_image(np.zeros((4, 4)))
    with pytest.raises(ValueError, match="noise_sigma must be >= 0"):
        sensor_image(np.zeros((4, 4, 3)), noise_sigma=-1)
    with pytest.raises(ValueError, match="response must have shape"):
        sensor_image(np.zeros((4, 4, 3)), response=np.eye(3))


# -- renderer -------------------------------------------------------------------------


def test_floor_depth_and_radiance_exact():
    cam = down_camera()
    light = Light(direction=np.array([0.0, 0.0, 1.0]), intensity=0.6, ambient=0.4)
    r = StudioRenderer([cam], backdrop=floor_backdrop(0.5), light=light)
    plate = r.clean_plate(0)
    assert plate.shape == (64, 64, 3)
    np.testing.assert_allclose(plate, 127.5)
    # a tiny far-away mesh: nothing but the clean plate, empty mask, infinite depth
    tiny = icosphere(0, 0.01, centre=(30.0, 0, 1.0))
    out = r.render(tiny.V, tiny.F, albedo=RED)[0]
    assert not out.mask.any() and np.all(np.isinf(out.depth))
    np.testing.assert_allclose(out.radiance, plate)


def test_sphere_silhouette_and_depth_match_geometry():
    cam = down_camera(size=64, height=5.0, focal=60.0)
    radius = 1.0
    sph = icosphere(3, radius, centre=(0, 0, 1.5))
    r = StudioRenderer([cam], backdrop=floor_backdrop())
    out = r.render(sph.V, sph.F, albedo=RED, shadows=False)[0]
    o, d = cam.rays(cam.pixel_grid())
    centre = np.array([0, 0, 1.5])
    # angle between each ray and the direction to the centre
    to_c = (centre - o[0]) / np.linalg.norm(centre - o[0])
    ang = np.arccos(np.clip(d @ to_c, -1, 1)).reshape(64, 64)
    D = np.linalg.norm(centre - o[0])
    r_in = radius * np.cos(np.pi / 5 / 8)  # the tessellated sphere lies between r_in and r
    assert out.mask[ang < np.arcsin(r_in / D) - 0.01].all()
    assert not out.mask[ang > np.arcsin(radius / D) + 0.01].any()
    # the central pixel ray meets the sphere's top at distance D - r
    c = np.unravel_index(np.argmin(ang), ang.shape)
    assert abs(out.depth[c] - (D - radius)) < 0.01
    # outside the silhouette, without shadows, the image is exactly the clean plate
    np.testing.assert_array_equal(out.radiance[~out.mask], r.clean_plate(0)[~out.mask])
    assert np.all(np.isinf(out.depth[~out.mask]))
    # inside it the red albedo shows: red dominates
    inside = out.radiance[out.mask]
    assert np.all(inside[:, 0] > 2 * inside[:, 1])


def test_cast_shadow_on_floor_exact():
    light = Light(direction=np.array([0.0, 0.0, 1.0]), intensity=0.6, ambient=0.4)
    cam = look_at("side", [4.0, 0, 4.0], [0, 0, 0], size=(96, 96), focal_px=80.0)
    sph = icosphere(3, 0.5, centre=(0, 0, 2.0))
    r = StudioRenderer([cam], backdrop=floor_backdrop(0.5), light=light)
    out = r.render(sph.V, sph.F, albedo=RED)[0]
    o, d = cam.rays(cam.pixel_grid())
    s = -o[:, 2] / d[:, 2]
    P = o + s[:, None] * d  # where each pixel ray meets the floor
    rho = np.hypot(P[:, 0], P[:, 1]).reshape(96, 96)
    free = ~out.mask
    in_shadow = free & (rho < 0.45)
    lit = free & (rho > 0.52)
    assert in_shadow.sum() > 20
    np.testing.assert_allclose(out.radiance[in_shadow], 255 * 0.5 * 0.4)
    np.testing.assert_allclose(out.radiance[lit], 127.5)
    no_shadow = r.render(sph.V, sph.F, albedo=RED, shadows=False)[0]
    np.testing.assert_allclose(no_shadow.radiance[in_shadow], 127.5)


def test_self_shadow_darkens_the_side_away_from_the_light():
    light = Light(direction=np.array([0.0, 0.0, 1.0]), intensity=0.6, ambient=0.4)
    cam = look_at("side", [5.0, 0, 1.0], [0, 0, 1.0], size=(64, 64), focal_px=200.0)
    # a small sphere above a big one: the big one's top is in the small one's shadow
    big, small = icosphere(3, 0.6, centre=(0, 0, 1.0)), icosphere(2, 0.25, centre=(0, 0, 2.2))
    V = np.vstack([big.V, small.V])
    F = np.vstack([big.F, small.F + len(big.V)])
    r = StudioRenderer([cam], backdrop=floor_backdrop(0.5), light=light)
    with_s = r.render(V, F, albedo=lambda a, f: np.full((len(a), 3), 1.0))[0]
    without = r.render(V, F, albedo=lambda a, f: np.full((len(a), 3), 1.0), shadows=False)[0]
    darker = (with_s.radiance[..., 0] < without.radiance[..., 0] - 1) & with_s.mask
    assert darker.sum() > 5
    # shadowed pixels carry exactly the ambient part
    np.testing.assert_allclose(with_s.radiance[darker], 255 * 0.4)


def test_texture_follows_attributes_not_world_position():
    cam = look_at("front", [0, -5.0, 1.0], [0, 0, 1.0], size=(64, 64), focal_px=80.0)
    sph = icosphere(3, 0.6, centre=(0, 0, 1.0))
    rest = sph.V.copy()
    albedo = lambda a, f: np.where((a[:, 0] > 0)[:, None], [[1.0, 0, 0]], [[0, 1.0, 0]])  # noqa: E731
    r = StudioRenderer([cam], backdrop=floor_backdrop())
    a = r.render(sph.V, sph.F, attributes=rest, albedo=albedo, shadows=False)[0]
    # rotate the sphere 180 degrees about its vertical axis, same attributes: colours swap sides
    Vr = (sph.V - [0, 0, 1.0]) * [-1, -1, 1] + [0, 0, 1.0]
    b = r.render(Vr, sph.F, attributes=rest, albedo=albedo, shadows=False)[0]
    np.testing.assert_array_equal(a.mask, b.mask)
    cols = np.arange(64)
    right = a.mask & (cols[None, :] > 36)
    assert (a.radiance[right][:, 0] > a.radiance[right][:, 1]).all()  # image right = world +x = red
    assert (b.radiance[right][:, 1] > b.radiance[right][:, 0]).all()


def test_distorted_camera_puts_a_point_where_project_says():
    cam0 = look_at("d", [3.0, -3.0, 2.0], [0, 0, 1.0], size=(120, 100), focal_px=90.0,
                   dist=(-0.25, 0.05, 0.001, -0.001, 0.0))
    X = np.array([0.9, 0.4, 1.6])
    sph = icosphere(2, 0.03, centre=X)
    r = StudioRenderer([cam0], backdrop=floor_backdrop())
    m = r.render(sph.V, sph.F, albedo=RED)[0].mask
    assert m.any()
    vv, uu = np.nonzero(m)
    uv = cam0.project(X[None])[0]
    assert abs(uu.mean() - uv[0]) < 1.0 and abs(vv.mean() - uv[1]) < 1.0


def test_mesh_behind_the_wall_is_hidden():
    cam = look_at("c", [0, -3.0, 1.5], [0, 0, 1.5], size=(48, 48), focal_px=40.0)
    r = StudioRenderer([cam], backdrop=studio_backdrop(half_width_m=2.0))
    hidden = icosphere(2, 0.5, centre=(0, 3.0, 1.5))  # beyond the wall at y = 2
    out = r.render(hidden.V, hidden.F, albedo=RED)[0]
    assert not out.mask.any()
    np.testing.assert_allclose(out.radiance, r.clean_plate(0))


def test_studio_backdrop_is_a_closed_box_facing_inwards():
    b = studio_backdrop(half_width_m=3.0, height_m=2.5)
    assert b.V[:, :2].min() == -3.0 and b.V[:, 2].max() == 2.5
    tri = b.V[b.F]
    n = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    to_centre = np.array([0, 0, 1.25]) - tri.mean(axis=1)
    assert np.all(np.sum(n * to_centre, axis=1) > 0)
    alb = b.albedo(tri.mean(axis=1), np.arange(len(b.F)))
    assert alb.shape == (12, 3) and alb.min() >= 0 and alb.max() <= 1
    with pytest.raises(ValueError, match="half_width_m must be > 0"):
        studio_backdrop(half_width_m=0)


def test_camera_selection_by_name_and_index():
    c1 = down_camera()
    c2 = look_at("side", [4.0, 0, 4.0], [0, 0, 0], size=(32, 40), focal_px=30.0)
    r = StudioRenderer([c1, c2], backdrop=floor_backdrop())
    assert len(r) == 2
    sph = icosphere(2, 0.5, centre=(0, 0, 1.0))
    outs = r.render(sph.V, sph.F, albedo=RED, cameras=["side", 0])
    assert outs[0].radiance.shape == (40, 32, 3) and outs[1].mask.shape == (64, 64)
    np.testing.assert_array_equal(outs[0].mask, r.render(sph.V, sph.F, albedo=RED, cameras=[1])[0].mask)


def test_renderer_bad_input():
    cam = down_camera()
    with pytest.raises(ValueError, match="cameras must not be empty"):
        StudioRenderer([])
    with pytest.raises(TypeError, match="cameras must hold Camera"):
        StudioRenderer(["c0"])
    with pytest.raises(TypeError, match="backdrop must be a Backdrop"):
        StudioRenderer([cam], backdrop=(1, 2))
    r = StudioRenderer([cam], backdrop=floor_backdrop())
    sph = icosphere(1, 0.5, centre=(0, 0, 1.0))
    with pytest.raises(TypeError, match="albedo must be callable"):
        r.render(sph.V, sph.F, albedo=[0.5, 0.5, 0.5])
    with pytest.raises(ValueError, match="attributes must have shape"):
        r.render(sph.V, sph.F, albedo=RED, attributes=np.zeros((3, 3)))
    with pytest.raises(ValueError, match="albedo must return shape"):
        r.render(sph.V, sph.F, albedo=lambda a, f: np.zeros((1, 3)))
    with pytest.raises(ValueError, match="camera index must lie in"):
        r.render(sph.V, sph.F, albedo=RED, cameras=[3])
    with pytest.raises(ValueError, match="camera must be one of"):
        r.clean_plate("nope")
    with pytest.raises(ValueError, match="F indices must lie"):
        r.render(sph.V, sph.F + 1000, albedo=RED)
    with pytest.raises(ValueError, match="normals must have shape"):
        r.render(sph.V, sph.F, albedo=RED, normals=np.zeros((2, 3)))

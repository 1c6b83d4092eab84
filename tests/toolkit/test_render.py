"""Tests of toolkit.render: ray-cast and rasterized silhouettes, depth, visibility."""

from __future__ import annotations

import math
import subprocess
import sys

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from toolkit.camera import Camera, look_at
from toolkit.mesh import icosphere, per_vertex_normals
from toolkit.render import (
    SilhouetteRenderer,
    rasterize_silhouette,
    rasterize_silhouettes,
    render_depth,
    render_silhouette,
    vertex_visibility,
)

DIST = (-0.25, 0.08, 0.002, -0.003, 0.0)


def square(half: float, z: float, *, cx: float = 0.0, cy: float = 0.0) -> tuple[np.ndarray, np.ndarray]:
    """A square in the plane z (camera at the origin looking along +z)."""
    V = np.array([[cx - half, cy - half, z], [cx + half, cy - half, z], [cx + half, cy + half, z], [cx - half, cy + half, z]])
    return V, np.array([[0, 1, 2], [0, 2, 3]])


def origin_camera(w: int = 10, h: int = 10, f: float = 10.0, dist=(0, 0, 0, 0, 0)) -> Camera:
    K = np.array([[f, 0, (w - 1) / 2], [0, f, (h - 1) / 2], [0, 0, 1.0]])
    return Camera("o", (w, h), K, dist=np.asarray(dist, float))


def sphere_camera(size: int, dist=(0, 0, 0, 0, 0), *, d: float = 3.0, name: str = "s") -> Camera:
    return look_at(name, [0.0, -d, 0.0], [0.0, 0.0, 0.0], size=(size, size), focal_px=size * 1.5, dist=dist)


def plane_distance_radius(V: np.ndarray, F: np.ndarray) -> float:
    """Radius of the largest centred sphere inside a convex mesh around the origin."""
    n = np.cross(V[F[:, 1]] - V[F[:, 0]], V[F[:, 2]] - V[F[:, 0]])
    n /= np.linalg.norm(n, axis=1, keepdims=True)
    return float(np.min(np.abs(np.einsum("ij,ij->i", n, V[F[:, 0]]))))


def analytic_sphere_mask(camera: Camera, r: float) -> np.ndarray:
    """Pixels whose (undistorted) ray meets the sphere of radius r at the origin."""
    o, d = camera.rays(camera.pixel_grid())
    to_c = -o[0]
    cos = d @ to_c / np.linalg.norm(to_c)
    return (cos > math.sqrt(1 - (r / np.linalg.norm(to_c)) ** 2)).reshape(camera.height, camera.width)


# -- silhouettes: hand-worked ---------------------------------------------------------


@pytest.mark.parametrize("method", ["raycast", "raster"])
def test_square_silhouette_by_hand(method):
    # f = 10, centre 4.5, square |x|, |y| <= 0.3 at z = 1 covers u, v in [1.5, 7.5]:
    # pixel centres 2..7 in both directions.
    cam = origin_camera()
    V, F = square(0.3, 1.0)
    got = render_silhouette(V, F, cam) if method == "raycast" else rasterize_silhouette(V, F, cam)
    expected = np.zeros((10, 10), bool)
    expected[2:8, 2:8] = True
    assert got.dtype == bool and got.shape == (10, 10)
    np.testing.assert_array_equal(got, expected)
    # winding does not matter
    F2 = F[:, ::-1]
    got2 = render_silhouette(V, F2, cam) if method == "raycast" else rasterize_silhouette(V, F2, cam)
    np.testing.assert_array_equal(got2, expected)


@pytest.mark.parametrize("method", ["raycast", "raster"])
def test_overlapping_triangles_fill_their_union(method):
    # OpenCV's fillPoly would cancel the overlap (even-odd rule); both paths must not.
    cam = origin_camera(20, 20, 20.0)
    V1, F1 = square(0.2, 1.0, cx=-0.1)
    V2, F2 = square(0.2, 2.0, cx=0.2)  # behind and overlapping in the image
    V = np.vstack([V1, V2 * [1, 1, 1]])
    F = np.vstack([F1, F2 + 4])
    render = render_silhouette if method == "raycast" else rasterize_silhouette
    union = render(V1, F1, cam) | render(V2, F2, cam)
    got = render(V, F, cam)
    np.testing.assert_array_equal(got, union)
    assert (render(V1, F1, cam) & render(V2, F2, cam)).any()  # the test needs an overlap


def test_empty_and_missing_mesh():
    cam = origin_camera()
    V, F = square(0.3, 1.0)
    noF = np.zeros((0, 3), int)
    assert not render_silhouette(V, noF, cam).any()
    assert not rasterize_silhouette(V, noF, cam).any()
    assert np.isinf(render_depth(V, noF, cam)).all()
    # entirely behind the camera, or off to the side
    for Vm in (V * [1, 1, -1], V + [50.0, 0, 0]):
        assert not render_silhouette(Vm, F, cam).any()
        assert not rasterize_silhouette(Vm, F, cam).any()


def test_raster_skips_triangles_crossing_the_camera_plane_ray_cast_does_not():
    cam = origin_camera(20, 20, 10.0)
    V = np.array([[-1.0, -0.05, -1.0], [1.0, -0.05, -1.0], [0.0, 0.05, 3.0]])
    F = np.array([[0, 1, 2]])
    assert not rasterize_silhouette(V, F, cam).any()
    assert render_silhouette(V, F, cam).any()  # the part in front is seen


# -- silhouettes: spheres -------------------------------------------------------------


def test_sphere_silhouette_area_matches_analytic_disc():
    # Camera looking at the centre: the silhouette is a disc of radius f r / sqrt(d^2 - r^2).
    r, d, size = 0.5, 3.0, 120
    V, F = icosphere(4, r)
    cam = sphere_camera(size, d=d)
    f = cam.K[0, 0]
    disc = math.pi * (f * r / math.sqrt(d * d - r * r)) ** 2
    area_ray = int(render_silhouette(V, F, cam).sum())
    area_raster = int(rasterize_silhouette(V, F, cam).sum())
    assert disc > 1000
    assert abs(area_ray - disc) / disc < 0.01
    assert abs(area_raster - disc) / disc < 0.01


def test_distorted_sphere_silhouette_lies_between_inscribed_and_true_sphere():
    # The polyhedron lies between its inscribed sphere and the sphere through its
    # vertices, so must its ray-cast silhouette, with distortion, pixel for pixel.
    r = 0.5
    V, F = icosphere(3, r)
    cam = look_at("d", [0.4, -2.5, 0.3], [0.3, 0.0, -0.2], size=(96, 80), focal_px=90.0, dist=DIST)
    got = render_silhouette(V, F, cam)
    inner = analytic_sphere_mask(cam, plane_distance_radius(V, F) - 1e-6)
    outer = analytic_sphere_mask(cam, r + 1e-6)
    assert inner.sum() > 500
    assert not (inner & ~got).any()
    assert not (got & ~outer).any()


@pytest.mark.parametrize("dist", [(0, 0, 0, 0, 0), DIST])
def test_raster_agrees_with_ray_cast_on_sphere(dist):
    V, F = icosphere(4, 0.5)
    cam = look_at("a", [0.6, -3.0, 0.8], [0.1, 0.0, 0.0], size=(128, 112), focal_px=160.0, dist=dist)
    a = render_silhouette(V, F, cam)
    b = rasterize_silhouette(V, F, cam)
    iou = (a & b).sum() / (a | b).sum()
    assert iou > 0.99
    assert (a ^ b).sum() <= 0.01 * a.sum()


def test_crop_gives_same_silhouette_as_full_cast():
    V, F = icosphere(3, 0.5)
    cam = sphere_camera(64, dist=DIST)
    np.testing.assert_array_equal(
        render_silhouette(V, F, cam, crop=True), render_silhouette(V, F, cam, crop=False)
    )


def test_silhouette_invariant_under_joint_rotation_of_mesh_and_camera():
    V, F = icosphere(3, 0.4)
    V = V * [1.0, 0.6, 1.4] + [0.1, 0.2, 0.0]  # an ellipsoid, so rotation matters
    cam = look_at("r", [0.5, -2.5, 1.0], [0.0, 0.0, 0.0], size=(80, 80), focal_px=100.0, dist=DIST)
    Q = Rotation.from_rotvec([0.4, -0.3, 1.2]).as_matrix()
    cam_q = cam.with_pose(cam.R @ Q.T, cam.t)
    for render in (render_silhouette, rasterize_silhouette):
        a = render(V, F, cam)
        b = render(V @ Q.T, F, cam_q)
        assert a.sum() > 300
        assert (a ^ b).sum() <= 3  # float32 ray casting may flip a tangent pixel


def test_renderer_renders_all_cameras_and_is_reusable():
    V, F = icosphere(3, 0.5)
    away = origin_camera(30, 20).with_pose(np.eye(3), [0.0, 0.0, -5.0])  # at z = 5 looking up +z
    cams = [sphere_camera(48, name="a"), sphere_camera(64, DIST, name="b", d=2.5), away]
    r = SilhouetteRenderer(cams)
    assert len(r) == 3 and r.cameras == tuple(cams)
    masks = r.render(V, F)
    assert [m.shape for m in masks] == [(48, 48), (64, 64), (20, 30)]
    for m, c in zip(masks, cams):
        np.testing.assert_array_equal(m, render_silhouette(V, F, c))
    again = r.render(V + [0.05, 0, 0], F)
    assert not np.array_equal(again[0], masks[0])
    np.testing.assert_array_equal(r.render(V, F)[1], masks[1])
    assert not masks[2].any()  # the third camera looks away from the sphere
    for D, c in zip(r.render_depth(V, F), cams):
        np.testing.assert_array_equal(D, render_depth(V, F, c))  # precomputed rays = rays per call
    raster = r.rasterize(V, F)
    for a, b in zip(masks, raster):
        assert (a ^ b).sum() <= 0.02 * max(1, a.sum())


# -- depth ----------------------------------------------------------------------------


@pytest.mark.parametrize("dist", [(0, 0, 0, 0, 0), DIST])
def test_depth_of_fronto_parallel_plane_is_constant_z(dist):
    # z-depth, not distance along the ray: a plane z = 2 reads 2 at every pixel.
    cam = origin_camera(16, 12, 8.0, dist=dist)
    V, F = square(10.0, 2.0)
    D = render_depth(V, F, cam)
    np.testing.assert_allclose(D, 2.0, rtol=1e-6)


def test_depth_of_tilted_plane_by_hand():
    # plane z = 2 + X; the pixel ray t (x, y, 1) meets it at z = t = 2 / (1 - x), and
    # the last column (x = 1) runs parallel to it: no hit.
    cam = origin_camera(9, 9, 4.0)
    V = np.array([[-1.0, -10, 1.0], [7.0, -10, 9.0], [7.0, 10, 9.0], [-1.0, 10, 1.0]])
    D = render_depth(V, np.array([[0, 1, 2], [0, 2, 3]]), cam)
    x = (np.arange(9) - 4.0) / 4.0
    expected = np.full((9, 9), np.inf)
    expected[:, :8] = 2.0 / (1.0 - x[:8])
    np.testing.assert_allclose(D, expected, rtol=1e-5)


def test_rasterized_depth_of_tilted_plane_by_hand():
    # the same plane as above: each lit pixel's depth is exact along its own ray
    cam = origin_camera(9, 9, 4.0)
    V = np.array([[-1.0, -10, 1.0], [7.0, -10, 9.0], [7.0, 10, 9.0], [-1.0, 10, 1.0]])
    D = SilhouetteRenderer([cam]).rasterize_depth(V, np.array([[0, 1, 2], [0, 2, 3]]))[0]
    x = (np.arange(9) - 4.0) / 4.0
    expected = np.full((9, 9), np.inf)
    expected[:, :8] = 2.0 / (1.0 - x[:8])
    np.testing.assert_allclose(D, expected, rtol=1e-6)


@pytest.mark.parametrize("precompute", [True, False])
def test_rasterized_depth_equals_ray_cast_depth(precompute):
    # a distorted sphere (curved outline: a pixel or two may differ), two overlapping
    # squares in either order (the nearer wins), an empty mesh, and a mesh crossing the
    # camera plane (ray cast instead)
    V, F = icosphere(3, 0.5)
    cams = [look_at("a", [0.4, -2.5, 0.3], [0.3, 0.0, -0.2], size=(96, 80), focal_px=90.0, dist=DIST),
            sphere_camera(48, name="b")]
    r = SilhouetteRenderer(cams, precompute=precompute)
    for A, B in zip(r.rasterize_depth(V, F), r.render_depth(V, F)):
        assert A.dtype == np.float64 and np.isfinite(B).sum() > 400
        assert (np.isfinite(A) != np.isfinite(B)).sum() <= 2
        both = np.isfinite(A) & np.isfinite(B)
        np.testing.assert_allclose(A[both], B[both], rtol=1e-5)
    cam0 = origin_camera(20, 20, 20.0)
    V1, F1 = square(0.2, 1.0, cx=-0.1)
    V2, F2 = square(0.2, 2.0, cx=0.2)
    for Vs, Fs in ((np.vstack([V1, V2]), np.vstack([F1, F2 + 4])), (np.vstack([V2, V1]), np.vstack([F2, F1 + 4]))):
        A = SilhouetteRenderer([cam0]).rasterize_depth(Vs, Fs)[0]
        B = render_depth(Vs, Fs, cam0)
        np.testing.assert_array_equal(np.isfinite(A), np.isfinite(B))
        np.testing.assert_allclose(A[np.isfinite(A)], B[np.isfinite(B)], rtol=1e-6)
        assert set(np.unique(A[np.isfinite(A)]).round(6)) == {1.0, 2.0}
    assert np.isinf(SilhouetteRenderer([cam0]).rasterize_depth(V1, np.zeros((0, 3), int))[0]).all()
    Vx = np.array([[-1.0, -0.05, -1.0], [1.0, -0.05, -1.0], [0.0, 0.05, 3.0]])
    Fx = np.array([[0, 1, 2]])
    np.testing.assert_array_equal(SilhouetteRenderer([cam0]).rasterize_depth(Vx, Fx)[0], render_depth(Vx, Fx, cam0))


def test_sphere_depth_and_silhouette_agree():
    r, d = 0.5, 3.0
    V, F = icosphere(4, r)
    cam = sphere_camera(64, d=d)
    D = render_depth(V, F, cam)
    S = render_silhouette(V, F, cam)
    np.testing.assert_array_equal(np.isfinite(D), S)
    assert D[S].min() == pytest.approx(d - r, abs=2e-3)
    assert D[S].max() < d
    assert D[32, 32] == pytest.approx(d - r, abs=2e-3)


# -- visibility -----------------------------------------------------------------------


def test_sphere_near_hemisphere_visible_far_hemisphere_not():
    r, d = 0.5, 3.0
    V, F = icosphere(3, r)
    cam = sphere_camera(200, d=d)
    vis = vertex_visibility(V, F, [cam])
    assert vis.shape == (1, len(V)) and vis.dtype == bool
    c = cam.centre
    s = V @ c / np.linalg.norm(c)  # height towards the camera
    horizon = r * r / d
    # the polyhedron's horizon departs from the sphere's by up to ~ an edge length
    assert vis[0, s > horizon + 0.05].all()
    assert not vis[0, s < horizon - 0.05].any()
    assert not vis[0, s < 0].any()


def test_visibility_facing_test_with_normals():
    V, F = icosphere(3, 0.5)
    cam = sphere_camera(200)
    N = per_vertex_normals(V, F)
    plain = vertex_visibility(V, F, [cam])[0]
    facing = vertex_visibility(V, F, [cam], normals=N)[0]
    assert not (facing & ~plain).any()
    np.testing.assert_array_equal(facing, plain & (np.einsum("ij,ij->i", N, cam.centre - V) > 0))
    # inverted normals: only the few rim vertices whose normal already faced away
    neg = vertex_visibility(V, F, [cam], normals=-N)[0]
    assert not (neg & facing).any()
    np.testing.assert_array_equal(neg | facing, plain & (np.einsum("ij,ij->i", N, cam.centre - V) != 0))
    assert neg.sum() < 0.15 * facing.sum()


def test_visibility_occlusion_image_bounds_and_behind():
    cam = origin_camera(20, 20, 20.0)
    wall_V, wall_F = square(0.2, 1.0)
    pts = np.array(
        [
            [0.0, 0.0, 2.0],  # behind the wall: occluded
            [0.5, 0.0, 2.0],  # beside the wall, in the image: visible
            [0.0, 0.0, 0.5],  # in front of the wall: visible
            [5.0, 0.0, 1.0],  # outside the image
            [0.0, 0.0, -1.0],  # behind the camera
        ]
    )
    V = np.vstack([wall_V, pts])
    vis = vertex_visibility(V, wall_F, [cam])[0]
    np.testing.assert_array_equal(vis[4:], [False, True, True, False, False])
    assert vis[:4].all()  # the wall's own corners see the camera
    # with no faces there are no occluders: only the camera tests apply
    vis0 = vertex_visibility(pts, np.zeros((0, 3), int), [cam])[0]
    np.testing.assert_array_equal(vis0, [True, True, True, False, False])


def test_every_vertex_seen_by_some_camera_of_a_ring():
    V, F = icosphere(2, 0.5)
    cams = [
        look_at(f"c{k}", [3 * math.cos(a), 3 * math.sin(a), 1.0 * (-1) ** k], [0, 0, 0], size=(64, 64), focal_px=80.0)
        for k, a in enumerate(np.linspace(0, 2 * math.pi, 8, endpoint=False))
    ]
    vis = vertex_visibility(V, F, cams)
    assert vis.shape == (8, len(V))
    assert vis.any(axis=0).all()
    assert (vis.sum(axis=0) < 8).all()


def test_visibility_empty_inputs():
    cam = origin_camera()
    assert vertex_visibility(np.zeros((0, 3)), np.zeros((0, 3), int), [cam]).shape == (1, 0)
    assert vertex_visibility(np.zeros((2, 3)) + [0, 0, 1], np.zeros((0, 3), int), []).shape == (0, 2)


# -- bad input ------------------------------------------------------------------------


def test_bad_input_names_the_argument():
    cam = origin_camera()
    V, F = square(0.3, 1.0)
    with pytest.raises(TypeError, match="camera must be a Camera, got str"):
        render_silhouette(V, F, "cam0")
    with pytest.raises(TypeError, match="camera must be a Camera"):
        rasterize_silhouette(V, F, None)
    with pytest.raises(TypeError, match="camera must be a Camera"):
        render_depth(V, F, [cam])
    with pytest.raises(TypeError, match="cameras must be a sequence of Camera objects, got a single Camera"):
        SilhouetteRenderer(cam)
    with pytest.raises(TypeError, match=r"cameras\[1\] must be a Camera, got int"):
        vertex_visibility(V, F, [cam, 3])
    with pytest.raises(ValueError, match=r"V must have shape \(k, 3\)"):
        render_silhouette(V[:, :2], F, cam)
    with pytest.raises(ValueError, match=r"F indices must lie in \[0, 4\)"):
        rasterize_silhouette(V, F + 1, cam)
    with pytest.raises(ValueError, match="margin_px must be >= 0"):
        SilhouetteRenderer([cam], margin_px=-1)
    with pytest.raises(ValueError, match="rel_tol must be >= 0"):
        vertex_visibility(V, F, [cam], rel_tol=-0.1)
    with pytest.raises(ValueError, match=r"normals must have shape \(4, 3\)"):
        vertex_visibility(V, F, [cam], normals=np.zeros((3, 3)))
    with pytest.raises(ValueError, match="V must be finite"):
        SilhouetteRenderer([cam]).render(V * np.nan, F)


def test_importing_toolkit_modules_pulls_in_no_sibling_package():
    code = (
        "import sys, toolkit.render, toolkit.mesh, toolkit.silhouette; "
        "bad = [m for m in sys.modules if m.split('.')[0] in ('ingest', 'calib', 'studiocap')]; "
        "print(bad); sys.exit(1 if bad else 0)"
    )
    res = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60)
    assert res.returncode == 0, res.stdout + res.stderr


def test_back_face_culling_keeps_the_silhouette_of_a_closed_mesh():
    V, F = icosphere(3, 0.5)
    V = V * [1.0, 0.7, 1.3]
    cam = look_at("b", [0.4, -2.5, 0.6], [0.0, 0.0, 0.0], size=(96, 96), focal_px=120.0, dist=DIST)
    full = rasterize_silhouette(V, F, cam)
    culled = rasterize_silhouette(V, F, cam, cull_back_faces=True)
    np.testing.assert_array_equal(culled, full)
    # an open square: its normal (0, 0, 1) points away from the camera at the origin
    cam0 = origin_camera()
    Vs, Fs = square(0.3, 1.0)
    assert not rasterize_silhouette(Vs, Fs, cam0, cull_back_faces=True).any()
    np.testing.assert_array_equal(
        rasterize_silhouette(Vs, Fs[:, ::-1], cam0, cull_back_faces=True), rasterize_silhouette(Vs, Fs, cam0)
    )
    np.testing.assert_array_equal(SilhouetteRenderer([cam]).rasterize(V, F, cull_back_faces=True)[0], full)


@pytest.mark.parametrize("precompute", [True, False])
def test_band_cast_equals_full_ray_cast(precompute):
    # distorted sphere, a sphere cut by the image border, overlapping open squares and a
    # mesh crossing the camera plane (which falls back to the full cast)
    V, F = icosphere(3, 0.5)
    cams = [
        look_at("a", [0.4, -2.5, 0.3], [0.3, 0.0, -0.2], size=(96, 80), focal_px=90.0, dist=DIST),
        look_at("b", [0.0, -2.0, 0.0], [0.55, 0.0, 0.3], size=(64, 64), focal_px=70.0, dist=DIST),
    ]
    plain = SilhouetteRenderer(cams, precompute=precompute)
    band = SilhouetteRenderer(cams, precompute=precompute, band_px=1.5)
    for a, b in zip(plain.render(V, F), band.render(V, F)):
        assert a.any()
        np.testing.assert_array_equal(b, a)
    assert band.render(V, F)[1][:, 0].any()  # the second view is cut by the left border
    cam0 = origin_camera(20, 20, 20.0)
    V1, F1 = square(0.2, 1.0, cx=-0.1)
    V2, F2 = square(0.2, 2.0, cx=0.2)
    Vs, Fs = np.vstack([V1, V2]), np.vstack([F1, F2 + 4])
    np.testing.assert_array_equal(SilhouetteRenderer([cam0], band_px=1.0).render(Vs, Fs)[0], render_silhouette(Vs, Fs, cam0))
    Vx = np.array([[-1.0, -0.05, -1.0], [1.0, -0.05, -1.0], [0.0, 0.05, 3.0]])
    Fx = np.array([[0, 1, 2]])
    np.testing.assert_array_equal(SilhouetteRenderer([cam0], band_px=1.0).render(Vx, Fx)[0], render_silhouette(Vx, Fx, cam0))
    # depth casts the raster and its band only: the same depth maps
    for a, b in zip(plain.render_depth(V, F), band.render_depth(V, F)):
        assert np.isfinite(a).any()
        np.testing.assert_array_equal(b, a)
    np.testing.assert_array_equal(SilhouetteRenderer([cam0], band_px=1.0).render_depth(Vs, Fs)[0], render_depth(Vs, Fs, cam0))
    np.testing.assert_array_equal(SilhouetteRenderer([cam0], band_px=1.0).render_depth(Vx, Fx)[0], render_depth(Vx, Fx, cam0))


def test_band_px_must_be_positive():
    with pytest.raises(ValueError, match="band_px must be > 0"):
        SilhouetteRenderer([origin_camera()], band_px=0.0)


@pytest.mark.parametrize("compiled", [True, False])
def test_triangle_fill_by_hand(compiled):
    # corners at pixel positions (0.5, 0.5), (4.5, 0.5), (0.5, 4.5): the lit centres are
    # u >= 1, v >= 1, u + v <= 5 (the hypotenuse's centres included), 4 + 3 + 2 + 1 of them
    from toolkit.render.raster import _fill_triangles, _fill_triangles_loop

    fill = _fill_triangles if compiled else _fill_triangles_loop
    uv = np.array([[0.5, 0.5], [4.5, 0.5], [0.5, 4.5]])
    z = np.ones(3)
    want = np.zeros((6, 7), np.uint8)
    for v in range(6):
        for u in range(7):
            want[v, u] = u >= 1 and v >= 1 and u + v <= 5
    assert want.sum() == 10
    for F, front, lit in [([[0, 1, 2]], False, True), ([[0, 2, 1]], False, True),
                          ([[0, 2, 1]], True, True), ([[0, 1, 2]], True, False)]:
        # (0, 1, 2) runs clockwise on screen (v down): its back faces the camera
        got = np.zeros((6, 7), np.uint8)
        fill(uv, z, np.array(F), got, front)
        np.testing.assert_array_equal(got, want if lit else 0 * want)
    # a corner at or behind the camera plane: the triangle is skipped
    got = np.zeros((6, 7), np.uint8)
    fill(uv, np.array([1.0, 0.0, 1.0]), np.array([[0, 1, 2]]), got, False)
    assert not got.any()
    # degenerate (collinear) and off-image triangles light nothing
    fill(np.array([[0.5, 0.5], [2.5, 2.5], [4.5, 4.5]]), z, np.array([[0, 1, 2]]), got, False)
    fill(uv + 100.0, z, np.array([[0, 1, 2]]), got, False)
    assert not got.any()


def test_rasterize_into_out_ors_in_place():
    from toolkit.camera import look_at
    from toolkit.render import rasterize_silhouette

    cam = look_at("c", [0.0, -3.0, 0.0], [0, 0, 0], size=(64, 48), focal_px=60.0)
    V = np.array([[-0.5, 0, -0.5], [0.5, 0, -0.5], [0.5, 0, 0.5], [-0.5, 0, 0.5]], float)
    F = np.array([[0, 1, 2], [0, 2, 3]])
    alone = rasterize_silhouette(V, F, cam)
    base = np.zeros((48, 64), bool)
    base[0, :] = True
    out = base.copy()
    got = rasterize_silhouette(V, F, cam, out=out)
    assert got is out or np.shares_memory(got, out)
    np.testing.assert_array_equal(out, alone | base)
    with pytest.raises(ValueError, match=r"out must be a writeable C-contiguous \(48, 64\) bool array"):
        rasterize_silhouette(V, F, cam, out=np.zeros((48, 64), np.uint8))
    with pytest.raises(ValueError, match="out must be"):
        rasterize_silhouette(V, F, cam, out=np.zeros((64, 48), bool))


def test_raycasting_scene_by_hand():
    import open3d as o3d

    from toolkit.render import raycasting_scene

    # the triangle z = 2 over x, y in [0, 1]: a ray up the z axis from (0.25, 0.25, 0) hits at t = 2
    V = np.array([[0.0, 0.0, 2.0], [1.0, 0.0, 2.0], [0.0, 1.0, 2.0]])
    rays = o3d.core.Tensor(np.array([[0.25, 0.25, 0.0, 0.0, 0.0, 1.0], [0.9, 0.9, 0.0, 0.0, 0.0, 1.0]], np.float32))
    t = raycasting_scene(V, [[0, 1, 2]]).cast_rays(rays)["t_hit"].numpy()
    np.testing.assert_allclose(t, [2.0, np.inf])
    # no triangles: an empty scene that every ray misses
    assert np.all(np.isinf(raycasting_scene(V, np.zeros((0, 3), int)).cast_rays(rays)["t_hit"].numpy()))


def test_rasterize_silhouettes_equals_one_call_per_camera():
    V, F = icosphere(3, 0.5)
    V = V * [1.0, 0.7, 1.3]
    cams = [look_at(f"c{i}", [2.5 * np.cos(a), 2.5 * np.sin(a), 0.6], [0.0, 0.0, 0.0], size=(64 + 8 * i, 56),
                    focal_px=90.0, dist=DIST) for i, a in enumerate((0.3, 1.9, 4.0))]
    each = [rasterize_silhouette(V, F, c) for c in cams]
    for got in (rasterize_silhouettes(V, F, cams), rasterize_silhouettes(V, F, cams, cull_back_faces=True)):
        for a, b in zip(got, each):
            np.testing.assert_array_equal(a, b)
    # in place, ORed into what is already set
    out = [np.zeros((c.height, c.width), bool) for c in cams]
    out[1][0, 0] = True
    got = rasterize_silhouettes(V, F, cams, out=out)
    assert np.shares_memory(got[1], out[1]) and got[1][0, 0]
    np.testing.assert_array_equal(got[0], each[0])
    with pytest.raises(ValueError, match=r"one image per camera \(3\)"):
        rasterize_silhouettes(V, F, cams, out=out[:2])
    with pytest.raises(ValueError, match=r"out\[2\] must be a writeable"):
        rasterize_silhouettes(V, F, cams, out=[out[0], out[1], np.zeros((3, 3), bool)])

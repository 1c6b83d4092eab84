"""Tests of toolkit.freeview: view-dependent projective texturing (ULR blending)."""

from __future__ import annotations

import numpy as np
import pytest

from toolkit.camera import look_at
from toolkit.freeview import ViewTexturer, render_free_view, rgba_image, to_camera_colors
from toolkit.freeview.kernels import _depth_aware_sample
from toolkit.image_quality import psnr
from toolkit.mesh import icosphere
from toolkit.render import raycasting_scene


def solid_texture(X):
    """A view-independent colour field on the surface (0..255)."""
    return 127.5 + 100 * np.stack([np.sin(12 * X[:, 0]), np.sin(10 * X[:, 1] + 1), np.cos(14 * X[:, 2])], 1)


def exact_image(V, F, cam):
    """The true image of the textured mesh: ray-cast, colour = solid_texture at the hit."""
    import open3d as o3d

    o, d = cam.rays(cam.pixel_grid())
    hit = raycasting_scene(V, F).cast_rays(o3d.core.Tensor(np.hstack([o, d]).astype(np.float32)))
    t = hit["t_hit"].numpy()
    ok = np.isfinite(t)
    img = np.zeros((len(o), 3))
    img[ok] = solid_texture(o[ok] + d[ok] * t[ok, None])
    return img.reshape(cam.height, cam.width, 3), ok.reshape(cam.height, cam.width)


@pytest.fixture(scope="module")
def scene():
    V1, F1 = icosphere(4, radius=0.3, centre=(0, 0, 1))
    V2, F2 = icosphere(3, radius=0.12, centre=(0.0, -0.45, 1.0))  # an occluder beside it
    V, F = np.vstack([V1, V2]), np.vstack([F1, F2 + len(V1)])
    S = 128
    cams = [look_at(f"c{i}", [3 * np.cos(a), 3 * np.sin(a), 1.5], [0, 0, 1], size=(S, S), focal_px=250)
            for i, a in enumerate(np.linspace(0, 2 * np.pi, 8, endpoint=False))]
    shots = [exact_image(V, F, c) for c in cams]
    return V, F, cams, [s[0] for s in shots], [s[1] for s in shots]


def test_a_view_between_cameras_matches_the_true_image(scene):
    V, F, cams, images, masks = scene
    a = np.pi / 8
    view = look_at("v", [3 * np.cos(a), 3 * np.sin(a), 1.2], [0, 0, 1], size=(128, 128), focal_px=250)
    r = render_free_view(V, F, cams, images, view, masks=masks)
    gt, gm = exact_image(V, F, view)
    cover = r.alpha >= 0.5
    assert (cover == gm).mean() > 0.999
    assert psnr(r.rgb[gm], gt[gm]) > 30.0


def test_a_view_that_is_an_input_camera_reproduces_its_image(scene):
    V, F, cams, images, masks = scene
    r = ViewTexturer(V, F, cams, images, masks=masks).render(cams[2])
    m = masks[2]
    assert psnr(r.rgb[m], images[2][m]) > 50.0
    assert np.all(r.cameras_used[m] >= 1)


def test_supersampled_alpha_is_fractional_at_the_rim_only(scene):
    V, F, cams, images, masks = scene
    r = ViewTexturer(V, F, cams, images, edge_supersample=1).render(cams[0], supersample=2)
    assert set(np.unique(r.alpha)) <= {0.0, 0.25, 0.5, 0.75, 1.0}
    inner = r.alpha == 1.0
    assert inner.sum() > 0.8 * (r.alpha > 0).sum()


def test_outline_pixels_alone_are_supersampled(scene):
    V, F, cams, images, masks = scene
    a = np.pi / 8
    view = look_at("v", [3 * np.cos(a), 3 * np.sin(a), 1.2], [0, 0, 1], size=(128, 128), focal_px=250)
    edge = ViewTexturer(V, F, cams, images, masks=masks).render(view)  # edge_supersample 3
    full = ViewTexturer(V, F, cams, images, masks=masks, edge_supersample=1).render(view, supersample=3)
    binary = ViewTexturer(V, F, cams, images, masks=masks, edge_supersample=1).render(view)
    assert set(np.unique(binary.alpha)) == {0.0, 1.0}
    frac = (edge.alpha > 0) & (edge.alpha < 1)
    assert frac.sum() > 50 and np.allclose(edge.alpha * 9, np.rint(edge.alpha * 9), atol=1e-4)
    # the same coverage as supersampling every pixel 3 x 3, and the same colours inside
    assert np.abs(edge.alpha - full.alpha).max() < 1e-4
    import cv2

    inner = cv2.erode(binary.alpha.astype(np.uint8), np.ones((3, 3), np.uint8)) > 0
    same = np.abs(edge.rgb - binary.rgb).max(axis=2) < 1e-3  # unseen holes inpainted from their rims differ
    assert inner.sum() > 1000 and same[inner].mean() > 0.99


def test_ulr_weights_by_hand():
    tx = object.__new__(ViewTexturer)
    tx.k = 2
    pen = np.array([[0.1, 0.2, 0.4, np.inf]])
    w = ViewTexturer._blend(tx, pen, np.ones_like(pen))
    # threshold = the third smallest penalty (0.4): w ~ (1 - p / 0.4) / p = 7.5, 2.5, 0, 0
    np.testing.assert_allclose(w, [[0.75, 0.25, 0.0, 0.0]], atol=1e-5)
    # with the rim ramp at 0 for the best camera, the second takes all
    w = ViewTexturer._blend(tx, pen, np.array([[0.0, 1.0, 1.0, 1.0]]))
    np.testing.assert_allclose(w, [[0.0, 1.0, 0.0, 0.0]], atol=1e-5)
    # every visible camera at a rim: the ramp is dropped rather than leaving a hole
    w = ViewTexturer._blend(tx, pen, np.zeros_like(pen))
    np.testing.assert_allclose(w, [[0.75, 0.25, 0.0, 0.0]], atol=1e-5)


def test_depth_aware_sample_ignores_the_occluders_pixels():
    depth = np.array([[2.0, 2.0], [1.0, 2.0]])  # the bottom-left pixel is an occluder
    image = np.array([[[10.0], [10.0]], [[200.0], [10.0]]])
    col, support = _depth_aware_sample(image, depth, np.array([[0.5, 0.5]]), np.array([2.0]), np.array([0.01]))
    np.testing.assert_allclose(col, [[10.0]])
    np.testing.assert_allclose(support, [0.75])
    # a point at the occluder's depth sees only the occluder's pixel
    col, support = _depth_aware_sample(image, depth, np.array([[0.5, 0.5]]), np.array([1.0]), np.array([0.01]))
    np.testing.assert_allclose(col, [[200.0]])


def test_color_transform_round_trip():
    from dataclasses import replace

    cam = look_at("c", [3, 0, 1], [0, 0, 1], size=(8, 8), focal_px=10)
    A = np.array([[1.1, 0.05, 0.0, 3.0], [0.0, 0.9, 0.1, -2.0], [0.02, 0.0, 1.2, 1.0]])
    cam = replace(cam, color_transform=A)
    rgb = np.random.default_rng(0).uniform(30, 220, (8, 8, 3))
    cam_rgb = to_camera_colors(rgb, cam)
    # apply_color_transform rounds to 8 bits
    np.testing.assert_allclose(cam.apply_color_transform(cam_rgb), rgb, atol=0.51)


def test_rgba_image_and_bad_input(scene):
    V, F, cams, images, masks = scene
    r = ViewTexturer(V, F, cams[:2], images[:2], edge_supersample=1).render(cams[0])
    rgba = rgba_image(r)
    assert rgba.dtype == np.uint8 and rgba.shape == (128, 128, 4)
    assert set(np.unique(rgba[..., 3])) <= {0, 255}
    with pytest.raises(ValueError, match="one image per camera"):
        ViewTexturer(V, F, cams[:2], images[:1])
    with pytest.raises(ValueError, match="must be 128x128 px"):
        ViewTexturer(V, F, cams[:1], [np.zeros((10, 10, 3))])
    with pytest.raises(ValueError, match="k must be >= 1"):
        ViewTexturer(V, F, cams[:1], images[:1], k=0)
    with pytest.raises(ValueError, match="edge_supersample must be >= 1"):
        ViewTexturer(V, F, cams[:1], images[:1], edge_supersample=0)


def test_a_view_that_misses_the_mesh_is_empty(scene):
    V, F, cams, images, masks = scene
    away = look_at("away", [3, 0, 1], [6, 0, 1], size=(32, 32), focal_px=30)
    r = ViewTexturer(V, F, cams, images).render(away)
    assert r.alpha.max() == 0 and r.rgb.max() == 0


def _main_sphere_resized(V, radius):
    """The scene's vertices with the main sphere (radius 0.3 m) at ``radius``."""
    out = V.copy()
    centre = np.array([0.0, 0.0, 1.0])
    big = np.linalg.norm(V - centre, axis=1) < 0.31
    out[big] = centre + (V[big] - centre) * (radius / 0.3)
    return out


def _between_view_and_iou(V, F):
    """A view between two input cameras, its true image and mask, and the IoU of a render's coverage."""
    a = np.pi / 8
    view = look_at("v", [3 * np.cos(a), 3 * np.sin(a), 1.2], [0, 0, 1], size=(128, 128), focal_px=250)
    gt, gm = exact_image(V, F, view)

    def iou(r):
        c = r.alpha > 0.5
        return (c & gm).sum() / (c | gm).sum()

    return view, gt, gm, iou


def test_the_visual_hull_trims_a_mesh_fatter_than_the_person(scene):
    V, F, cams, images, masks = scene
    fat = _main_sphere_resized(V, 0.34)  # 4 cm (about 3 px) too fat
    view, _, _, iou = _between_view_and_iou(V, F)
    plain = ViewTexturer(fat, F, cams, images, masks=masks, hull_px=None).render(view)
    trimmed = ViewTexturer(fat, F, cams, images, masks=masks).render(view)
    assert iou(plain) < 0.9
    assert iou(trimmed) > iou(plain) + 0.05
    # without silhouettes there is nothing to trim by
    assert np.array_equal(ViewTexturer(fat, F, cams, images).render(view).alpha, plain.alpha)


def test_cached_view_rays_give_the_same_render(scene):
    from toolkit.freeview import ViewRays

    V, F, cams, images, masks = scene
    tx = ViewTexturer(V, F, cams, images, masks=masks)
    view = look_at("v", [2.5, 1.0, 1.3], [0, 0, 1], size=(96, 80), focal_px=200)
    a = tx.render(view)
    b = tx.render(view, rays=ViewRays(view))
    np.testing.assert_allclose(a.rgb, b.rgb, atol=1e-3)
    assert np.array_equal(a.alpha, b.alpha)
    with pytest.raises(ValueError, match="rays must be those of the view"):
        tx.render(view, rays=ViewRays(cams[0]))


def test_depth_maps_made_beforehand_give_the_same_render(scene):
    from toolkit.render import SilhouetteRenderer

    V, F, cams, images, masks = scene
    view = look_at("v", [2.5, 1.0, 1.3], [0, 0, 1], size=(96, 80), focal_px=200)
    depths = SilhouetteRenderer(cams, precompute=False).rasterize_depth(V, F)
    a = ViewTexturer(V, F, cams, images, masks=masks).render(view)
    b = ViewTexturer(V, F, cams, images, masks=masks, depths=depths).render(view)
    assert all(np.array_equal(x, y) for x, y in zip(a, b))
    with pytest.raises(ValueError, match="depths must hold one depth map per camera"):
        ViewTexturer(V, F, cams, images, masks=masks, depths=depths[:-1])


def test_floating_textures_realign_shifted_input_images(scene):
    """Two input images shifted 2 px apart (a calibration error): the flow alignment of
    the projected textures brings the view between them closer to the truth; with
    registered images it changes the render by little."""
    V, F, cams, _, masks = scene
    import open3d as o3d

    def fine_image(cam):
        o, d = cam.rays(cam.pixel_grid())
        t = raycasting_scene(V, F).cast_rays(o3d.core.Tensor(np.hstack([o, d]).astype(np.float32)))["t_hit"].numpy()
        ok = np.isfinite(t)
        X = o[ok] + d[ok] * t[ok, None]
        img = np.zeros((len(o), 3))
        img[ok] = 127.5 + 90 * np.stack([np.sin(40 * X[:, 0] + 30 * X[:, 2]), np.sin(45 * X[:, 1]),
                                         np.cos(35 * X[:, 2] - 20 * X[:, 0])], 1)
        return img.reshape(cam.height, cam.width, 3), ok.reshape(cam.height, cam.width)

    images = [fine_image(c)[0] for c in cams]
    a = np.pi / 8
    view = look_at("v", [3 * np.cos(a), 3 * np.sin(a), 1.0], [0, 0, 1], size=(128, 128), focal_px=250)
    gt, gm = fine_image(view)
    import cv2

    inner = cv2.erode(gm.astype(np.uint8), np.ones((7, 7), np.uint8)) > 0
    shifted = list(images)
    shifted[0], shifted[1] = np.roll(images[0], 2, axis=1), np.roll(images[1], -2, axis=1)
    kw = dict(masks=masks, k=2)
    plain = ViewTexturer(V, F, cams, shifted, **kw).render(view)
    floated = ViewTexturer(V, F, cams, shifted, float_textures=True, **kw).render(view)
    assert psnr(floated.rgb[inner], gt[inner]) > psnr(plain.rgb[inner], gt[inner]) + 1.0
    # nothing to align: within a small fraction of a dB of the plain blend
    reg = ViewTexturer(V, F, cams, images, **kw).render(view)
    reg_f = ViewTexturer(V, F, cams, images, float_textures=True, **kw).render(view)
    assert abs(psnr(reg_f.rgb[inner], gt[inner]) - psnr(reg.rgb[inner], gt[inner])) < 0.5
    assert np.array_equal(reg_f.alpha, reg.alpha)


def test_floating_textures_bad_options(scene):
    V, F, cams, images, masks = scene
    with pytest.raises(TypeError, match="float_textures"):
        ViewTexturer(V, F, cams, images, float_textures=1)
    with pytest.raises(ValueError, match="float_cameras"):
        ViewTexturer(V, F, cams, images, float_cameras=1)


def test_surface_colors_are_the_surface_texture(scene):
    """The big sphere's vertices textured along their normals (for an atlas): the true
    colour field wherever a camera sees them, and nearly all of them are seen."""
    V, F, cams, images, masks = scene
    n1 = 10 * 4**4 + 2  # the big sphere's vertices
    X, N = V[:n1], (V[:n1] - [0, 0, 1]) / 0.3
    col, seen = ViewTexturer(V, F, cams, images, masks=masks).surface_colors(X, N)
    assert col.shape == (n1, 3) and seen.dtype == bool
    assert seen.mean() > 0.8
    assert psnr(col[seen], solid_texture(X[seen])) > 35.0
    empty, none = ViewTexturer(V, F, cams, images).surface_colors(np.zeros((0, 3)), np.zeros((0, 3)))
    assert empty.shape == (0, 3) and none.shape == (0,)
    with pytest.raises(ValueError, match="N must have the shape of X"):
        ViewTexturer(V, F, cams, images).surface_colors(X, N[:5])


def test_the_view_casts_every_pixel_the_full_cast_hits(scene):
    # the rasterized silhouette and its band hold every pixel centre a ray cast hits,
    # in a distorted view too, and far fewer pixels than the box
    V, F, cams, images, masks = scene
    a = np.pi / 8
    view = look_at("v", [3 * np.cos(a), 3 * np.sin(a), 1.2], [0, 0, 1], size=(128, 128), focal_px=250,
                   dist=[-0.2, 0.05, 0.0, 0.0, 0.0])
    tex = ViewTexturer(V, F, cams, images, masks=masks)
    box = tex._view_box(view)
    pix = tex._view_pixels(view, box)
    _, hit = exact_image(V, F, view)
    cast = np.zeros(hit.size, bool)
    cast[pix] = True
    assert hit.any() and not (hit.ravel() & ~cast).any()
    assert len(pix) < 0.8 * (box[1] - box[0]) * (box[3] - box[2])
    behind = look_at("b", [0.0, 0.0, 1.0], [1.0, 0.0, 1.0], size=(64, 64), focal_px=60)  # inside the sphere
    assert tex._view_pixels(behind, tex._view_box(behind)) is None



def test_compiled_bilinear_sample_is_opencvs_remap():
    """The compiled trim and weights sample as ``cv2.remap`` does, to the bit (the renders
    do not depend on which of the two samples)."""
    import cv2

    from toolkit.freeview.kernels import _bilinear_at, _bilinear_at_loop

    rng = np.random.default_rng(2)
    img = rng.uniform(-20, 40, (30, 20)).astype(np.float32)
    uv = rng.uniform([-2, -2], [22, 32], (5000, 2)).astype(np.float32)  # borders replicated
    flat = np.concatenate([np.zeros(7, np.float32), img.ravel()])  # stored from an offset
    got = np.array([_bilinear_at(flat, 7, 30, 20, u, v) for u, v in uv], np.float32)
    m = uv.reshape(50, 100, 2)
    want = cv2.remap(img, m[..., 0], m[..., 1], cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE).ravel()
    assert np.array_equal(got, want)
    # the plain function (what numba compiles) by hand: a quarter of the way in both axes
    assert _bilinear_at_loop(np.array([0, 4, 8, 12], np.float32), 0, 2, 2, np.float32(0.25),
                             np.float32(0.25)) == np.float32(3.0)


def test_compiled_projection_is_the_vectorised_one():
    from dataclasses import replace

    from toolkit.freeview.kernels import _camera_rows, _project, _project_point

    cams = [look_at("a", [3, 0.5, 1.5], [0, 0, 1], size=(64, 48), focal_px=70),
            replace(look_at("b", [0.2, 3, 1.2], [0, 0, 1], size=(64, 48), focal_px=70),
                    dist=np.array([-0.08, 0.02, 0.001, -0.002, 0.003]))]
    rows = _camera_rows(cams)
    X = np.random.default_rng(3).uniform(-0.5, 0.5, (500, 3)).astype(np.float32) + np.float32([0, 0, 1])
    for i, cam in enumerate(cams):
        uv, z = _project(cam, X)
        got = np.array([_project_point(rows, i, *x) for x in X], np.float32)
        assert np.array_equal(got[:, :2], uv) and np.array_equal(got[:, 2], z)
        np.testing.assert_allclose(uv, cam.project(X.astype(np.float64)), atol=1e-3)


@pytest.mark.parametrize("m", [1, 3, 7, 8, 9, 16, 21])
def test_compiled_row_sum_is_numpys(m):
    from toolkit.freeview.kernels import _pairwise_sum

    a = (np.random.default_rng(m).random((400, m)) ** 3 * 10).astype(np.float32)
    got = np.array([_pairwise_sum(row, 0, m) for row in a], np.float32)
    assert np.array_equal(got, a.sum(axis=1))


def test_renders_do_not_depend_on_threads(scene):
    V, F, cams, images, masks = scene
    view = look_at("v", [3 * np.cos(0.4), 3 * np.sin(0.4), 1.2], [0, 0, 1], size=(96, 96), focal_px=190)
    a = ViewTexturer(V, F, cams, images, masks=masks, threads=1).render(view)
    b = ViewTexturer(V, F, cams, images, masks=masks, threads=2).render(view)
    assert a.alpha.max() == 1.0
    assert all(np.array_equal(x, y) for x, y in zip(a, b))


def test_the_visual_hull_grows_a_mesh_thinner_than_the_person(scene):
    V, F, cams, images, masks = scene
    thin = _main_sphere_resized(V, 0.28)  # 2 cm (about 1.6 px) too thin
    view, gt, gm, iou = _between_view_and_iou(V, F)
    plain = ViewTexturer(thin, F, cams, images, masks=masks, hull_grow_m=0).render(view)
    grown = ViewTexturer(thin, F, cams, images, masks=masks).render(view)
    assert iou(plain) < 0.95
    assert iou(grown) > iou(plain) + 0.02
    added = (grown.alpha >= 1) & (plain.alpha == 0)
    assert added.sum() > 50 and gm[added].mean() > 0.85  # the rest: where the visual hull is looser than the sphere
    assert (grown.cameras_used[added] > 0).all()
    # coloured from the cameras that saw it: closer to the truth than the rendered pixels around
    import cv2

    around = cv2.inpaint(np.clip(np.rint(plain.rgb), 0, 255).astype(np.uint8), added.astype(np.uint8), 3,
                         cv2.INPAINT_TELEA)
    assert psnr(grown.rgb[added], gt[added]) > psnr(around[added].astype(float), gt[added]) + 3.0
    one = ViewTexturer(thin, F, cams, images, masks=masks, threads=1).render(view)
    assert all(np.array_equal(x, y) for x, y in zip(grown, one))
    # a mesh that explains every silhouette has no residual: the render does not change
    exact = ViewTexturer(V, F, cams, images, masks=masks).render(view)
    off = ViewTexturer(V, F, cams, images, masks=masks, hull_grow_m=0).render(view)
    assert all(np.array_equal(x, y) for x, y in zip(exact, off))
    with pytest.raises(ValueError, match="hull_grow_m"):
        ViewTexturer(V, F, cams, images, masks=masks, hull_grow_m=-0.01)

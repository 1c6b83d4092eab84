"""Tests of toolkit.silhouette: XOR energy (Sect. 6), distance fields (Eq. 4), pyramids."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy import ndimage
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from toolkit.camera import look_at
from toolkit.mesh import icosphere
from toolkit.render import rasterize_silhouette, render_silhouette
from toolkit.silhouette import (
    DistanceFields,
    XorEnergy,
    distance_fields,
    mask_pyramid,
    pyramid_size,
    sample_image,
    silhouette_iou,
    silhouette_xor,
    xor_energy,
)

A = np.zeros((4, 5), bool)
A[1:3, 1:4] = True  # 6 px
B = np.zeros((4, 5), bool)
B[1:4, 2:4] = True  # 6 px, 4 shared

masks = arrays(bool, st.tuples(st.integers(1, 9), st.integers(1, 9)))


# -- XOR and IoU ----------------------------------------------------------------------


def test_xor_and_iou_by_hand():
    assert silhouette_xor(A, B) == 4  # 2 only in A, 2 only in B
    assert silhouette_xor(A, A) == 0
    assert silhouette_iou(A, B) == pytest.approx(4 / 8)
    assert silhouette_iou(A, A) == 1.0
    assert silhouette_iou(A, ~A) == 0.0
    assert silhouette_iou(np.zeros((3, 3), bool), np.zeros((3, 3), bool)) == 1.0
    none = np.zeros((0, 0), bool)
    assert silhouette_xor(none, none) == 0 and silhouette_iou(none, none) == 1.0


def test_uint8_masks_read_as_person_above_127():
    img = np.where(B, 255, 0).astype(np.uint8)
    img[0, 0] = 127  # background
    assert silhouette_xor(A, img) == 4
    assert silhouette_xor(np.where(A, 200, 3).astype(np.uint8), B) == 4


def test_xor_energy_sums_cameras():
    e = xor_energy([A, A, np.ones((2, 2), bool)], [B, A, np.zeros((2, 2), bool)])
    assert isinstance(e, XorEnergy)
    assert e.total == 8
    np.testing.assert_array_equal(e.per_camera, [4, 0, 4])
    assert e.per_camera.dtype == np.int64
    empty = xor_energy([], [])
    assert empty.total == 0 and empty.per_camera.shape == (0,)


@settings(max_examples=40, deadline=None)
@given(masks, st.data())
def test_xor_invariants(a, data):
    b = data.draw(arrays(bool, a.shape))
    c = data.draw(arrays(bool, a.shape))
    assert silhouette_xor(a, b) == silhouette_xor(b, a)
    assert silhouette_xor(a, c) <= silhouette_xor(a, b) + silhouette_xor(b, c)  # a metric
    assert silhouette_xor(a, b) == (a | b).sum() - (a & b).sum()
    iou = silhouette_iou(a, b)
    assert 0.0 <= iou <= 1.0 and (iou == 1.0) == (silhouette_xor(a, b) == 0)


def test_xor_energy_of_rendered_sphere_against_shifted_sphere():
    # two discs of radius rho with centres s apart overlap by the lens area
    V, F = icosphere(4, 0.5)
    cam = look_at("c", [0.0, -3.0, 0.0], [0.0, 0.0, 0.0], size=(120, 120), focal_px=150.0)
    shift = 0.1
    model = render_silhouette(V, F, cam)
    image = render_silhouette(V + [shift, 0, 0], F, cam)
    rho = 150.0 * 0.5 / math.sqrt(9 - 0.25)
    s = 150.0 * shift / 3.0
    lens = 2 * rho**2 * math.acos(s / (2 * rho)) - 0.5 * s * math.sqrt(4 * rho**2 - s**2)
    expected = 2 * (math.pi * rho**2 - lens)
    e = xor_energy([model, rasterize_silhouette(V, F, cam)], [image, image])
    assert e.per_camera[0] == pytest.approx(expected, rel=0.03)
    assert abs(int(e.per_camera[1]) - int(e.per_camera[0])) <= 0.02 * e.per_camera[0]


@pytest.mark.parametrize(
    "call, exc, match",
    [
        (lambda: silhouette_xor(A, B[:3]), ValueError, r"model and image must have the same shape, got \(4, 5\) and \(3, 5\)"),
        (lambda: silhouette_xor(A[0], B), ValueError, "model must be a 2-D"),
        (lambda: silhouette_iou(A, np.zeros((4, 5, 3))), ValueError, "image must be a 2-D"),
        (lambda: silhouette_xor(A, np.full((4, 5), "x")), TypeError, "image must be a bool or uint8 mask"),
        (lambda: xor_energy([A], [A, B]), ValueError, "models and images must have the same length, got 1 and 2"),
        (lambda: xor_energy([A, A], [A, B[:2]]), ValueError, "camera 1: model and image must have the same shape"),
    ],
)
def test_xor_bad_input(call, exc, match):
    with pytest.raises(exc, match=match):
        call()


# -- distance fields ------------------------------------------------------------------


def test_distance_fields_by_hand():
    m = np.zeros((5, 7), bool)
    m[1:4, 1:6] = True
    d = distance_fields(m)
    assert isinstance(d, DistanceFields)
    inner = np.zeros((5, 7))
    inner[1:4, 1:6] = 1.0
    inner[2, 2:5] = 2.0
    np.testing.assert_allclose(d.inner, inner)
    outer = np.ones((5, 7))
    outer[1:4, 1:6] = 0.0
    outer[[0, 0, 4, 4], [0, 6, 0, 6]] = math.sqrt(2)
    np.testing.assert_allclose(d.outer, outer, rtol=1e-6)
    assert d.inner.dtype == np.float64 and d.outer.dtype == np.float64


def test_distance_fields_exact_euclidean_to_single_pixel():
    m = np.zeros((9, 11), bool)
    m[4, 5] = True
    v, u = np.mgrid[0:9, 0:11]
    expected = np.hypot(u - 5, v - 4)
    d = distance_fields(m)
    np.testing.assert_allclose(d.outer, expected, rtol=1e-5)
    np.testing.assert_array_equal(d.inner, np.where(m, 1.0, 0.0))


@settings(max_examples=30, deadline=None)
@given(masks)
def test_distance_field_invariants(m):
    d = distance_fields(m)
    assert (d.inner[~m] == 0).all() and (d.outer[m] == 0).all()
    if m.any() and (~m).any():
        assert (d.inner[m] >= 1).all() and (d.outer[~m] >= 1).all()
        assert np.isfinite(d.inner).all() and np.isfinite(d.outer).all()
    # complement swaps the fields
    dc = distance_fields(~m)
    np.testing.assert_array_equal(dc.inner, d.outer)
    np.testing.assert_array_equal(dc.outer, d.inner)


def test_distance_fields_of_empty_and_full_masks():
    d = distance_fields(np.zeros((3, 4), bool))
    assert not d.inner.any() and np.isinf(d.outer).all()
    d = distance_fields(np.ones((3, 4), bool))
    assert np.isinf(d.inner).all() and not d.outer.any()
    with pytest.raises(ValueError, match="mask must be a 2-D"):
        distance_fields(np.zeros(5, bool))


# -- sub-pixel lookup -----------------------------------------------------------------


def test_sample_image_bilinear_by_hand():
    f = np.arange(12.0).reshape(3, 4)  # value = 4 v + u
    uv = [[0, 0], [1.5, 0.5], [2.25, 1.75], [3, 2]]
    np.testing.assert_allclose(sample_image(f, uv), [0.0, 3.5, 9.25, 11.0])
    # a linear field is reproduced exactly anywhere inside
    rng = np.random.default_rng(3)
    p = rng.uniform([0, 0], [3, 2], size=(50, 2))
    np.testing.assert_allclose(sample_image(f, p), 4 * p[:, 1] + p[:, 0])


def test_sample_image_outside_and_channels():
    f = np.arange(12.0).reshape(3, 4)
    uv = [[-3.0, 0.0], [3.4, 0.0], [10.0, 1.0], [-0.4, 2.0]]
    np.testing.assert_allclose(sample_image(f, uv), [0.0, 3.0, 7.0, 8.0])  # clamped to the border
    np.testing.assert_allclose(sample_image(f, uv, outside=-1.0), [-1.0, 3.0, -1.0, 8.0])
    rgb = np.dstack([f, 2 * f, 3 * f]).astype(np.uint8)
    out = sample_image(rgb, [[1.5, 0.5]])
    assert out.shape == (1, 3) and out.dtype == np.float64
    np.testing.assert_allclose(out, [[3.5, 7.0, 10.5]])
    assert sample_image(f, np.zeros((0, 2))).shape == (0,)


def test_sample_distance_field_at_projected_points():
    m = np.zeros((20, 20), bool)
    m[5:15, 5:15] = True
    d = distance_fields(m)
    # halfway between inner-rim pixel (u = 5, value 1) and its neighbour (u = 6, value 2)
    assert sample_image(d.inner, [[5.5, 9.0]])[0] == pytest.approx(1.5)
    assert sample_image(d.outer, [[2.0, 9.0]])[0] == pytest.approx(3.0)


def test_sample_image_bad_input():
    f = np.zeros((3, 4))
    with pytest.raises(ValueError, match=r"uv must have shape \(k, 2\)"):
        sample_image(f, [[1.0, 2.0, 3.0]])
    with pytest.raises(ValueError, match="uv must be finite"):
        sample_image(f, [[np.nan, 1.0]])
    with pytest.raises(ValueError, match=r"field must have shape \(h, w\) or \(h, w, c\)"):
        sample_image(np.zeros(5), [[0.0, 0.0]])
    with pytest.raises(ValueError, match=r"field must have shape"):
        sample_image(np.zeros((0, 4)), [[0.0, 0.0]])
    with pytest.raises(TypeError, match="field must be a real numeric image"):
        sample_image(np.zeros((3, 4), bool), [[0.0, 0.0]])


# -- pyramids -------------------------------------------------------------------------


def test_mask_pyramid_by_hand():
    m = np.zeros((8, 8), bool)
    m[2:6, 2:6] = True  # a 2 x 2 block of coarse pixels at level 1
    m[0, 7] = True  # a lone fine pixel: a quarter of a coarse pixel, dropped
    lv = mask_pyramid(m, 3)
    assert [x.shape for x in lv] == [(8, 8), (4, 4), (2, 2)]
    np.testing.assert_array_equal(lv[0], m)
    expected1 = np.zeros((4, 4), bool)
    expected1[1:3, 1:3] = True
    np.testing.assert_array_equal(lv[1], expected1)
    # Level 2: the block is a quarter of each 4 x 4 coarse pixel, around its corner.
    np.testing.assert_array_equal(lv[2], np.zeros((2, 2), bool))
    full = np.ones((8, 8), bool)
    assert all(x.all() for x in mask_pyramid(full, 3))
    # One coarse pixel's worth (2 x 2 fine pixels on its centre) survives.
    one = np.zeros((8, 8), bool)
    one[2:4, 4:6] = True
    assert np.flatnonzero(mask_pyramid(one, 2)[1]).tolist() == [1 * 4 + 2]


def test_coarse_mask_of_slanted_edges_agrees_with_the_coarse_render():
    # A rotated square rendered at full size, then reduced, against the same square
    # rendered through the scaled camera: the edges agree to within a pixel's worth.
    cam = look_at("c", [0.0, -3.0, 0.0], [0, 0, 0], size=(256, 256), focal_px=300.0)
    a = np.deg2rad(20.0)
    corners = [(np.cos(a + k * np.pi / 2), np.sin(a + k * np.pi / 2)) for k in range(4)]
    V = np.array([[0.5 * x, 0.0, 0.5 * z] for x, z in corners])
    F = np.array([[0, 1, 2], [0, 2, 3]])
    full = rasterize_silhouette(V, F, cam)
    for i, m in enumerate(mask_pyramid(full, 3)[1:], start=1):
        coarse = rasterize_silhouette(V, F, cam.scaled(0.5**i))
        outline = int((coarse & ~ndimage.binary_erosion(coarse)).sum())
        assert int((m ^ coarse).sum()) < 0.1 * outline
        # and no bias: as many pixels gained as lost, within a few
        assert abs(int((m & ~coarse).sum()) - int((coarse & ~m).sum())) <= 0.05 * outline + 2


@pytest.mark.parametrize("size", [(1004, 1004), (640, 479), (7, 3)])
def test_pyramid_sizes_match_scaled_cameras(size):
    cam = look_at("c", [0, -3, 1], [0, 0, 1], size=size, focal_px=500.0)
    lv = mask_pyramid(np.zeros(size[::-1], bool), 5)
    for i, m in enumerate(lv):
        sc = cam.scaled(0.5**i)
        assert pyramid_size(size, i) == sc.size
        assert m.shape == (sc.height, sc.width)


def test_coarse_mask_matches_render_through_scaled_camera():
    V, F = icosphere(3, 0.5)
    cam = look_at("c", [0.3, -3.0, 0.2], [0, 0, 0], size=(128, 96), focal_px=150.0)
    full = render_silhouette(V, F, cam)
    for i, m in enumerate(mask_pyramid(full, 3)):
        coarse = render_silhouette(V, F, cam.scaled(0.5**i))
        assert silhouette_iou(m, coarse) > 0.95


def test_mask_pyramid_bad_input():
    with pytest.raises(ValueError, match="levels must be >= 1"):
        mask_pyramid(A, 0)
    with pytest.raises(TypeError, match="levels must be an integer"):
        mask_pyramid(A, 2.0)
    with pytest.raises(ValueError, match="mask must not be empty"):
        mask_pyramid(np.zeros((0, 3), bool), 2)
    with pytest.raises(ValueError, match="size must be positive"):
        pyramid_size((0, 3), 1)
    with pytest.raises(ValueError, match="level must be >= 0"):
        pyramid_size((4, 3), -1)


def test_mask_at_points_sees_and_hits():
    from toolkit.camera import look_at
    from toolkit.silhouette import mask_at_points

    cam = look_at("c", (0.0, -3.0, 1.0), (0.0, 0.0, 1.0), size=(40, 30), focal_px=40.0)
    mask = np.zeros((30, 40), bool)
    mask[:, 20:] = True  # the right half of the image
    X = np.array([[0.5, 0.0, 1.0], [-0.5, 0.0, 1.0], [0.0, -6.0, 1.0], [30.0, 0.0, 1.0]])
    seen, hit = mask_at_points(mask, cam, X)
    assert seen.tolist() == [True, True, False, False]  # behind the camera; outside the image
    assert hit.tolist() == [True, False, False, False]

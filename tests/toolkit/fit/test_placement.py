"""Tests of toolkit.fit.placement: visual hull carving and actor placement in the init frames."""

import cv2
import numpy as np
import pytest

from studiocap.simulate.rig import studio_rig
from toolkit.camera import look_at
from toolkit.fit.placement import locate_actor, visual_hull


def box_corners(lo, hi):
    lo, hi = np.asarray(lo, float), np.asarray(hi, float)
    return np.array([[x, y, z] for x in (lo[0], hi[0]) for y in (lo[1], hi[1]) for z in (lo[2], hi[2])])


def boxes_masks(boxes, cameras):
    """Exact silhouettes of a union of convex boxes (each projects to the hull of its corners)."""
    out = []
    for c in cameras:
        m = np.zeros((c.height, c.width), np.uint8)
        for corners in boxes:
            uv = c.project(corners)
            hull = cv2.convexHull(np.round(uv).astype(np.int32))
            cv2.fillConvexPoly(m, hull, 255)
        out.append(m)
    return out


def toy_actor(position, yaw):
    """A crude actor in the init pose: torso, legs, head and two arms raised along its left-right axis."""
    R = np.array([[np.cos(yaw), -np.sin(yaw), 0], [np.sin(yaw), np.cos(yaw), 0], [0, 0, 1]])
    parts = [
        ((-0.18, -0.1, 0.9), (0.18, 0.1, 1.5)),   # torso
        ((-0.17, -0.08, 0.0), (-0.03, 0.08, 0.9)),  # legs
        ((0.03, -0.08, 0.0), (0.17, 0.08, 0.9)),
        ((-0.1, -0.1, 1.52), (0.1, 0.1, 1.75)),   # head
        ((0.18, -0.05, 1.3), (0.85, 0.05, 1.42)),  # right arm along +x (actor's right at yaw 0)
        ((-0.85, -0.05, 1.3), (-0.18, 0.05, 1.42)),
    ]
    return [box_corners(lo, hi) @ R.T + np.asarray(position) for lo, hi in parts]


@pytest.fixture(scope="module")
def cameras():
    return list(studio_rig(size=(160, 160)))


def test_hull_of_one_box_contains_it_and_is_bounded(cameras):
    corners = box_corners((-0.2, -0.2, 0.5), (0.2, 0.2, 1.0))
    hull = visual_hull(boxes_masks([corners], cameras), cameras, voxel_size=0.05)
    P = hull.points
    # Every voxel centre strictly inside the box survives carving (silhouettes are exact
    # up to pixel rounding, and a margin of one voxel absorbs it).
    grid = np.stack(np.meshgrid(*[np.arange(-2 + 0.025, 2, 0.05)] * 2, np.arange(0.025, 2.4, 0.05), indexing="ij"), -1).reshape(-1, 3)
    inner = grid[np.all((grid > [-0.15, -0.15, 0.55]) & (grid < [0.15, 0.15, 0.95]), axis=1)]
    found = {tuple(np.round(p, 4)) for p in P}
    assert all(tuple(np.round(p, 4)) in found for p in inner)
    # ... and eight views carve it close to the box (corners of the visual hull stick out a little).
    assert P.min(axis=0) == pytest.approx([-0.2, -0.2, 0.5], abs=0.15)
    assert P.max(axis=0) == pytest.approx([0.2, 0.2, 1.0], abs=0.15)
    assert hull.voxel_size == 0.05


def test_empty_masks_give_an_empty_hull(cameras):
    masks = [np.zeros((c.height, c.width), bool) for c in cameras]
    assert len(visual_hull(masks, cameras, voxel_size=0.1).points) == 0
    with pytest.raises(ValueError, match="no actor found"):
        locate_actor(masks, cameras, voxel_size=0.1)


@pytest.mark.parametrize("position, yaw", [((0.0, 0.0), 0.0), ((0.5, -0.3), 0.7), ((-0.4, 0.6), -2.0)])
def test_locate_actor_finds_position_axis_and_facings(cameras, position, yaw):
    pos = np.array([position[0], position[1], 0.0])
    masks = boxes_masks(toy_actor(pos, yaw), cameras)
    place = locate_actor(masks, cameras, voxel_size=0.04)
    assert np.linalg.norm(place.position - pos) < 0.05
    assert place.position[2] == 0.0
    assert place.height_m == pytest.approx(1.75, abs=0.08)
    right = np.array([np.cos(yaw), np.sin(yaw), 0.0])
    assert abs(place.right_axis @ right) > np.cos(np.radians(5))
    assert place.right_axis[2] == 0.0
    # One of the two candidate yaws is the true one (mod 2 pi), the other is opposite.
    d = np.angle(np.exp(1j * (place.yaw_candidates - yaw)))
    assert min(abs(d)) < np.radians(5)
    c0, c1 = place.yaw_candidates
    assert abs(np.angle(np.exp(1j * (c0 - c1)))) == pytest.approx(np.pi)
    assert np.all(np.abs(place.yaw_candidates) <= np.pi)


def test_a_point_outside_some_images_is_carved_only_by_the_views_that_see_it():
    # Two cameras; the second one sees nothing of the volume's far corner: it does not veto it.
    a = look_at("a", (0, -4, 1), (0, 0, 1), size=(64, 64), focal_px=40.0)
    b = look_at("b", (4, 0, 1), (0, 0, 1), size=(64, 64), focal_px=40.0)
    full = [np.ones((64, 64), bool), np.ones((64, 64), bool)]
    P = visual_hull(full, [a, b], voxel_size=0.2).points
    assert len(P) > 0
    only_one = visual_hull(full, [a, b], voxel_size=0.2, min_views=3).points
    assert len(only_one) == 0


@pytest.mark.parametrize(
    "kwargs, err, match",
    [
        (dict(voxel_size=0.0), ValueError, "voxel_size must be > 0"),
        (dict(volume=[(0, 0, 0), (0, 1, 1)]), ValueError, "volume must be"),
        (dict(volume=[(0, 0, 0)]), ValueError, r"volume must have shape \(2, 3\)"),
        (dict(min_views=0), ValueError, "min_views must be >= 1"),
    ],
)
def test_visual_hull_bad_input(cameras, kwargs, err, match):
    masks = [np.zeros((c.height, c.width), bool) for c in cameras]
    with pytest.raises(err, match=match):
        visual_hull(masks, cameras, **kwargs)


def test_visual_hull_checks_masks_against_cameras(cameras):
    with pytest.raises(ValueError, match="same length"):
        visual_hull([np.zeros((160, 160), bool)], cameras)
    with pytest.raises(ValueError, match=r"masks\[0\] must have shape \(160, 160\)"):
        visual_hull([np.zeros((10, 10), bool)] * len(cameras), cameras)
    with pytest.raises(TypeError, match="Camera objects"):
        visual_hull([np.zeros((160, 160), bool)], ["c0"])
    with pytest.raises(ValueError, match="upper_body"):
        locate_actor(boxes_masks(toy_actor((0, 0, 0), 0.0), cameras), cameras, voxel_size=0.1, upper_body=(0.9, 0.6))

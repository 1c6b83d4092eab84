"""Tests of toolkit.fit.energy: EF (silhouette XOR) over a pyramid, smoothed variant, partial rendering."""

import numpy as np
import pytest

from toolkit.camera import look_at
from toolkit.fit.energy import SilhouetteEnergy, smooth_weights
from toolkit.render import rasterize_silhouette


@pytest.fixture(scope="module")
def camera():
    # 64 x 64 px, looking down -Y at the origin from 4 m; f = 64 px: 1 px = 1/16 m at the origin.
    return look_at("c0", (0.0, -4.0, 0.0), (0.0, 0.0, 0.0), size=(64, 64), focal_px=64.0)


def square(half, centre=(0.0, 0.0)):
    """A square of half-size ``half`` [m] facing the camera, in the plane y = 0."""
    cx, cz = centre
    V = np.array([[cx - half, 0, cz - half], [cx + half, 0, cz - half], [cx + half, 0, cz + half], [cx - half, 0, cz + half]], float)
    F = np.array([[0, 1, 2], [0, 2, 3]])
    return V, F


def test_hand_worked_xor_of_two_squares(camera):
    # Image silhouette: a 0.5 m square = 8 x 8 px; model: the same square shifted by 2 px
    # sideways: XOR = 2 columns * 8 rows on each side = 32 px.
    V, F = square(0.25)
    target = rasterize_silhouette(V, F, camera)
    assert target.sum() == 64
    E = SilhouetteEnergy([target], [camera], levels=1)
    assert E.xor(V, F).total == 0
    Vs = V + [2 / 16, 0, 0]
    e = E.xor(Vs, F)
    assert e.total == 32
    np.testing.assert_array_equal(e.per_camera, [32])
    assert E.value(Vs, F) == 32.0
    assert E.iou(V, F)[0] == 1.0
    assert E.iou(Vs, F)[0] == pytest.approx(48 / 80)


def test_empty_model_costs_the_whole_silhouette(camera):
    V, F = square(0.25)
    E = SilhouetteEnergy([rasterize_silhouette(V, F, camera)], [camera], levels=1)
    assert E.xor(np.zeros((0, 3)), np.zeros((0, 3), int)).total == 64


def test_partial_rendering_with_a_base_equals_the_whole(camera):
    Va, Fa = square(0.2, (-0.5, 0.0))
    Vb, Fb = square(0.2, (0.5, 0.3))
    V = np.vstack([Va, Vb])
    F = np.vstack([Fa, Fb + 4])
    target = rasterize_silhouette(*square(0.3), camera)
    E = SilhouetteEnergy([target], [camera], levels=2)
    for lev in (0, 1):
        base = E.render(Va, Fa, level=lev)
        assert E.xor(Vb, Fb, level=lev, base=base).total == E.xor(V, F, level=lev).total
        assert E.smooth(Vb, Fb, level=lev, base=base) == pytest.approx(E.smooth(V, F, level=lev))


def test_pyramid_levels_and_cameras(camera):
    V, F = square(0.25)
    E = SilhouetteEnergy([rasterize_silhouette(V, F, camera)], [camera], levels=5, coarsest_px=16)
    # 64 -> 32 -> 16; 8 would be below coarsest_px.
    assert E.n_levels == 3
    assert [E.level(i).cameras[0].size for i in range(3)] == [(64, 64), (32, 32), (16, 16)]
    assert E.level(1).masks[0].sum() == 16  # 8 x 8 px square -> 4 x 4 at half resolution
    assert E.xor(V, F, level=2).total == 0
    assert E.pixel_size_m((0, 0, 0), level=0) == pytest.approx(4 / 64)
    assert E.pixel_size_m((0, 0, 0), level=1) == pytest.approx(4 / 32)
    with pytest.raises(ValueError, match="level must be <= 2"):
        E.level(3)


def test_smooth_weights_hand_worked():
    m = np.zeros((1, 5), bool)
    m[0, 1:3] = True
    w, off = smooth_weights(m)
    # background: 1 + distance to the nearest person pixel; person: -(1 + distance to background).
    np.testing.assert_allclose(w[0], [2, -2, -2, 2, 3])
    assert off == 4.0
    # The smoothed energy of the exact silhouette is 0, of an empty model the offset.
    assert off + w[m].sum() == 0.0
    assert smooth_weights(np.zeros((3, 3), bool))[1] == 0.0


def test_smooth_energy_grows_with_the_offset_and_is_zero_at_the_fit(camera):
    V, F = square(0.25)
    E = SilhouetteEnergy([rasterize_silhouette(V, F, camera)], [camera], levels=1)
    vals = [E.smooth(V + [k / 16, 0, 0], F) for k in range(8)]
    assert vals[0] == 0.0
    assert all(b > a for a, b in zip(vals, vals[1:]))
    # The plain XOR saturates once the squares no longer overlap (k >= 8 px); the smoothed one does not.
    assert E.xor(V + [10 / 16, 0, 0], F).total == E.xor(V + [14 / 16, 0, 0], F).total == 128
    assert E.smooth(V + [14 / 16, 0, 0], F) > E.smooth(V + [10 / 16, 0, 0], F)


def test_bad_input(camera):
    V, F = square(0.25)
    target = rasterize_silhouette(V, F, camera)
    with pytest.raises(ValueError, match="same length"):
        SilhouetteEnergy([target, target], [camera])
    with pytest.raises(ValueError, match="cameras must not be empty"):
        SilhouetteEnergy([], [])
    with pytest.raises(TypeError, match="Camera objects"):
        SilhouetteEnergy([target], ["c0"])
    with pytest.raises(ValueError, match=r"masks\[0\] must have shape \(64, 64\)"):
        SilhouetteEnergy([np.zeros((10, 10), bool)], [camera])
    with pytest.raises(ValueError, match="levels must be >= 1"):
        SilhouetteEnergy([target], [camera], levels=0)
    E = SilhouetteEnergy([target], [camera], levels=1)
    with pytest.raises(ValueError, match="base must hold one mask per camera"):
        E.xor(V, F, base=[target, target])
    with pytest.raises(ValueError, match=r"base\[0\] must have the level's image shape \(64, 64\)"):
        E.xor(V, F, base=[np.zeros((32, 32), bool)])
    with pytest.raises(ValueError, match="behind every camera"):
        E.pixel_size_m((0, -10, 0))


def test_outline_px_hand_worked(camera):
    # The 8 x 8 px square: its outline (pixels with a 4-neighbour outside) is the
    # square minus its 6 x 6 interior = 28 px; at level 1 (4 x 4 px) 16 - 4 = 12 px.
    V, F = square(0.25)
    E = SilhouetteEnergy([rasterize_silhouette(V, F, camera)] * 2, [camera, camera], levels=2)
    assert E.outline_px(0) == 2 * 28
    assert E.outline_px(1) == 2 * 12


def test_closed_meshes_rendered_front_faces_only_give_the_same_energy():
    # The body model's segments are closed and wound outwards: filling the faces towards
    # the camera alone (closed=True, what the pipeline uses) gives the same silhouettes,
    # for the whole body and for a moving limb ORed into the rest.
    from toolkit.body.model import BodyModel, BodyShape
    from toolkit.fit.blocks import SegmentSplit, moved_segments

    model = BodyModel(resolution=8)
    shape = BodyShape.identity()
    pose = model.rest_pose(shape)
    pose[[6, 9, 20]] = [0.4, -0.7, 0.9]  # bend a few joints so that limbs overlap the trunk
    body = model.evaluate(shape, pose)
    cams = [look_at(f"c{i}", (3 * np.cos(a), 3 * np.sin(a), 1.2), (0.0, 0.0, 0.9), size=(80, 80), focal_px=90.0)
            for i, a in enumerate((0.2, 1.8, 3.3))]
    target = [rasterize_silhouette(body.V + [0.02, 0.0, 0.0], body.F, c) for c in cams]
    open_, closed = (SilhouetteEnergy(target, cams, levels=2, closed=c) for c in (False, True))
    segs = moved_segments(("elbow_l",))
    split = SegmentSplit(model.faces, model.vertex_segment, segs)
    for lev in (0, 1):
        assert closed.xor(body.V, body.F, level=lev).total == open_.xor(body.V, body.F, level=lev).total > 0
        for a, b in zip(closed.render(body.V, body.F, level=lev), open_.render(body.V, body.F, level=lev)):
            np.testing.assert_array_equal(a, b)
        base = closed.render(body.V, split.faces_fixed, level=lev)
        part = model.evaluate(shape, pose, segments=segs)
        assert closed.xor(part.V, part.F, level=lev, base=base).total == open_.xor(body.V, body.F, level=lev).total

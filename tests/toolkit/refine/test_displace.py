"""Tests of toolkit.refine.displace (Sect. 7.2, Eqs. 3-5)."""

import numpy as np
import pytest

from toolkit.camera import look_at
from toolkit.mesh import icosphere, per_vertex_normals, vertex_distortion
from toolkit.refine.displace import (
    DisplacementWeights,
    SeedEnergy,
    rim_cameras,
    seed_displacements,
    signed_distance,
)
from toolkit.scene import StudioRenderer
from toolkit.silhouette import DistanceFields, distance_fields

C0 = np.array([0.0, 0.0, 1.0])


def bump_scene(subdivisions=4, size=128, height=0.02):
    """A textured 0.4 m sphere with a smooth bump, rendered from 8 cameras; the STC surface is the bare sphere."""
    V0, F = icosphere(subdivisions, radius=0.4, centre=tuple(C0))
    N0 = per_vertex_normals(V0, F)
    axis = np.array([1.0, 0.3, 0.2]) / np.linalg.norm([1.0, 0.3, 0.2])
    arc = 0.4 * np.arccos(np.clip((V0 - C0) @ axis / 0.4, -1, 1))
    bump = height * np.exp(-(arc**2) / (2 * 0.06**2))
    Vt = V0 + bump[:, None] * N0
    cams = []
    for i in range(8):
        a = 2 * np.pi * i / 8
        eye = np.array([2.2 * np.cos(a), 2.2 * np.sin(a), 1.0 + 0.7 * (-1) ** i])
        cams.append(look_at(f"c{i}", eye, C0, size=(size, size), focal_px=1.5 * size))

    def albedo(p, f):
        s = 0.5 + 0.45 * np.sin(40 * p[:, 0] + 3 * np.sin(25 * p[:, 2])) * np.cos(35 * p[:, 1] + 30 * p[:, 2])
        return np.stack([s, 0.3 + 0.4 * (1 - s), 0.5 + 0 * s], axis=1)

    R = StudioRenderer(cams).render(Vt, F, albedo=albedo, attributes=V0)
    imgs = [np.clip(r.radiance + 0.5, 0, 255).astype(np.uint8) for r in R]
    masks = [r.mask for r in R]
    return dict(V0=V0, F=F, N0=N0, bump=bump, Vt=Vt, cams=cams, imgs=imgs, masks=masks)


@pytest.fixture(scope="module")
def scene():
    return bump_scene()


def flat_fan():
    """A hexagonal fan in z = 0 around vertex 0, seen from 1 m above by a camera looking down."""
    ang = np.arange(6) * np.pi / 3
    V = np.vstack([[0.0, 0.0, 0.0], np.c_[0.1 * np.cos(ang), 0.1 * np.sin(ang), np.zeros(6)]])
    F = np.array([[0, 1 + i, 1 + (i + 1) % 6] for i in range(6)])
    cam = look_at("top", [0.0, 0.0, 1.0], [0.0, 0.0, 0.0], size=(41, 41), focal_px=100.0, up=(0.0, 1.0, 0.0))
    return V, F, cam


def test_energy_terms_by_hand_on_a_flat_fan():
    V, F, cam = flat_fan()
    img = np.full((41, 41, 3), 120, np.uint8)
    u = np.arange(41, dtype=float)
    outer = np.tile(u, (41, 1))  # a ramp: outer(u, v) = u
    fields = [DistanceFields(inner=np.zeros((41, 41)), outer=outer)]
    w = DisplacementWeights(color=1.0, silhouette=2.0, inner=0.0, outer=1.0, distortion=3.0, visibility=5.0, color_undefined=7.0)
    E = SeedEnergy(V, F, [0], [img], [cam], fields, weights=w, max_displacement_m=0.05)
    r = np.array([0.0, 0.02, -0.04])
    t = E.evaluate(r, which=[0, 0, 0])
    # vertex 0 projects to the image centre u = 20 whatever its height (it moves along the
    # view axis); the field is read less one pixel (FIELD_DEADBAND_PX: the outline is known to a pixel)
    np.testing.assert_allclose(t.silhouette, [19.0, 19.0, 19.0], atol=1e-9)
    # the regular fan is 6 equilateral triangles: kappa 0 flat; lifted by h each triangle has
    # sides a = 0.1, b = c = sqrt(0.01 + h^2), area A = a / 2 * sqrt(b^2 - a^2 / 4)
    def kappa(h):
        b2 = 0.01 + h**2
        A = 0.05 * np.sqrt(b2 - 0.0025)
        return (0.01 + 2 * b2) / (4 * np.sqrt(3) * A) - 1

    np.testing.assert_allclose(t.distortion, [0.0, kappa(0.02), kappa(0.04)], atol=1e-9)
    np.testing.assert_allclose(t.distortion[0], vertex_distortion(V, F)[0], atol=1e-12)
    # one camera: E_I undefined (NaN), replaced by color_undefined; the camera keeps seeing the vertex
    assert np.all(np.isnan(t.color))
    np.testing.assert_array_equal(t.n_visible, [1, 1, 1])
    np.testing.assert_array_equal(t.visibility_change, [0, 0, 0])
    np.testing.assert_allclose(t.total, 7.0 + 2.0 * 19.0 + 3.0 * t.distortion)


def test_color_term_two_cameras_by_hand():
    V, F, cam = flat_fan()
    cam2 = look_at("top2", [0.3, 0.0, 1.0], [0.0, 0.0, 0.0], size=(41, 41), focal_px=100.0, up=(0.0, 1.0, 0.0))
    imgs = [np.full((41, 41, 3), (100, 50, 0), np.uint8), np.full((41, 41, 3), (110, 50, 6), np.uint8)]
    fields = [DistanceFields(np.zeros((41, 41)), np.zeros((41, 41)))] * 2
    E = SeedEnergy(V, F, [0], imgs, [cam, cam2], fields)
    t = E.evaluate([0.01])
    np.testing.assert_allclose(t.color, [25.0 + 9.0])  # deviations (5, 0, 3) from the mean
    assert t.n_visible[0] == 2


def test_visibility_change_when_pushed_through_a_camera_horizon():
    # a half fan (3 triangles on the +y side of vertex 0, vertex 0 on the open border):
    # pushing vertex 0 down tilts its moved normal towards -y, away from a camera low on
    # the +y side, which then loses it
    ang = np.arange(4) * np.pi / 3
    V = np.vstack([[0.0, 0.0, 0.0], np.c_[0.1 * np.cos(ang), 0.1 * np.sin(ang), np.zeros(4)]])
    F = np.array([[0, 1, 2], [0, 2, 3], [0, 3, 4]])
    top = look_at("top", [0.0, 0.0, 1.0], [0.0, 0.0, 0.0], size=(41, 41), focal_px=100.0, up=(0.0, 1.0, 0.0))
    low = look_at("low", [0.0, 1.0, 0.1], [0.0, 0.0, 0.0], size=(41, 41), focal_px=50.0)
    fields = [DistanceFields(np.zeros((41, 41)), np.zeros((41, 41)))] * 2
    imgs = [np.zeros((41, 41, 3), np.uint8)] * 2
    E = SeedEnergy(V, F, [0], imgs, [top, low], fields, max_displacement_m=0.2, min_view_cos=0.0)
    t = E.evaluate([0.0, 0.01, -0.15], which=[0, 0, 0])
    np.testing.assert_array_equal(t.n_visible, [2, 2, 1])
    np.testing.assert_array_equal(t.visibility_change, [0, 0, 1])
    w = E.weights
    # E_P enters the total with w_P: remove the other terms and compare
    rest = w.color * np.where(np.isnan(t.color), w.color_undefined, t.color) + w.silhouette * t.silhouette + w.distortion * t.distortion
    np.testing.assert_allclose(t.total - rest, [0.0, 0.0, w.visibility])


def test_seeds_recover_the_bump(scene):
    s = scene
    fields = [distance_fields(m) for m in s["masks"]]
    top = np.argsort(s["bump"])[::-1][:6]  # the vertices at the bump's crest (~2 cm)
    res = seed_displacements(s["V0"], s["F"], np.sort(top), s["imgs"], s["cams"], fields)
    truth = s["bump"][np.sort(top)]
    # a textured surface has other, false colour matches within the search range: most
    # seeds, not all, find the true one
    # (a pixel is 11 mm at the sphere: the silhouette term is good to about half of one)
    assert np.count_nonzero(np.abs(res.r - truth) < 0.006) >= 5
    assert np.median(np.abs(res.r - truth)) < 0.005
    assert np.all(res.energy <= res.energy_zero + 1e-9)
    assert res.n_evaluations > 2
    # where the surface is already right, r = 0 (or very near) is kept
    flat = np.sort(np.argsort(s["bump"])[:6])
    res0 = seed_displacements(s["V0"], s["F"], flat, s["imgs"], s["cams"], fields)
    assert np.median(np.abs(res0.r)) < 0.004


def test_polish_never_worse_than_scan(scene):
    s = scene
    fields = [distance_fields(m) for m in s["masks"]]
    seeds = np.sort(np.argsort(s["bump"])[::-1][:20])
    a = seed_displacements(s["V0"], s["F"], seeds, s["imgs"], s["cams"], fields, polish=False)
    b = seed_displacements(s["V0"], s["F"], seeds, s["imgs"], s["cams"], fields, polish=True)
    assert np.all(b.energy <= a.energy + 1e-9)
    step = 2 * 0.03 / 12
    assert np.all(np.abs(b.r - a.r) <= step + 1e-12)
    assert np.all(np.abs(b.r) <= 0.03 + 1e-12)


def test_no_seeds():
    V, F, cam = flat_fan()
    fields = [DistanceFields(np.zeros((41, 41)), np.zeros((41, 41)))]
    res = seed_displacements(V, F, np.zeros(0, int), [np.zeros((41, 41, 3), np.uint8)], [cam], fields)
    assert res.r.shape == (0,) and res.n_evaluations == 0


@pytest.mark.parametrize(
    "kwargs, match",
    [
        (dict(seeds=[0, 0]), "seeds must not repeat"),
        (dict(seeds=[9]), r"seeds must lie in \[0, 7\)"),
        (dict(images=[]), r"images must hold one image per camera \(1\), got 0"),
        (dict(images=[np.zeros((40, 41, 3), np.uint8)]), r"images\[0\] must have shape \(41, 41, 3\)"),
        (dict(fields=[]), r"fields must hold one \(inner, outer\) pair per camera"),
        (dict(fields=[DistanceFields(np.zeros((4, 4)), np.zeros((4, 4)))]), r"fields\[0\] must be an \(inner, outer\) pair"),
        (dict(cameras=["top"]), "cameras must hold Camera objects"),
        (dict(weights=dict(color=1.0)), "weights must be a DisplacementWeights"),
        (dict(weights=DisplacementWeights(color=-1.0)), "weights.color must be >= 0"),
        (dict(max_displacement_m=0.0), "max_displacement_m must be > 0"),
        (dict(min_view_cos=1.0), r"min_view_cos must lie in \[-1, 1\)"),
        (dict(occlusion=np.ones((1, 7))), r"occlusion must be a \(1, 7\) bool array"),
    ],
)
def test_bad_input(kwargs, match):
    V, F, cam = flat_fan()
    args = dict(seeds=[0], images=[np.zeros((41, 41, 3), np.uint8)], cameras=[cam], fields=[DistanceFields(np.zeros((41, 41)), np.zeros((41, 41)))])
    args.update(kwargs)
    pos = [args.pop(k) for k in ("seeds", "images", "cameras", "fields")]
    with pytest.raises((ValueError, TypeError), match=match):
        SeedEnergy(V, F, *pos, **args)


def test_seed_displacements_bad_options():
    V, F, cam = flat_fan()
    args = ([0], [np.zeros((41, 41, 3), np.uint8)], [cam], [DistanceFields(np.zeros((41, 41)), np.zeros((41, 41)))])
    with pytest.raises(ValueError, match="n_scan must be >= 2"):
        seed_displacements(V, F, *args, n_scan=1)
    with pytest.raises(ValueError, match="max_polish_evaluations must be >= 1"):
        seed_displacements(V, F, *args, max_polish_evaluations=0)
    E = SeedEnergy(V, F, *args)
    with pytest.raises(ValueError, match=r"which must lie in \[0, 1\)"):
        E.evaluate([0.0], which=[1])
    with pytest.raises(ValueError, match=r"r must have shape \(1,\)"):
        E.evaluate([0.0, 0.1])


def test_stencil_window():
    V, F, cam = flat_fan()
    cam2 = look_at("top2", [0.3, 0.0, 1.0], [0.0, 0.0, 0.0], size=(41, 41), focal_px=100.0, up=(0.0, 1.0, 0.0))
    fields = [DistanceFields(np.zeros((41, 41)), np.zeros((41, 41)))] * 2
    flat = [np.full((41, 41, 3), (100, 50, 0), np.uint8), np.full((41, 41, 3), (110, 50, 6), np.uint8)]
    # constant images: every stencil point sees the same colours, E_I as without the stencil
    a = SeedEnergy(V, F, [0], flat, [cam, cam2], fields).evaluate([0.01]).color
    b = SeedEnergy(V, F, [0], flat, [cam, cam2], fields, stencil_radius_m=0.02).evaluate([0.01]).color
    np.testing.assert_allclose(b, a)
    # a ramp image seen identically by two copies of one camera: 0 everywhere on the window
    u = np.tile(np.arange(41, dtype=float) * 6, (41, 1))
    ramp = np.stack([u, u, u], axis=2).astype(np.uint8)
    c = SeedEnergy(V, F, [0], [ramp, ramp], [cam, cam], fields, stencil_radius_m=0.02).evaluate([0.0]).color
    np.testing.assert_allclose(c, 0.0, atol=1e-9)
    # ... and not 0 when the second camera sees a shifted ramp, for the window as for the vertex
    shifted = np.roll(ramp, 3, axis=1)
    d = SeedEnergy(V, F, [0], [ramp, shifted], [cam, cam], fields, stencil_radius_m=0.02).evaluate([0.0]).color
    assert d[0] > 100
    with pytest.raises(ValueError, match="stencil_radius_m must be >= 0"):
        SeedEnergy(V, F, [0], flat, [cam, cam2], fields, stencil_radius_m=-0.01)
    with pytest.raises(ValueError, match="stencil_points must be >= 3"):
        SeedEnergy(V, F, [0], flat, [cam, cam2], fields, stencil_radius_m=0.01, stencil_points=2)


# -- the rim term E_R ---------------------------------------------------------------


def test_signed_distance_by_hand():
    # three person columns, three background columns: pixel-centre distances to the
    # other class are 3 2 1 | 1 2 3, signed negative inside
    mask = np.zeros((3, 6), bool)
    mask[:, :3] = True
    sd = signed_distance(distance_fields(mask))
    np.testing.assert_allclose(sd, np.tile([-3.0, -2.0, -1.0, 1.0, 2.0, 3.0], (3, 1)))
    # the bilinear zero crossing is the outline midway between the pixel centres
    from toolkit.silhouette import sample_image

    np.testing.assert_allclose(sample_image(sd, [[2.5, 1.0], [2.25, 1.0]]), [0.0, -0.5])
    # flipping the mask flips the sign (a symmetry of the definition)
    np.testing.assert_allclose(signed_distance(distance_fields(~mask)), -sd)
    # no outline: the infinite distances are clipped to h + w
    full = signed_distance(distance_fields(np.ones((3, 6), bool)))
    np.testing.assert_array_equal(full, -9.0)
    with pytest.raises(ValueError, match="fields must be an"):
        signed_distance((np.zeros((3, 6)),))
    with pytest.raises(ValueError, match="fields must be two"):
        signed_distance((np.zeros((3, 6)), np.zeros((3, 5))))


def side_fan():
    """The flat fan with a top camera (normal +z: not a rim view) and a side camera at
    (1, 0, 0) (grazing the fan: a rim view) whose signed distance is a ramp in the rows:
    the seed at height r [m] projects to row 20 - 100 r, where it reads 100 r + 0.5 px."""
    V, F, top = flat_fan()
    side = look_at("side", [1.0, 0.0, 0.0], [0.0, 0.0, 0.0], size=(41, 41), focal_px=100.0)
    ramp = np.tile((20.0 - np.arange(41.0))[:, None] + 0.5, (1, 41))
    fields = [DistanceFields(np.zeros((41, 41)), np.zeros((41, 41))),
              DistanceFields(inner=np.maximum(-ramp, 0.0), outer=np.maximum(ramp, 0.0))]
    imgs = [np.full((41, 41, 3), 100, np.uint8)] * 2
    return V, F, [top, side], fields, imgs


def test_rim_cameras_by_hand():
    _, _, cams, fields, _ = side_fan()
    sdfs = [signed_distance(f) for f in fields]
    P = np.zeros((3, 3))
    normals = np.array([[0.0, 0.0, 1.0], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0]])
    occ = np.array([[True, True, True], [True, True, False]])
    rc = rim_cameras(P, normals, cams, sdfs, occ)
    # point 0: grazing in the side camera (cos 0), facing the top one; point 1 faces the
    # side camera (cos 1) and grazes the top one; point 2 is hidden from the side camera
    np.testing.assert_array_equal(rc.rim, [[False, True, False], [True, False, False]])
    np.testing.assert_allclose(rc.distance_px[1], [0.5, 0.5, 0.5])
    np.testing.assert_array_equal(rc.target_px, 0.0)
    # the target is the surface's own signed distance; a point far from that outline
    # (here 6 px, beyond rim_max_px) is not on the rim in that view
    model = [np.zeros((41, 41)), np.full((41, 41), 0.3)]
    rc2 = rim_cameras(P, normals, cams, sdfs, occ, model_sdfs=model)
    np.testing.assert_allclose(rc2.target_px[1], 0.3)
    np.testing.assert_array_equal(rc2.rim, rc.rim)
    far = rim_cameras(P, normals, cams, sdfs, occ, model_sdfs=[np.zeros((41, 41)), np.full((41, 41), -6.0)])
    assert not far.rim[1].any()
    assert not rim_cameras(P, normals, cams, sdfs, occ, rim_max_px=0.4).rim[1].any()  # 0.5 px off
    assert not rim_cameras(P, normals, cams, sdfs, occ, rim_cos=0.0).rim.any()
    # empty input
    e = rim_cameras(np.zeros((0, 3)), np.zeros((0, 3)), cams, sdfs, np.zeros((2, 0), bool))
    assert e.rim.shape == (2, 0) and e.distance_px.shape == (2, 0)


@pytest.mark.parametrize(
    "kwargs, match",
    [
        (dict(rim_cos=1.5), r"rim_cos must lie in \[0, 1\]"),
        (dict(rim_max_px=0.0), "rim_max_px must be > 0"),
        (dict(occlusion=np.ones((2, 2), bool)), r"occlusion must be a \(2, 3\) bool array"),
        (dict(sdfs=[np.zeros((41, 41))]), r"sdfs must hold one field per camera \(2\)"),
        (dict(model_sdfs=[np.zeros((41, 41))]), r"model_sdfs must hold one field per camera \(2\)"),
        (dict(normals=np.zeros((2, 3))), "normals"),
    ],
)
def test_rim_cameras_bad_input(kwargs, match):
    _, _, cams, fields, _ = side_fan()
    args = dict(P=np.zeros((3, 3)), normals=np.tile([0.0, 0.0, 1.0], (3, 1)), cameras=cams,
                sdfs=[signed_distance(f) for f in fields], occlusion=np.ones((2, 3), bool))
    args.update(kwargs)
    pos = [args.pop(k) for k in ("P", "normals", "cameras", "sdfs", "occlusion")]
    with pytest.raises(ValueError, match=match):
        rim_cameras(*pos, **args)


def test_rim_term_by_hand():
    V, F, cams, fields, imgs = side_fan()
    occ = np.ones((2, len(V)), bool)
    w = DisplacementWeights(color=0.0, silhouette=0.0, distortion=0.0, visibility=0.0, rim=2.0)
    zero = [DistanceFields(np.zeros((41, 41)), np.zeros((41, 41)))] * 2  # the seed on its own outline
    E = SeedEnergy(V, F, [0], imgs, cams, fields, occlusion=occ, weights=w, max_displacement_m=0.02, model_fields=zero)
    np.testing.assert_array_equal(E.rim_cameras, [[False], [True]])
    t = E.evaluate([0.0, 0.01, -0.005], which=[0, 0, 0])
    # E_R = (100 r + 0.5)^2 from the side camera alone; the top camera is no rim view
    np.testing.assert_allclose(t.rim, [0.25, 2.25, 0.0], atol=1e-9)
    np.testing.assert_allclose(t.total, 2.0 * t.rim, atol=1e-9)
    # against the surface's own outline (0.3 px outside it here): E_R = (100 r + 0.2)^2
    model = [DistanceFields(np.zeros((41, 41)), np.zeros((41, 41))), DistanceFields(np.zeros((41, 41)), np.full((41, 41), 0.3))]
    t2 = SeedEnergy(V, F, [0], imgs, cams, fields, occlusion=occ, weights=w, max_displacement_m=0.02,
                    model_fields=model).evaluate([0.0, -0.002], which=[0, 0])
    np.testing.assert_allclose(t2.rim, [0.04, 0.0], atol=1e-9)
    # the search finds the outline: r = -5 mm
    res = seed_displacements(V, F, [0], imgs, cams, fields, occlusion=occ, weights=w, max_displacement_m=0.02, n_scan=41,
                             model_fields=zero)
    np.testing.assert_allclose(res.r, [-0.005], atol=2e-4)
    np.testing.assert_array_equal(res.n_rim_cameras, [1])
    # without the surface's own outline there is no rim term
    E_none = SeedEnergy(V, F, [0], imgs, cams, fields, occlusion=occ, weights=w)
    assert not E_none.rim_cameras.any()
    np.testing.assert_array_equal(E_none.evaluate([0.01]).rim, 0.0)
    # w_R = 0 (the paper's Eq. 3) ignores the outline
    w0 = w._replace(rim=0.0)
    np.testing.assert_allclose(SeedEnergy(V, F, [0], imgs, cams, fields, occlusion=occ, weights=w0, model_fields=zero).evaluate([0.01]).total, 0.0)
    with pytest.raises(ValueError, match=r"model_fields must hold one \(inner, outer\) pair per camera \(2\)"):
        SeedEnergy(V, F, [0], imgs, cams, fields, occlusion=occ, model_fields=model[:1])
    with pytest.raises(ValueError, match="weights.rim must be >= 0"):
        SeedEnergy(V, F, [0], imgs, cams, fields, occlusion=occ, weights=w._replace(rim=-1.0))

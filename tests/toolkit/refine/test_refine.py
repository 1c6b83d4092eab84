"""Tests of toolkit.refine.refine (Sect. 7: refine_surface, refine_sequence) and the pictures."""

import sys
from pathlib import Path

import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).parent))
from test_displace import bump_scene

from toolkit.consistency import color_consistency, inconsistent_vertices
from toolkit.mesh import per_vertex_normals
from toolkit.refine import (
    DisplacementWeights,
    consistency_pictures,
    refine_sequence,
    refine_surface,
    render_vertex_colors,
    surface_pictures,
)
from toolkit.render import vertex_visibility
from toolkit.temporal import gaussian_filter_time

T_LOD = 15.0  # this synthetic scene: E_I ~ 1 on the true surface, 50-200 on the bump
# Sect. 7 as the paper writes it: colour classification only, no rim term, M = 0.1 N seeds,
# E_I per pixel.
# The bump scene's silhouettes come from a perfect sphere fit; the rim options are tested
# on their own below (test_rim_*).
PAPER = dict(t_rim_px=np.inf, accept_rim=False, seed_fraction=0.1, stencil_radius_m=0.0, weights=DisplacementWeights(rim=0.0))


@pytest.fixture(scope="module")
def scene():
    return bump_scene()


@pytest.fixture(scope="module")
def refined(scene):
    s = scene
    return refine_surface(s["V0"], s["F"], s["imgs"], s["cams"], s["masks"], t_lod=T_LOD, **PAPER, rng=0)


def errors(s, d):
    inb = s["bump"] > 0.005
    before = np.abs(s["bump"])
    after = np.abs(s["bump"] - d)
    return before[inb].mean(), after[inb].mean(), before[~inb].mean(), after[~inb].mean()


def test_moves_the_surface_towards_the_bump(scene, refined):
    s, res = scene, refined
    b_in, a_in, b_out, a_out = errors(s, res.displacement)
    assert a_in < 0.6 * b_in  # at least 40 % of the bump recovered
    assert a_out < b_out + 0.0005  # elsewhere essentially untouched (< 0.5 mm on average)
    # the refined positions are the input moved along the normals by the displacements
    np.testing.assert_allclose(res.V, s["V0"] + res.displacement[:, None] * per_vertex_normals(s["V0"], s["F"]), atol=1e-12)
    # the bump's crest moved outwards
    crest = s["bump"] > 0.015
    assert np.mean(res.displacement[crest]) > 0.008


def test_classification_regions_and_seeds(scene, refined):
    s, res = scene, refined
    n = len(s["V0"])
    assert res.inconsistent.shape == (n,) and res.labels.shape == (n,)
    np.testing.assert_array_equal(res.inconsistent, inconsistent_vertices(res.stats["energy"], T_LOD))
    # patches are inconsistent vertices; untouched vertices outside them
    assert np.all(res.inconsistent[res.labels >= 0])
    np.testing.assert_array_equal(res.displacement[res.labels < 0], 0.0)
    k = res.stats["n_patches"]
    assert k >= 1 and set(np.unique(res.labels[res.labels >= 0])) == set(range(k))
    # M = max(1, round(0.1 N)) seeds per patch, each inside its patch
    seeds = res.stats["seeds"]
    for p in range(k):
        members = np.flatnonzero(res.labels == p)
        assert np.count_nonzero(np.isin(seeds, members)) == max(1, int(round(0.1 * len(members))))
    assert res.stats["n_seeds"] == len(seeds) == len(res.stats["seed_r"])
    assert res.stats["seed_energy_after"] <= res.stats["seed_energy_before"]
    assert set(res.stats["timings_s"]) >= {"consistency", "regions", "seed_displacements", "laplace", "total"}


def test_energy_is_that_of_color_consistency(scene, refined):
    s = scene
    N = per_vertex_normals(s["V0"], s["F"])
    vis = vertex_visibility(s["V0"], s["F"], s["cams"], normals=N)
    for i, c in enumerate(s["cams"]):
        to_c = c.centre - s["V0"]
        vis[i] &= np.einsum("ij,ij->i", N, to_c) > 0.3 * np.linalg.norm(to_c, axis=1)
    e = color_consistency(s["V0"], s["imgs"], s["cams"], vis).energy
    np.testing.assert_allclose(refined.stats["energy"], e, equal_nan=True)


def test_seeded_and_reproducible(scene, refined):
    s = scene
    again = refine_surface(s["V0"], s["F"], s["imgs"], s["cams"], s["masks"], t_lod=T_LOD, **PAPER, rng=0)
    np.testing.assert_array_equal(again.displacement, refined.displacement)
    other = refine_surface(s["V0"], s["F"], s["imgs"], s["cams"], s["masks"], t_lod=T_LOD, **PAPER, rng=1, polish=False)
    assert not np.array_equal(other.stats["seeds"], refined.stats["seeds"])


def test_high_threshold_changes_nothing(scene):
    s = scene
    res = refine_surface(s["V0"], s["F"], s["imgs"], s["cams"], s["masks"], t_lod=1e9, rng=0, **PAPER)
    assert res.stats["n_patches"] == 0 and res.stats["n_seeds"] == 0
    np.testing.assert_array_equal(res.V, s["V0"])
    assert np.all(res.labels == -1)


def test_per_segment_patches_do_not_cross(scene):
    s = scene
    seg = (s["V0"][:, 1] > 0.0).astype(np.int64)  # split the bump region in two segments
    res = refine_surface(s["V0"], s["F"], s["imgs"], s["cams"], s["masks"], t_lod=T_LOD, **PAPER, vertex_segment=seg, rng=0, polish=False)
    for p in range(res.stats["n_patches"]):
        assert len(np.unique(seg[res.labels == p])) == 1
    whole = refine_surface(s["V0"], s["F"], s["imgs"], s["cams"], s["masks"], t_lod=T_LOD, **PAPER, rng=0, polish=False)
    assert res.stats["n_patches"] > whole.stats["n_patches"]  # the bump's patch is cut by the segment border


def test_sequence_filters_displacements(scene):
    s = scene
    V = np.stack([s["V0"], s["V0"]])
    res = refine_sequence(V, s["F"], [s["imgs"]] * 2, s["cams"], [s["masks"]] * 2, sigma_frames=1.0, t_lod=T_LOD, **PAPER, rng=0, polish=False)
    assert res.V.shape == V.shape and res.displacement.shape == (2, len(s["V0"]))
    np.testing.assert_allclose(res.displacement, gaussian_filter_time(res.raw_displacement, sigma_frames=1.0))
    np.testing.assert_array_equal(res.raw_displacement[0], res.frames[0].displacement)
    N = per_vertex_normals(s["V0"], s["F"])
    np.testing.assert_allclose(res.V[1], s["V0"] + res.displacement[1][:, None] * N, atol=1e-12)
    # different seeds in the two frames (one generator), so the filter changed something
    assert not np.array_equal(res.raw_displacement[0], res.raw_displacement[1])
    assert np.abs(res.displacement - res.raw_displacement).max() > 0
    flat = refine_sequence(V, s["F"], [s["imgs"]] * 2, s["cams"], [s["masks"]] * 2, sigma_frames=0.0, t_lod=T_LOD, **PAPER, rng=0, polish=False)
    np.testing.assert_array_equal(flat.displacement, flat.raw_displacement)


def test_sequence_with_one_generator_per_frame(scene):
    # frame t draws from its own generator, as the pipeline's default_rng([seed, frame])
    s = scene
    V = np.stack([s["V0"], s["V0"]])
    gens = [np.random.default_rng([0, f]) for f in (0, 1)]
    res = refine_sequence(V, s["F"], [s["imgs"]] * 2, s["cams"], [s["masks"]] * 2, sigma_frames=0.0, t_lod=T_LOD, **PAPER,
                          rng=gens, polish=False)
    alone = refine_surface(s["V0"], s["F"], s["imgs"], s["cams"], s["masks"], t_lod=T_LOD, **PAPER,
                           rng=np.random.default_rng([0, 1]), polish=False)
    np.testing.assert_array_equal(res.raw_displacement[1], alone.displacement)


def test_pictures(scene, refined):
    s = scene
    cam = s["cams"][0]
    pics = consistency_pictures(s["V0"], s["F"], refined.stats["energy"], cam, t_lods=[5.0, 15.0, 100.0], crop_margin_px=None)
    assert len(pics) == 3 and all(p.shape == (cam.height, cam.width, 3) and p.dtype == np.uint8 for p in pics)
    # more black (inconsistent) pixels at a lower threshold, red where consistent
    black = [np.count_nonzero(p.sum(axis=2) == 0) for p in pics]
    assert black[0] > black[1] > black[2] >= 0
    red = pics[2][..., 0].astype(int) - pics[2][..., 1]
    assert np.count_nonzero(red > 60) > 100
    before, after = surface_pictures(s["V0"], refined.V, s["F"], cam, target=s["Vt"], crop_margin_px=None)
    assert before.shape == after.shape == (cam.height, cam.width, 3)
    assert np.any(before != after)
    # cropped to the sphere (about 2 x 0.4 / 2.2 * 192 = 70 px across) plus the margin
    cropped = consistency_pictures(s["V0"], s["F"], refined.stats["energy"], cam, t_lods=[15.0], crop_margin_px=4)[0]
    assert 60 < cropped.shape[0] < 100 and 60 < cropped.shape[1] < 100
    np.testing.assert_array_equal(np.sort(cropped.reshape(-1, 3), axis=0)[-1], np.sort(pics[1].reshape(-1, 3), axis=0)[-1])
    with pytest.raises(ValueError, match="t_lods must not be empty"):
        consistency_pictures(s["V0"], s["F"], refined.stats["energy"], cam, t_lods=[])
    with pytest.raises(TypeError, match="camera must be a Camera"):
        consistency_pictures(s["V0"], s["F"], refined.stats["energy"], "c0")
    with pytest.raises(ValueError, match=r"colors must lie in \[0, 1\]"):
        render_vertex_colors(s["V0"], s["F"], np.full((len(s["V0"]), 3), 2.0), [cam])


@pytest.mark.parametrize(
    "kwargs, match",
    [
        (dict(images="few"), r"images must hold one image per camera \(8\)"),
        (dict(masks="few"), r"masks must hold one mask per camera \(8\)"),
        (dict(masks="small"), r"masks\[0\] must have shape \(128, 128\)"),
        (dict(seed_fraction=1.5), "seed_fraction must be <= 1"),
        (dict(seed_fraction=0.0), "seed_fraction must be > 0"),
        (dict(t_lod=-1.0), "t_lod must be >= 0"),
        (dict(min_region_size=0), "min_region_size must be >= 1"),
        (dict(t_rim_px=-1.0), "t_rim_px must be >= 0"),
        (dict(min_gain=-1.0), "min_gain must be >= 0"),
        (dict(rim_cos=2.0), r"rim_cos must lie in \[0, 1\]"),
        (dict(weights=(1.0, 2.0)), "weights must be a DisplacementWeights"),
        (dict(vertex_segment=np.zeros(3, int)), r"vertex_segment must have shape \(2562,\)"),
        (dict(cameras=[]), "cameras must not be empty"),
        (dict(rng="seed"), "rng must be a numpy Generator"),
    ],
)
def test_bad_input(scene, kwargs, match):
    s = scene
    args = dict(images=s["imgs"], cameras=s["cams"], masks=s["masks"])
    if kwargs.get("images") == "few":
        kwargs["images"] = s["imgs"][:3]
    if kwargs.get("masks") == "few":
        kwargs["masks"] = s["masks"][:3]
    if kwargs.get("masks") == "small":
        kwargs["masks"] = [m[:5] for m in s["masks"]]
    args.update(kwargs)
    pos = [args.pop(k) for k in ("images", "cameras", "masks")]
    with pytest.raises((ValueError, TypeError), match=match):
        refine_surface(s["V0"], s["F"], *pos, **args)


def test_sequence_bad_input(scene):
    s = scene
    with pytest.raises(ValueError, match=r"images must hold one list of images per frame \(2\)"):
        refine_sequence(np.stack([s["V0"]] * 2), s["F"], [s["imgs"]], s["cams"], [s["masks"]] * 2)
    with pytest.raises(ValueError, match=r"V_frames must have shape \(k, k, 3\)"):
        refine_sequence(s["V0"], s["F"], [s["imgs"]], s["cams"], [s["masks"]])
    with pytest.raises(ValueError, match="sigma_frames must be >= 0"):
        refine_sequence(np.stack([s["V0"]]), s["F"], [s["imgs"]], s["cams"], [s["masks"]], sigma_frames=-1)
    with pytest.raises(ValueError, match=r"rng must hold one generator per frame \(1\), got 2"):
        refine_sequence(np.stack([s["V0"]]), s["F"], [s["imgs"]], s["cams"], [s["masks"]],
                        rng=[np.random.default_rng(0), np.random.default_rng(1)])
    with pytest.raises(TypeError, match="one numpy Generator per frame"):
        refine_sequence(np.stack([s["V0"]]), s["F"], [s["imgs"]], s["cams"], [s["masks"]], rng=[0])


def test_min_relative_gain_rejects_seeds(scene):
    s = scene
    res = refine_surface(s["V0"], s["F"], s["imgs"], s["cams"], s["masks"], t_lod=T_LOD, **PAPER, rng=0, polish=False, min_relative_gain=0.999)
    assert res.stats["n_seeds"] > 0 and res.stats["n_seeds_accepted"] == 0
    np.testing.assert_allclose(res.displacement, 0.0, atol=1e-12)  # every seed held in place
    assert res.stats["seed_energy_after"] == res.stats["seed_energy_before"]
    with pytest.raises(ValueError, match="min_relative_gain must be < 1"):
        refine_surface(s["V0"], s["F"], s["imgs"], s["cams"], s["masks"], min_relative_gain=1.0)


def test_min_cameras_beyond_the_rig_flags_nothing(scene):
    s = scene
    res = refine_surface(s["V0"], s["F"], s["imgs"], s["cams"], s["masks"], t_lod=T_LOD, **PAPER, rng=0, min_cameras=9)
    assert np.all(np.isnan(res.stats["energy"])) and res.stats["n_inconsistent"] == 0
    np.testing.assert_array_equal(res.V, s["V0"])


# -- the rim term: silhouettes measure the surface where colour cannot ----------------


@pytest.fixture(scope="module")
def shrunken():
    """A plain grey 0.4 m sphere seen by 8 cameras; the surface to refine is 8 mm too small.

    Without texture colour says nothing; only the outlines can."""
    from test_displace import C0

    from toolkit.mesh import icosphere
    from toolkit.scene import StudioRenderer

    s = bump_scene(subdivisions=3, size=96, height=0.0)
    Vt, F = icosphere(3, radius=0.4, centre=tuple(C0))
    V0, _ = icosphere(3, radius=0.392, centre=tuple(C0))
    R = StudioRenderer(s["cams"]).render(Vt, F, albedo=lambda p, f: np.full((len(p), 3), 0.6), attributes=Vt)
    imgs = [np.clip(r.radiance + 0.5, 0, 255).astype(np.uint8) for r in R]
    return dict(V0=V0, Vt=Vt, F=F, cams=s["cams"], imgs=imgs, masks=[r.mask for r in R])


def _radial_error(V):
    from test_displace import C0

    return np.abs(np.linalg.norm(V - C0, axis=1) - 0.4)


def test_rim_term_recovers_a_shrunken_sphere(shrunken):
    s = shrunken
    res = refine_surface(s["V0"], s["F"], s["imgs"], s["cams"], s["masks"], rng=0)
    st = res.stats
    # the colour is consistent everywhere (plain Lambertian sphere); the outline is not
    assert st["n_inconsistent_color"] == 0 and st["n_inconsistent_rim"] > 0
    assert st["n_inconsistent"] == np.count_nonzero(res.inconsistent) >= st["n_inconsistent_rim"]
    moved = res.labels >= 0
    assert moved.mean() > 0.4
    before, after = _radial_error(s["V0"]), _radial_error(res.V)
    np.testing.assert_allclose(before, 0.008, atol=1e-3)  # icosphere vertices lie on the sphere
    assert after[moved].mean() < 0.5 * before[moved].mean()
    # outwards, by about the 8 mm missing (a pixel is 15 mm here)
    assert 0.004 < np.median(res.displacement[moved]) < 0.012
    # every patch vertex is a seed (seed_fraction 1.0 by default)
    np.testing.assert_array_equal(np.sort(st["seeds"]), np.flatnonzero(moved))
    # colour alone (the paper's classification, no rim term) leaves the sphere as it is
    paper = refine_surface(s["V0"], s["F"], s["imgs"], s["cams"], s["masks"], rng=0, **PAPER)
    assert paper.stats["n_patches"] == 0
    np.testing.assert_array_equal(paper.V, s["V0"])


def test_rim_threshold_controls_the_refined_set(shrunken):
    s = shrunken
    lo = refine_surface(s["V0"], s["F"], s["imgs"], s["cams"], s["masks"], rng=0, t_rim_px=0.2, polish=False)
    hi = refine_surface(s["V0"], s["F"], s["imgs"], s["cams"], s["masks"], rng=0, t_rim_px=1e9, polish=False)
    assert lo.stats["n_inconsistent_rim"] > 0 and hi.stats["n_inconsistent_rim"] == 0
    np.testing.assert_array_equal(hi.V, s["V0"])


def test_min_gain_rejects_seeds(scene):
    s = scene
    res = refine_surface(s["V0"], s["F"], s["imgs"], s["cams"], s["masks"], t_lod=T_LOD, **PAPER, rng=0, polish=False, min_gain=1e9)
    assert res.stats["n_seeds"] > 0 and res.stats["n_seeds_accepted"] == 0
    np.testing.assert_allclose(res.displacement, 0.0, atol=1e-12)


def test_defaults_on_the_bump(scene):
    # the defaults (rim term and classification, every patch vertex a seed) recover the
    # bump at least as well as the paper's setting and leave the true sphere alone
    s = scene
    res = refine_surface(s["V0"], s["F"], s["imgs"], s["cams"], s["masks"], t_lod=T_LOD, rng=0)
    b_in, a_in, b_out, a_out = errors(s, res.displacement)
    assert a_in < 0.4 * b_in
    assert a_out < b_out + 0.0005

"""Tests of ingest/background.py: Sect. 4 background subtraction against a clean plate."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from ingest.background import (
    PixelClass,
    background_distortion,
    classify_pixels,
    clean_mask,
    extract_masks,
    median_background,
    subtract_background,
)
from ingest.take import Take, TakeError, TakeWriter
from toolkit.camera import Rig, look_at
from toolkit.mesh import icosphere
from toolkit.scene import Light, StudioRenderer, sensor_image


def iou(a: np.ndarray, b: np.ndarray) -> float:
    return float((a & b).sum() / max((a | b).sum(), 1))


def plate(h: int = 8, w: int = 8, rgb=(120.0, 100.0, 80.0)) -> np.ndarray:
    return np.tile(np.array(rgb, float), (h, w, 1))


# -- the colour model, hand-worked ----------------------------------------------------


def test_background_distortion_exact():
    E = np.array([[[100.0, 0.0, 0.0], [30.0, 40.0, 0.0]]])
    I = np.array([[[50.0, 10.0, 0.0], [60.0, 80.0, 0.0]]])
    t = background_distortion(I, E)
    # pixel 0: alpha = 5000 / 10000 = 0.5, residual (0, 10, 0)
    np.testing.assert_allclose(t.alpha[0, 0], 0.5)
    np.testing.assert_allclose(t.cd[0, 0], 10.0)
    np.testing.assert_allclose(t.diff[0, 0], np.hypot(50, 10))
    # pixel 1: I = 2 E exactly: alpha 2, no chromaticity distortion
    np.testing.assert_allclose(t.alpha[0, 1], 2.0)
    np.testing.assert_allclose(t.cd[0, 1], 0.0, atol=1e-12)
    np.testing.assert_allclose(t.plate_norm[0], [100.0, 50.0])


@settings(max_examples=40, deadline=None)
@given(rgb=st.tuples(*[st.floats(5, 250)] * 3), k=st.floats(0.05, 3.0), perp=st.floats(-20, 20))
def test_distortion_separates_brightness_from_chromaticity(rgb, k, perp):
    E = np.array([[rgb]], float)
    # a direction orthogonal to E: changes chromaticity only
    o = np.cross(E[0, 0], [1.0, 2.0, 3.0])
    o = o / np.linalg.norm(o) if np.linalg.norm(o) > 1e-9 else np.zeros(3)
    t = background_distortion(k * E + perp * o, E)
    assert t.alpha[0, 0] == pytest.approx(k, rel=1e-9, abs=1e-9)
    assert t.cd[0, 0] == pytest.approx(abs(perp) * np.linalg.norm(o), abs=1e-7)


def test_classify_pixels_each_class():
    E = plate(1, 6)
    I = E.copy()
    I[0, 1] *= 0.45  # a cast shadow: darker, same chromaticity
    I[0, 2] *= 1.12  # a highlight
    I[0, 3] *= 0.1  # darker than any shadow: the person (dark clothes)
    I[0, 4] = [60.0, 120.0, 90.0]  # another colour at similar brightness
    I[0, 5] *= 1.8  # far brighter than any highlight
    lab = classify_pixels(I, E, noise_sigma=1.0)
    assert lab.tolist() == [[PixelClass.BACKGROUND, PixelClass.SHADOW, PixelClass.HIGHLIGHT,
                             PixelClass.FOREGROUND, PixelClass.FOREGROUND, PixelClass.FOREGROUND]]


def test_classify_pixels_tolerates_noise_and_uses_plain_difference_on_black():
    rng = np.random.default_rng(0)
    E = plate(64, 64)
    I = E + rng.normal(0, 2.0, E.shape)
    assert (classify_pixels(I, E, noise_sigma=2.0) == PixelClass.BACKGROUND).mean() > 0.999
    black = np.zeros((1, 2, 3))
    I = np.array([[[3.0, 2.0, 1.0], [90.0, 10.0, 10.0]]])
    lab = classify_pixels(I, black, noise_sigma=2.0)
    assert lab.tolist() == [[PixelClass.BACKGROUND, PixelClass.FOREGROUND]]


def test_noise_sigma_map_per_pixel():
    E = plate(1, 2)
    I = E + [[[8.0, -8.0, 8.0], [8.0, -8.0, 8.0]]]
    lab = classify_pixels(I, E, noise_sigma=np.array([[0.5, 5.0]]), chroma_tol=0.0)
    assert lab[0, 0] == PixelClass.FOREGROUND and lab[0, 1] != PixelClass.FOREGROUND


# -- clean-up -------------------------------------------------------------------------


def test_clean_mask_removes_specks_fills_small_holes_keeps_big_ones():
    m = np.zeros((60, 60), bool)
    m[10:50, 10:50] = True
    m[20:22, 20:22] = False  # a 4 px hole: filled
    m[30:45, 30:45] = False  # a 225 px hole (between arm and body): kept
    m[2, 2] = True  # a speck: removed
    m[55:58, 55:58] = True  # a 9 px blob: removed (< min_blob_px)
    out = clean_mask(m, min_blob_px=30, max_hole_px=100)
    assert out[20:22, 20:22].all()
    assert not out[30:45, 30:45].any()
    assert not out[2, 2] and not out[55:58, 55:58].any()
    assert out.sum() == 40 * 40 - 225


def test_clean_mask_keeps_comparable_components_and_drops_tiny_relative_ones():
    m = np.zeros((50, 100), bool)
    m[5:45, 5:45] = True  # 1600 px
    m[5:45, 55:95] = True  # another person-sized component
    m[0:6, 48:52] = True  # 24 px, < 2 % of 1600 = 32
    out = clean_mask(m, min_blob_px=10, min_blob_fraction=0.02)
    assert out[5:45, 5:45].all() and out[5:45, 55:95].all()
    assert not out[0:4, 48:52].any()


def test_clean_mask_border_background_is_not_a_hole_and_empty_input():
    m = np.ones((20, 20), bool)
    m[0:3, 0:3] = False  # touches the border: not a hole even though small
    out = clean_mask(m, max_hole_px=50)
    assert not out[0:3, 0:3].any()
    assert clean_mask(np.zeros((0, 0), bool)).shape == (0, 0)
    assert not clean_mask(np.zeros((5, 5), bool)).any()


def test_clean_mask_opening_removes_thin_lines():
    m = np.zeros((40, 40), bool)
    m[5:35, 5:35] = True
    m[20, 0:5] = True  # a 1 px wide line attached to the blob
    assert clean_mask(m, open_radius_px=0)[20, 1]
    assert not clean_mask(m, open_radius_px=1)[20, 1]


# -- on rendered studio images --------------------------------------------------------


def test_subtract_background_on_a_rendered_studio_with_shadow_noise_and_response():
    light = Light()
    cams = [look_at(f"c{i}", [3.5 * np.cos(a), 3.5 * np.sin(a), 2.0], [0, 0, 0.9], size=(96, 96), focal_px=110.0)
            for i, a in enumerate([0.3, 2.4, 4.4])]
    r = StudioRenderer(cams, light=light)
    body = icosphere(3, 0.35, centre=(0.1, 0.0, 0.8))
    # a two-coloured "person": saturated red top, dark navy bottom
    albedo = lambda a, f: np.where((a[:, 2] > 0.8)[:, None], [[0.75, 0.15, 0.12]], [[0.12, 0.15, 0.4]])  # noqa: E731
    outs = r.render(body.V, body.F, albedo=albedo)
    A = np.array([[1.1, 0, 0, 8.0], [0, 0.9, 0, -6.0], [0, 0, 1.05, 4.0]])
    for i, o in enumerate(outs):
        img = sensor_image(o.radiance, response=A, noise_sigma=2.0, rng=10 + i)
        bg = sensor_image(r.clean_plate(i), response=A, noise_sigma=2.0, rng=20 + i)
        m = subtract_background(img, bg)
        assert o.mask.sum() > 300
        assert iou(m, o.mask) >= 0.97, (i, iou(m, o.mask))
        # the floor shadow is darker than the plate there, yet not taken for the person
        shadow = (img.astype(float).sum(2) < 0.7 * bg.astype(float).sum(2)) & ~o.mask
        assert shadow.sum() > 20 and not (m & shadow).any()


def test_subtract_background_of_the_plate_itself_is_empty():
    rng = np.random.default_rng(3)
    E = rng.integers(30, 220, (32, 32, 3)).astype(np.uint8)
    assert not subtract_background(E, E).any()


def test_empty_image_gives_empty_mask():
    m = subtract_background(np.zeros((0, 5, 3), np.uint8), np.zeros((0, 5, 3), np.uint8))
    assert m.shape == (0, 5) and m.dtype == bool


def test_median_background_exact():
    a = np.zeros((2, 2, 3), np.uint8)
    b = np.full((2, 2, 3), 10, np.uint8)
    c = np.full((2, 2, 3), 200, np.uint8)  # the actor passing through in one image
    np.testing.assert_array_equal(median_background([a, b, c]), b)
    np.testing.assert_array_equal(median_background([c]), c)


# -- bad input ------------------------------------------------------------------------


def test_bad_input():
    E = plate()
    with pytest.raises(ValueError, match="background must have the image's shape"):
        subtract_background(E, plate(4, 4))
    with pytest.raises(ValueError, match="image must have shape"):
        subtract_background(E[..., 0], E)
    with pytest.raises(ValueError, match="shadow_alpha must lie in"):
        classify_pixels(E, E, shadow_alpha=1.2)
    with pytest.raises(ValueError, match="highlight_alpha must be > 1"):
        classify_pixels(E, E, highlight_alpha=0.9)
    with pytest.raises(ValueError, match="noise_sigma must have shape"):
        classify_pixels(E, E, noise_sigma=np.ones((2, 2)))
    with pytest.raises(ValueError, match="noise_sigma must be >= 0"):
        classify_pixels(E, E, noise_sigma=-1.0)
    with pytest.raises(ValueError, match="mask must be a 2-D"):
        clean_mask(np.zeros((2, 2, 3)))
    with pytest.raises(ValueError, match="min_blob_px must be >= 0"):
        clean_mask(np.zeros((2, 2), bool), min_blob_px=-1)
    with pytest.raises(ValueError, match="images must hold at least one"):
        median_background([])
    with pytest.raises(ValueError, match=r"images\[1\] must have shape"):
        median_background([E.astype(np.uint8), plate(2, 2).astype(np.uint8)])


# -- take level -----------------------------------------------------------------------


def _small_take(path, *, with_plates: bool = True, drop: tuple[str, int] | None = None):
    cams = [look_at(f"c{i}", [3.5 * np.cos(a), 3.5 * np.sin(a), 2.0], [0, 0, 0.9], size=(64, 48), focal_px=70.0)
            for i, a in enumerate([0.0, 2.0])]
    rig = Rig(tuple(cams))
    r = StudioRenderer(cams)
    truths = {}
    with TakeWriter(path, rig, fps=25.0) as w:
        for f in range(3):
            body = icosphere(2, 0.35, centre=(0.2 * f, 0.0, 0.8))
            outs = r.render(body.V, body.F, albedo=lambda a, fi: np.tile([0.8, 0.2, 0.1], (len(a), 1)))
            for c, o in zip(cams, outs):
                truths[c.name, f] = o.mask
                if drop == (c.name, f):
                    w.mark_dropped(c.name, f)
                else:
                    w.write_image(c.name, f, sensor_image(o.radiance, noise_sigma=1.0, rng=f))
        if with_plates:
            for i, c in enumerate(cams):
                w.write_background(c.name, sensor_image(r.clean_plate(i), noise_sigma=1.0, rng=99))
    return truths


def test_extract_masks_writes_masks_and_skips_dropped_frames(tmp_path):
    truths = _small_take(tmp_path / "t", drop=("c1", 1))
    lines = []
    s = extract_masks(tmp_path / "t", progress=lines.append)
    assert s.written == 5 and s.skipped == {"c0": [], "c1": [1]}
    assert len(lines) == 2 and "c1" in lines[1] and "1 skipped" in lines[1]
    t = Take.open(tmp_path / "t")
    assert t.mask("c1", 1) is None
    for (c, f), m in truths.items():
        if (c, f) != ("c1", 1):
            assert iou(t.mask(c, f), m) > 0.95
    assert 0 < s.foreground_fraction["c0"] < 0.5
    assert t.validate().masks == 5  # the take reader accepts the written masks
    assert not list((tmp_path / "t" / "masks" / "c0").glob("*.tmp*"))  # no temporary files left


def test_extract_masks_needs_plates(tmp_path):
    _small_take(tmp_path / "t", with_plates=False)
    with pytest.raises(TakeError, match=r"background/c0.png: no clean plate for camera 'c0'"):
        extract_masks(tmp_path / "t")
    with pytest.raises(ValueError, match="cameras must be cameras of the take"):
        extract_masks(tmp_path / "t", cameras=["c9"])


# -- issue 15: lossy footage, backgrounds from the take, masks cleaned to the person ------


def _rendered(n_frames: int = 1, size: int = 96, seed: int = 10):
    cams = [look_at(f"c{i}", [3.5 * np.cos(a), 3.5 * np.sin(a), 2.0], [0, 0, 0.9], size=(size, size), focal_px=110.0)
            for i, a in enumerate([0.3, 2.4, 4.4])]
    r = StudioRenderer(cams)
    albedo = lambda a, f: np.where((a[:, 2] > 0.8)[:, None], [[0.75, 0.15, 0.12]], [[0.12, 0.15, 0.4]])  # noqa: E731
    frames = []
    for k in range(n_frames):
        body = icosphere(3, 0.3, centre=(0.9 * np.cos(1.3 * k), 0.9 * np.sin(1.3 * k), 0.8))
        outs = r.render(body.V, body.F, albedo=albedo)
        frames.append([(sensor_image(o.radiance, noise_sigma=2.0, rng=seed + 10 * k + i), o.mask)
                       for i, o in enumerate(outs)])
    plates = [sensor_image(r.clean_plate(i), noise_sigma=2.0, rng=99 + i) for i in range(len(cams))]
    return cams, frames, plates


def _jpeg(img: np.ndarray, quality: int = 80) -> np.ndarray:
    import cv2

    ok, buf = cv2.imencode(".jpg", img[..., ::-1], [cv2.IMWRITE_JPEG_QUALITY, quality])
    return cv2.imdecode(buf, cv2.IMREAD_COLOR)[..., ::-1]


def test_lossy_options_recover_jpeg_silhouettes():
    from ingest.background import LOSSY_OPTIONS

    _, frames, plates = _rendered()
    plain, lossy = [], []
    for (img, truth), plate in zip(frames[0], plates):
        img_j, plate_j = _jpeg(img), _jpeg(plate)
        plain.append(iou(subtract_background(img_j, plate_j), truth))
        lossy.append(iou(subtract_background(img_j, plate_j, **LOSSY_OPTIONS), truth))
    # JPEG at quality 80 of a 96 px image: every camera gains
    assert all(b >= a for a, b in zip(plain, lossy)) and np.mean(lossy) > np.mean(plain) + 0.01, (plain, lossy)
    with pytest.raises(ValueError, match="weak_fraction"):
        subtract_background(plates[0], plates[0], weak_fraction=1.5)


def test_background_from_frames_where_the_person_moves():
    from ingest.background_model import background_from_frames

    _, frames, plates = _rendered(n_frames=5)
    for i, plate in enumerate(plates):
        est = background_from_frames([fr[i][0] for fr in frames])
        assert est.samples == 5 and est.uncovered.all()
        assert np.abs(est.plate.astype(float) - plate).mean() < 3.0
        # masks against the estimated plate are as good as against the real one
        for img, truth in (fr[i] for fr in frames):
            assert iou(subtract_background(img, est.plate), truth) > 0.9
    # a person standing still is in every sample: with person masks it is reported
    still = [frames[0][0][0]] * 3
    est = background_from_frames(still, person_masks=[frames[0][0][1]] * 3)
    assert (~est.uncovered).sum() == frames[0][0][1].sum()
    assert "never moved off" in est.report("c0")


def test_mask_cleanup_selections():
    from ingest.mask_cleanup import keep_consistent_components, keep_largest_and_near, keep_near_keypoints

    cams, frames, _ = _rendered()
    truths = [t for _, t in frames[0]]
    dirty = [t.copy() for t in truths]
    dirty[0][2:12, 2:14] = True  # a blob only camera 0 sees
    clean = keep_consistent_components(dirty, cams)
    for c, t in zip(clean, truths):
        assert iou(c, t) > 0.99
    near = np.zeros((40, 40), bool)
    near[5:25, 5:15] = True   # the body
    near[5:10, 17:20] = True  # a hand 2 px away
    near[35:38, 35:38] = True  # a speck far away
    kept = keep_largest_and_near(near, near_px=3, min_px=5)
    assert kept[5:10, 17:20].all() and not kept[35:38, 35:38].any()
    at_kp = keep_near_keypoints(near, [[36.0, 36.0]], [0.9], near_px=1, min_px=5)
    assert at_kp[35:38, 35:38].all() and not at_kp[5:25, 5:15].any()
    # no confident keypoint: the largest component and those near it
    assert (keep_near_keypoints(near, [[np.nan, np.nan]], [0.0], min_px=5) == keep_largest_and_near(near, min_px=5)).all()

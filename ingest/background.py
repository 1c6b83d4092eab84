"""Silhouettes by colour-based background subtraction against a clean plate (paper Sect. 4).

The paper extracts the person's silhouette in every frame "via color-based background
subtraction". This module follows the statistical colour model of Horprasert, Harwood
and Davis (1999), which separates a pixel's difference to the clean plate into a
*brightness distortion* and a *chromaticity distortion*, so that cast shadows (darker,
same chromaticity) and sensor noise are not taken for the person:

- brightness distortion ``alpha = (I . E) / (E . E)``: the scale of the plate colour
  ``E`` that best explains the observed colour ``I`` (1 = unchanged, < 1 darker);
- chromaticity distortion ``cd = |I - alpha E|`` [levels]: what no brightness change
  explains.

A pixel is person if ``cd`` exceeds the noise allowance
``2 k_sigma noise_sigma + chroma_tol * alpha * |E|`` (noise plus a small
angular tolerance for colour shifts in shadows, e.g. a camera's black-level offset), or
if it is darker than any shadow (``alpha < shadow_alpha``) or brighter than any
highlight (``alpha > highlight_alpha``) by more than noise. Very dark plate pixels,
where chromaticity is undefined, fall back to the plain colour difference.

Clean-up (:func:`clean_mask`): connected components smaller than ``min_blob_px`` or a
fraction of the largest are removed, and holes smaller than ``max_hole_px`` are filled
(true holes of a silhouette, between an arm and the body, are larger and kept). No
morphological opening by default: at small image sizes it would erase thin limbs.

Compressed footage (JPEG, MJPG, H.264) blurs colour: 4:2:0 chroma subsampling bleeds the
person's colour a pixel into the background and the background's into thin limbs.
:func:`subtract_background` has three remedies, all off by default and switched on by
the importer for lossy footage (:data:`LOSSY_OPTIONS`): hysteresis (``weak_fraction``),
the removal of boundary pixels that differ by colour only (``chroma_ring``), and an
edge-aware refinement of the outline (``edge_radius_px``, :func:`refine_mask_edges`): a
guided filter (He, Sun and Tang 2013) of the binary mask with the image's difference to
the plate as the guide, thresholded at one half, which moves the outline onto the edges
of that difference and smooths away the codec's one-pixel noise along it.

:func:`extract_masks` runs this over a whole take and writes ``masks/``.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import Any, NamedTuple

import cv2
import numpy as np

from toolkit.checks import check_array, check_image, check_image_mask, check_int, check_nonnegative, check_positive, check_progress

__all__ = [
    "PixelClass",
    "BackgroundTest",
    "background_distortion",
    "classify_pixels",
    "clean_mask",
    "refine_mask_edges",
    "subtract_background",
    "foreground_evidence",
    "median_background",
    "MaskSummary",
    "extract_masks",
    "LOSSY_OPTIONS",
]

#: Options of :func:`subtract_background` for footage from a lossy codec (measured on the
#: simulated studio, bench/bench_background.py).
#: A codec also closes the gap between two limbs that nearly touch: smaller holes are filled.
#: The outline is refined along the difference to the plate (guided filter, radius 2 px).
LOSSY_OPTIONS = {"weak_fraction": 0.5, "chroma_ring": True, "max_hole_px": 60, "edge_radius_px": 2}


class PixelClass:
    """Labels of :func:`classify_pixels` (uint8)."""

    BACKGROUND = 0
    SHADOW = 1
    HIGHLIGHT = 2
    FOREGROUND = 3


class BackgroundTest(NamedTuple):
    """The per-pixel distortions of an image against its clean plate.

    Attributes
    ----------
    alpha : (h, w) float64
        Brightness distortion (1 = as bright as the plate).
    cd : (h, w) float64
        Chromaticity distortion [levels of 0..255].
    diff : (h, w) float64
        Plain colour difference ``|I - E|`` [levels].
    plate_norm : (h, w) float64
        ``|E|`` [levels].
    """

    alpha: np.ndarray
    cd: np.ndarray
    diff: np.ndarray
    plate_norm: np.ndarray


def _pair(image: Any, background: Any) -> tuple[np.ndarray, np.ndarray]:
    I = check_image(image, name="image")
    E = check_image(background, name="background")
    if I.shape != E.shape:
        raise ValueError(f"background must have the image's shape {I.shape}, got {E.shape}")
    return I, E


def background_distortion(image: Any, background: Any) -> BackgroundTest:
    """Brightness and chromaticity distortion of ``image`` against ``background``.

    Parameters
    ----------
    image, background : (h, w, 3) uint8 or float
        RGB on the 0..255 scale, of the same camera (same colour response).

    Returns
    -------
    BackgroundTest
    """
    I, E = _pair(image, background)
    ee = np.einsum("ijk,ijk->ij", E, E)
    alpha = np.einsum("ijk,ijk->ij", I, E) / np.maximum(ee, 1e-9)
    cd = np.linalg.norm(I - alpha[..., None] * E, axis=2)
    diff = np.linalg.norm(I - E, axis=2)
    return BackgroundTest(alpha=alpha, cd=cd, diff=diff, plate_norm=np.sqrt(ee))


def classify_pixels(
    image: Any,
    background: Any,
    *,
    noise_sigma: Any = 2.5,
    k_sigma: float = 3.0,
    chroma_tol: float = 0.03,
    shadow_alpha: float = 0.45,
    highlight_alpha: float = 1.25,
    dark_level: float = 20.0,
) -> np.ndarray:
    """Label every pixel background, shadow, highlight or foreground (Horprasert et al.).

    Parameters
    ----------
    image, background : (h, w, 3) uint8 or float
        RGB on the 0..255 scale; ``background`` is the clean plate of the same camera.
    noise_sigma : float or (h, w) float
        Standard deviation of the sensor noise per channel [levels], of image and plate
        together; a map if it varies per pixel (e.g. estimated from several plates).
    k_sigma : float
        How many noise sigmas a distortion must exceed.
    chroma_tol : float
        Angular tolerance of the chromaticity test [rad, approximately]: colour shifts
        this small relative to the brightness are not the person.
    shadow_alpha : float
        Darkest brightness ratio a shadow can cause (ambient / full light), in (0, 1).
    highlight_alpha : float
        Brightest ratio a highlight can cause, > 1.
    dark_level : float
        Plate pixels with ``|E|`` below this [levels] have no usable chromaticity; there
        the plain difference ``|I - E|`` is tested.

    Returns
    -------
    (h, w) uint8
        :class:`PixelClass` labels.
    """
    return _labels(background_distortion(image, background), noise_sigma=noise_sigma, k_sigma=k_sigma,
                   chroma_tol=chroma_tol, shadow_alpha=shadow_alpha, highlight_alpha=highlight_alpha,
                   dark_level=dark_level)


def _labels(test: BackgroundTest, *, noise_sigma: Any, k_sigma: float, chroma_tol: float, shadow_alpha: float,
            highlight_alpha: float, dark_level: float) -> np.ndarray:
    """:func:`classify_pixels` from distortions computed already (hysteresis tests twice)."""
    h, w = test.alpha.shape
    sig = np.asarray(noise_sigma, dtype=np.float64)
    if sig.ndim == 0:
        sig = np.full((h, w), check_nonnegative(float(sig), name="noise_sigma"))
    else:
        sig = check_array(sig, name="noise_sigma", shape=(h, w))
        if sig.size and sig.min() < 0:
            raise ValueError("noise_sigma must be >= 0 everywhere")
    k = check_nonnegative(k_sigma, name="k_sigma")
    tol = check_nonnegative(chroma_tol, name="chroma_tol")
    a_lo = check_positive(shadow_alpha, name="shadow_alpha")
    if a_lo >= 1:
        raise ValueError(f"shadow_alpha must lie in (0, 1), got {shadow_alpha!r}")
    a_hi = check_positive(highlight_alpha, name="highlight_alpha")
    if a_hi <= 1:
        raise ValueError(f"highlight_alpha must be > 1, got {highlight_alpha!r}")
    dark = check_nonnegative(dark_level, name="dark_level")

    # noise of image minus plate per channel is sqrt(2) sigma; the chromaticity residual
    # keeps two of its three dimensions, the brightness ratio one
    noise = k * sig * 2.0
    en = np.maximum(test.plate_norm, 1e-9)
    a_noise = k * sig * np.sqrt(2.0) / en  # brightness ratio change that noise alone causes
    chroma_fg = test.cd > noise + tol * np.maximum(test.alpha, 0.0) * test.plate_norm
    too_dark = test.alpha < a_lo - a_noise
    too_bright = test.alpha > a_hi + a_noise
    fg = chroma_fg | too_dark | too_bright
    dark_plate = test.plate_norm < dark
    fg = np.where(dark_plate, test.diff > np.maximum(noise, dark * (1 - a_lo)), fg)
    labels = np.full((h, w), PixelClass.BACKGROUND, np.uint8)
    labels[~fg & (test.alpha < 1 - a_noise)] = PixelClass.SHADOW
    labels[~fg & (test.alpha > 1 + a_noise)] = PixelClass.HIGHLIGHT
    labels[fg] = PixelClass.FOREGROUND
    return labels


def clean_mask(
    mask: Any,
    *,
    min_blob_px: int = 30,
    min_blob_fraction: float = 0.02,
    max_hole_px: int = 200,
    max_hole_fraction: float = 0.01,
    open_radius_px: int = 0,
) -> np.ndarray:
    """Morphological clean-up of a raw foreground mask.

    Parameters
    ----------
    mask : (h, w) bool or uint8
    min_blob_px : int
        Connected components (8-connected) with fewer pixels are removed.
    min_blob_fraction : float
        Components smaller than this fraction of the largest one are removed too.
    max_hole_px : int
        Holes (background components not touching the image border, 4-connected)
        with at most this many pixels are filled...
    max_hole_fraction : float
        ...and at most this fraction of the foreground's area (true gaps, between the
        legs or an arm and the body, are larger relative to the person).
    open_radius_px : int
        Radius of an optional morphological opening (elliptic kernel) before the
        component analysis; 0 (default) skips it.

    Returns
    -------
    (h, w) bool
    """
    m = check_image_mask(mask, name="mask").astype(np.uint8)
    min_px = check_int(min_blob_px, name="min_blob_px", minimum=0)
    frac = check_nonnegative(min_blob_fraction, name="min_blob_fraction")
    max_hole = check_int(max_hole_px, name="max_hole_px", minimum=0)
    hole_frac = check_nonnegative(max_hole_fraction, name="max_hole_fraction")
    r = check_int(open_radius_px, name="open_radius_px", minimum=0)
    if m.size == 0:
        return m.astype(bool)
    if r:
        k = cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (2 * r + 1, 2 * r + 1))
        m = cv2.morphologyEx(m, cv2.MORPH_OPEN, k)
    n, lab, stats, _ = cv2.connectedComponentsWithStats(m, connectivity=8)
    if n > 1:
        areas = stats[1:, cv2.CC_STAT_AREA]
        keep = (areas >= min_px) & (areas >= frac * areas.max())
        m = np.concatenate([[False], keep])[lab].astype(np.uint8)
    max_hole = min(max_hole, int(hole_frac * int(m.sum())))
    if max_hole:
        inv = (1 - m).astype(np.uint8)
        n, lab, stats, _ = cv2.connectedComponentsWithStats(inv, connectivity=4)
        if n > 1:
            h, w = m.shape
            border = np.unique(np.concatenate([lab[0], lab[-1], lab[:, 0], lab[:, -1]]))
            small = stats[:, cv2.CC_STAT_AREA] <= max_hole
            small[0] = False  # label 0 is the foreground itself
            small[border] = False
            m = m | small[lab].astype(np.uint8)
    return m.astype(bool)


def refine_mask_edges(
    mask: Any,
    image: Any,
    background: Any,
    *,
    radius_px: int = 2,
    eps: float = 50.0,
) -> np.ndarray:
    """Move a mask's outline onto the edges of the image's difference to its clean plate.

    A guided filter (He, Sun and Tang, "Guided image filtering", 2013;
    ``cv2.ximgproc.guidedFilter``) of the mask, with ``|image - background|`` per channel
    as the guide, thresholded at 0.5. Within each window the filtered mask is an affine
    function of the guide: where the difference has an edge the outline follows it, where
    the difference is flat (the person's interior, the studio) the mask is averaged, so
    single-pixel notches and spurs along the outline, as a lossy codec's quantization
    leaves them, are smoothed away. Structures thinner than about ``radius_px`` without
    an edge in the difference are lost: meant for lossy footage, whose codec has blurred
    such detail already.

    Parameters
    ----------
    mask : (h, w) bool or uint8
        The raw foreground mask (e.g. of :func:`classify_pixels`).
    image, background : (h, w, 3) uint8 or float
        RGB (0..255) of one camera and its clean plate.
    radius_px : int
        Radius of the filter's windows [px], >= 1.
    eps : float
        Regularization of the filter [levels squared of the guide]: edges of the
        difference much weaker than ``sqrt(eps)`` levels are smoothed over.

    Returns
    -------
    (h, w) bool
    """
    I, E = _pair(image, background)
    m = check_image_mask(mask, name="mask", shape=I.shape[:2])
    return _soft_edges(m, I, E, radius_px=radius_px, eps=eps) > 0.5


def _soft_edges(mask: np.ndarray, I: np.ndarray, E: np.ndarray, *, radius_px: int, eps: float) -> np.ndarray:
    """:func:`refine_mask_edges` before its threshold at one half: the filtered mask,
    ``(h, w)`` float32, of the bool ``mask`` and the paired image and plate ``I``, ``E``."""
    r = check_int(radius_px, name="radius_px", minimum=1)
    e = check_positive(eps, name="eps")
    out = np.zeros(mask.shape, np.float32)
    if not mask.any():
        return out
    # windows without a mask pixel filter to 0: only the mask's bounding box (with a
    # margin of two radii) is filtered, with the same result
    ys, xs = np.nonzero(mask.any(axis=1))[0], np.nonzero(mask.any(axis=0))[0]
    h, w = mask.shape
    y0, y1 = max(int(ys[0]) - 2 * r - 1, 0), min(int(ys[-1]) + 2 * r + 2, h)
    x0, x1 = max(int(xs[0]) - 2 * r - 1, 0), min(int(xs[-1]) + 2 * r + 2, w)
    guide = np.abs(I[y0:y1, x0:x1] - E[y0:y1, x0:x1]).astype(np.float32)
    out[y0:y1, x0:x1] = cv2.ximgproc.guidedFilter(guide, mask[y0:y1, x0:x1].astype(np.float32), r, float(e))
    return out


def subtract_background(
    image: Any,
    background: Any,
    *,
    noise_sigma: Any = 2.5,
    k_sigma: float = 3.0,
    chroma_tol: float = 0.03,
    shadow_alpha: float = 0.45,
    highlight_alpha: float = 1.25,
    dark_level: float = 20.0,
    min_blob_px: int = 30,
    min_blob_fraction: float = 0.02,
    max_hole_px: int = 200,
    max_hole_fraction: float = 0.01,
    open_radius_px: int = 0,
    weak_fraction: float = 1.0,
    chroma_ring: bool = False,
    edge_radius_px: int = 0,
    edge_eps: float = 50.0,
) -> np.ndarray:
    """The person's silhouette in ``image``: colour test against the plate, then clean-up.

    Parameters
    ----------
    image, background : (h, w, 3) uint8 or float
        RGB (0..255) of one camera and its clean plate (same colour response).
    noise_sigma, k_sigma, chroma_tol, shadow_alpha, highlight_alpha, dark_level
        See :func:`classify_pixels`.
    min_blob_px, min_blob_fraction, max_hole_px, max_hole_fraction, open_radius_px
        See :func:`clean_mask`.
    weak_fraction : float
        Hysteresis: pixels that pass the test at ``weak_fraction * noise_sigma`` are
        person too when connected to pixels that pass it at ``noise_sigma`` (thin limbs
        whose colour a codec blurred towards the background's). 1 (default) is off.
    chroma_ring : bool
        Remove boundary pixels of the mask whose brightness (luma) matches the plate
        within noise: person only by their colour, i.e. the colour that 4:2:0 chroma
        subsampling (JPEG, MJPG, H.264) bleeds one pixel into the background. Default
        off (lossless footage).
    edge_radius_px, edge_eps
        Refine the outline with :func:`refine_mask_edges` (``radius_px``, ``eps``)
        before the clean-up; 0 (default) skips it (lossless footage, where it would
        round off fingers).

    Returns
    -------
    (h, w) bool
        True where the person is; shadows, highlights and noise are background.
    """
    evidence = foreground_evidence(image, background, noise_sigma=noise_sigma, k_sigma=k_sigma, chroma_tol=chroma_tol,
                                   shadow_alpha=shadow_alpha, highlight_alpha=highlight_alpha, dark_level=dark_level,
                                   weak_fraction=weak_fraction, chroma_ring=chroma_ring, edge_radius_px=edge_radius_px,
                                   edge_eps=edge_eps)
    return clean_mask(evidence > 0.5, min_blob_px=min_blob_px, min_blob_fraction=min_blob_fraction,
                      max_hole_px=max_hole_px, max_hole_fraction=max_hole_fraction, open_radius_px=open_radius_px)


def foreground_evidence(
    image: Any,
    background: Any,
    *,
    noise_sigma: Any = 2.5,
    k_sigma: float = 3.0,
    chroma_tol: float = 0.03,
    shadow_alpha: float = 0.45,
    highlight_alpha: float = 1.25,
    dark_level: float = 20.0,
    weak_fraction: float = 1.0,
    chroma_ring: bool = False,
    edge_radius_px: int = 0,
    edge_eps: float = 50.0,
) -> np.ndarray:
    """:func:`subtract_background` before its threshold and clean-up: how much of each
    pixel is person.

    Parameters are those of :func:`subtract_background` (the clean-up's aside).

    Returns
    -------
    (h, w) float32
        1 or 0 per pixel from the colour test; with ``edge_radius_px`` the guided filter's
        output, between 0 and 1 along the outline (a local affine fit: it may overshoot by
        a tenth or so), :func:`refine_mask_edges` before its threshold at one half.
        :func:`subtract_background` keeps the pixels above one half;
        :mod:`ingest.mask_fusion` averages this with the neighbouring frames' first.
    """
    test = dict(k_sigma=k_sigma, chroma_tol=chroma_tol, shadow_alpha=shadow_alpha, highlight_alpha=highlight_alpha,
                dark_level=dark_level)
    dist = background_distortion(image, background)
    fg = _labels(dist, noise_sigma=noise_sigma, **test) == PixelClass.FOREGROUND
    weak = check_positive(weak_fraction, name="weak_fraction")
    if weak > 1:
        raise ValueError(f"weak_fraction must lie in (0, 1], got {weak_fraction!r}")
    if weak < 1:
        low = _labels(dist, noise_sigma=np.asarray(noise_sigma, np.float64) * weak, **test) == PixelClass.FOREGROUND
        n, lab = cv2.connectedComponents(low.astype(np.uint8), connectivity=8)
        keep = np.zeros(n, bool)
        keep[np.unique(lab[fg & low])] = True
        keep[0] = False
        fg |= keep[lab]
    I, E = _pair(image, background) if chroma_ring or edge_radius_px else (None, None)
    if chroma_ring:
        luma = np.array([0.299, 0.587, 0.114])
        dy = np.abs((I - E) @ luma)
        inner = cv2.erode(fg.astype(np.uint8), np.ones((3, 3), np.uint8)).astype(bool)
        fg &= ~(~inner & (dy < k_sigma * np.asarray(noise_sigma, np.float64) * np.sqrt(2.0)))
    if check_int(edge_radius_px, name="edge_radius_px", minimum=0):
        return _soft_edges(fg, I, E, radius_px=edge_radius_px, eps=edge_eps)
    return fg.astype(np.float32)


def median_background(images: Sequence[Any]) -> np.ndarray:
    """A clean plate from several images of the empty studio: the per-pixel median.

    Parameters
    ----------
    images : sequence of (h, w, 3) uint8
        At least one, all of one shape.

    Returns
    -------
    (h, w, 3) uint8
    """
    imgs = list(images)
    if not imgs:
        raise ValueError("images must hold at least one image of the empty studio")
    first = check_image(imgs[0], name="images[0]")
    stack = np.empty((len(imgs),) + first.shape, np.uint8)
    for i, im in enumerate(imgs):
        a = np.asarray(im)
        if a.shape != first.shape:
            raise ValueError(f"images[{i}] must have shape {first.shape} like images[0], got {a.shape}")
        stack[i] = np.clip(np.rint(a), 0, 255) if a.dtype != np.uint8 else a
    return np.median(stack, axis=0).round().astype(np.uint8)


class MaskSummary(NamedTuple):
    """What :func:`extract_masks` did.

    Attributes
    ----------
    written : int
        Mask files written.
    skipped : dict of str to list of int
        Per camera, frames without a mask: dropped frames or unreadable images.
    foreground_fraction : dict of str to float
        Per camera, mean fraction of the image that is person.
    """

    written: int
    skipped: dict[str, list[int]]
    foreground_fraction: dict[str, float]


def extract_masks(
    take: Any,
    *,
    cameras: Sequence[str] | None = None,
    progress: bool | Callable[[str], None] = False,
    **options: Any,
) -> MaskSummary:
    """Background subtraction over a whole take: writes ``masks/<cam>/<frame>.png``.

    Parameters
    ----------
    take : ingest.take.Take or path
        A take with clean plates (``background/<cam>.png``).
    cameras : sequence of str, optional
        Default all the take's cameras.
    progress : bool or callable
        True prints one line per camera to stderr; a callable receives the lines.
    **options
        Passed to :func:`subtract_background` (``noise_sigma``, ``k_sigma``, ...).

    Returns
    -------
    MaskSummary

    Raises
    ------
    ingest.take.TakeError
        If a camera has no clean plate (naming the file that is missing).
    """
    from .take import Take, TakeError, write_mask

    t = take if isinstance(take, Take) else Take.open(take)
    cams = list(t.cameras) if cameras is None else list(cameras)
    bad = [c for c in cams if c not in t.cameras]
    if bad:
        raise ValueError(f"cameras must be cameras of the take {t.cameras}, got {bad}")
    say = check_progress(progress)
    plates = {}
    for c in cams:
        plate = t.background(c)
        if plate is None:
            raise TakeError(f"{t.path / 'background' / (c + '.png')}: no clean plate for camera {c!r}; "
                            "background subtraction needs one")
        plates[c] = plate
    written = 0
    skipped: dict[str, list[int]] = {}
    frac: dict[str, float] = {}
    for c in cams:
        skipped[c] = []
        fr = []
        for i in range(t.frames):
            if not t.has_image(c, i):
                skipped[c].append(i)
                continue
            try:
                img = t.image(c, i)
            except TakeError as exc:
                say(f"skipping {exc}")
                skipped[c].append(i)
                continue
            m = subtract_background(img, plates[c], **options)
            write_mask(t, c, i, m)
            written += 1
            fr.append(float(m.mean()))
        frac[c] = float(np.mean(fr)) if fr else 0.0
        say(f"masks {c}: {len(fr)} frames, {len(skipped[c])} skipped, person {100 * frac[c]:.1f}% of the image")
    return MaskSummary(written=written, skipped=skipped, foreground_fraction=frac)



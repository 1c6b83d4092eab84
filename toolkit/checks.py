"""Input checkers shared by every public function of studiocap.

Every public function validates its arguments through these helpers, so that a bad
input always raises a ``ValueError`` or ``TypeError`` whose message names the
argument, what was expected and what was given (never an ``assert``). The checkers
return a *new* array in the canonical dtype (float64 coordinates, int64 indices) and
never modify their input.

Conventions checked here are those of the whole toolkit: vertices ``V`` are ``(n, 3)``
float64 [m], faces ``F`` are ``(m, 3)`` int64 indices into ``V`` with counter-clockwise
winding seen from outside, images are ``(h, w)`` or ``(h, w, 3)``.
"""

from __future__ import annotations

import re
import sys
from collections.abc import Callable, Sequence
from typing import Any, NamedTuple

import numpy as np

__all__ = [
    "check_array",
    "check_vertices",
    "check_faces",
    "check_mesh",
    "check_points",
    "check_vertex_mask",
    "check_vertex_values",
    "check_image_mask",
    "check_image",
    "check_positive",
    "check_nonnegative",
    "check_int",
    "check_choice",
    "check_rng",
    "check_progress",
    "check_camera_name",
    "CAMERA_NAME_PATTERN",
    "check_finite_number",
    "check_image_size",
    "check_fps",
    "MIN_FPS",
    "MAX_FPS",
    "MAX_IMAGE_SIDE",
    "MAX_IMAGE_PIXELS",
    "image_content_problem",
    "mask_content_problem",
    "SilhouetteAgreement",
    "silhouette_agreement",
    "silhouette_problems",
    "cameras_all_foreground",
    "frames_text",
    "Progress",
    "say",
]

#: The one progress callback of every long operation (fit, refine, calib, ingest,
#: simulate): it receives one human-readable line per step, without a trailing
#: newline. Library functions take ``progress: Progress | None = None`` (None is
#: silent) and never print; the command line decides the display (prefix, stderr).
#: :func:`check_progress` turns a bool, None or a callable into one.
Progress = Callable[[str], None]


#: ``dtype.kind`` of bool and of the subclasses of ``np.number``; of ``np.integer``.
_NUMERIC_KINDS = frozenset("biufcm")
_INTEGER_KINDS = frozenset("ium")


def _shape_str(shape: Sequence[int | None]) -> str:
    return "(" + ", ".join("k" if s is None else str(s) for s in shape) + (",)" if len(shape) == 1 else ")")


def check_array(
    x: Any,
    *,
    name: str,
    shape: Sequence[int | None] | None = None,
    dtype: type | np.dtype = np.float64,
    finite: bool = True,
    allow_empty: bool = True,
) -> np.ndarray:
    """Convert ``x`` to an array of ``dtype`` and check its shape and values.

    Parameters
    ----------
    x : array_like
        The value to check.
    name : str
        The argument's name, used in error messages.
    shape : sequence of int or None, optional
        Expected shape; ``None`` entries match any length. ``None`` skips the check.
    dtype : numpy dtype, default float64
        Target dtype. Integer targets reject non-integral floats.
    finite : bool, default True
        Reject NaN and infinities (floating targets only).
    allow_empty : bool, default True
        Accept arrays with zero elements.

    Returns
    -------
    numpy.ndarray
        A new array (a copy) of the requested dtype.

    Raises
    ------
    TypeError
        If ``x`` cannot be converted to a numeric array.
    ValueError
        If the shape or values do not match.
    """
    if x is None:
        raise TypeError(f"{name} must be an array, got None")
    try:
        raw = np.asarray(x)
    except Exception as exc:  # ragged lists and the like
        raise TypeError(f"{name} must be a numeric array: {exc}") from None
    # dtype kinds rather than np.issubdtype (the same classes, a tenth of the cost on the
    # fitting's hot path): bool, np.number (timedelta64 is a signed integer), complex
    kind = raw.dtype.kind
    if kind not in _NUMERIC_KINDS:
        raise TypeError(f"{name} must be a numeric array, got dtype {raw.dtype}")
    if kind == "c":  # numpy would drop the imaginary part
        raise TypeError(f"{name} must be real, got dtype {raw.dtype}")
    target = np.dtype(dtype)
    if target.kind in _INTEGER_KINDS and kind == "f":
        if raw.size and (not np.isfinite(raw).all() or (raw != np.round(raw)).any()):
            raise TypeError(f"{name} must hold integers, got non-integral values of dtype {raw.dtype}")
    arr = np.array(raw, dtype=target, copy=True)
    if shape is not None:
        if arr.ndim != len(shape) or any(s is not None and s != a for s, a in zip(shape, arr.shape)):
            raise ValueError(f"{name} must have shape {_shape_str(shape)}, got {arr.shape}")
    if not allow_empty and arr.size == 0:
        raise ValueError(f"{name} must not be empty, got shape {arr.shape}")
    if finite and target.kind == "f" and arr.size and not np.isfinite(arr).all():
        bad = int(np.count_nonzero(~np.isfinite(arr)))
        raise ValueError(f"{name} must be finite, got {bad} NaN or infinite value(s)")
    return arr


def check_vertices(V: Any, *, name: str = "V", allow_empty: bool = True) -> np.ndarray:
    """Check vertex positions: ``(n, 3)`` finite, returned as float64 [m]."""
    return check_array(V, name=name, shape=(None, 3), dtype=np.float64, allow_empty=allow_empty)


def check_faces(F: Any, n_vertices: int, *, name: str = "F", allow_empty: bool = True) -> np.ndarray:
    """Check triangle indices: ``(m, 3)`` integers in ``[0, n_vertices)``, returned as int64."""
    arr = check_array(F, name=name, shape=(None, 3), dtype=np.int64, allow_empty=allow_empty)
    if arr.size:
        lo, hi = int(arr.min()), int(arr.max())
        if lo < 0 or hi >= n_vertices:
            raise ValueError(
                f"{name} indices must lie in [0, {n_vertices}) for {n_vertices} vertices, "
                f"got range [{lo}, {hi}]"
            )
    return arr


def check_mesh(V: Any, F: Any, *, allow_empty: bool = False) -> tuple[np.ndarray, np.ndarray]:
    """Check a triangle mesh ``(V, F)``; see :func:`check_vertices` and :func:`check_faces`."""
    Vc = check_vertices(V, allow_empty=allow_empty)
    Fc = check_faces(F, len(Vc), allow_empty=allow_empty)
    return Vc, Fc


def check_points(X: Any, *, name: str = "X", dim: int = 3, allow_empty: bool = True) -> np.ndarray:
    """Check a point array ``(k, dim)`` float64 (``dim`` 2 for pixels [px], 3 for world [m])."""
    return check_array(X, name=name, shape=(None, dim), dtype=np.float64, allow_empty=allow_empty)


def check_vertex_mask(mask: Any, n_vertices: int, *, name: str = "mask") -> np.ndarray:
    """Check a per-vertex boolean mask of length ``n_vertices``; returned as bool."""
    raw = np.asarray(mask)
    if raw.dtype != bool:
        if not np.issubdtype(raw.dtype, np.integer) or (raw.size and not np.all((raw == 0) | (raw == 1))):
            raise TypeError(f"{name} must be a boolean array, got dtype {raw.dtype}")
    arr = np.array(raw, dtype=bool, copy=True)
    if arr.shape != (n_vertices,):
        raise ValueError(f"{name} must have shape ({n_vertices},), got {arr.shape}")
    return arr


def check_vertex_values(x: Any, n_vertices: int, *, name: str, columns: int | None = None) -> np.ndarray:
    """Check per-vertex values: ``(n,)`` or, with ``columns``, ``(n, columns)`` float64."""
    shape: tuple[int | None, ...] = (n_vertices,) if columns is None else (n_vertices, columns)
    return check_array(x, name=name, shape=shape, dtype=np.float64)


def check_image_mask(mask: Any, *, name: str = "mask", shape: tuple[int, int] | None = None,
                     copy: bool = True) -> np.ndarray:
    """Check a binary image ``(h, w)``; any value > 127 (uint8) or True is person.

    Returns a new ``(h, w)`` bool array; with ``copy=False`` a bool input is returned
    as it is (for readers that do not keep or modify it, such as the XOR count on the
    fitting's hot path).
    """
    raw = np.asarray(mask)
    if raw.ndim != 2:
        raise ValueError(f"{name} must be a 2-D (h, w) mask, got shape {raw.shape}")
    if shape is not None and raw.shape != tuple(shape):
        raise ValueError(f"{name} must have shape {tuple(shape)}, got {raw.shape}")
    if raw.dtype == bool:
        return raw.copy() if copy else raw
    if not np.issubdtype(raw.dtype, np.number):
        raise TypeError(f"{name} must be a bool or uint8 mask, got dtype {raw.dtype}")
    return raw > 127 if raw.dtype == np.uint8 else raw > 0.5


def check_image(image: Any, *, name: str = "image", channels: int | None = 3) -> np.ndarray:
    """Check an image ``(h, w, channels)`` (or ``(h, w)`` if ``channels`` is None).

    Returns a float64 copy with the original value range (0..255 for uint8).
    """
    raw = np.asarray(image)
    if channels is None:
        if raw.ndim not in (2, 3):
            raise ValueError(f"{name} must be (h, w) or (h, w, c), got shape {raw.shape}")
    elif raw.ndim != 3 or raw.shape[2] != channels:
        raise ValueError(f"{name} must have shape (h, w, {channels}), got {raw.shape}")
    return check_array(raw, name=name, dtype=np.float64)


def check_positive(x: Any, *, name: str) -> float:
    """Check a finite scalar > 0."""
    v = _scalar(x, name)
    if not v > 0:
        raise ValueError(f"{name} must be > 0, got {x!r}")
    return v


def check_nonnegative(x: Any, *, name: str) -> float:
    """Check a finite scalar >= 0."""
    v = _scalar(x, name)
    if not v >= 0:
        raise ValueError(f"{name} must be >= 0, got {x!r}")
    return v


def check_int(x: Any, *, name: str, minimum: int | None = None, maximum: int | None = None) -> int:
    """Check an integer scalar within ``[minimum, maximum]`` (bools are rejected)."""
    if isinstance(x, bool) or not isinstance(x, (int, np.integer)):
        raise TypeError(f"{name} must be an integer, got {type(x).__name__} {x!r}")
    v = int(x)
    if minimum is not None and v < minimum:
        raise ValueError(f"{name} must be >= {minimum}, got {v}")
    if maximum is not None and v > maximum:
        raise ValueError(f"{name} must be <= {maximum}, got {v}")
    return v


def check_choice(x: Any, choices: Sequence[str], *, name: str) -> str:
    """Check that ``x`` is one of ``choices``."""
    if x not in choices:
        raise ValueError(f"{name} must be one of {{{', '.join(map(repr, choices))}}}, got {x!r}")
    return str(x)


def check_rng(rng: np.random.Generator | int | None) -> np.random.Generator:
    """Return a ``numpy.random.Generator`` from a generator, a seed or None."""
    if isinstance(rng, np.random.Generator):
        return rng
    if rng is None or (isinstance(rng, (int, np.integer)) and not isinstance(rng, bool)):
        return np.random.default_rng(rng)
    raise TypeError(f"rng must be a numpy Generator, an int seed or None, got {type(rng).__name__}")


def say(progress: Progress | None, msg: str) -> None:
    """Send the line ``msg`` to ``progress`` (nothing when it is None)."""
    if progress is not None:
        progress(msg)


def check_progress(progress: Any) -> Progress:
    """A progress callback from a bool or a callable: True prints each line to stderr,
    False or None drops them, a callable receives them."""
    if callable(progress):
        return progress
    if progress is None or isinstance(progress, (bool, np.bool_)):
        if progress:
            return lambda s: print(s, file=sys.stderr, flush=True)
        return lambda s: None
    raise TypeError(f"progress must be a bool or a callable, got {type(progress).__name__}")


#: The characters a camera name may hold: it becomes a folder and file name of a take
#: (``images/<cam>/``), so it must be a plain name, never a path (issue 19).
CAMERA_NAME_PATTERN = r"[A-Za-z0-9_][A-Za-z0-9_.-]{0,63}"
_CAMERA_NAME = re.compile(CAMERA_NAME_PATTERN)


def check_camera_name(x: Any, *, name: str = "camera name") -> str:
    """Check a camera name: 1 to 64 of ``A-Z a-z 0-9 _ . -``, not starting with ``.`` or ``-``.

    Camera names become folder and file names (``images/<cam>/000000.png``), so a name
    with a ``/``, a ``..``, a leading dot, spaces, a comma or any other character is
    refused: a name can never point outside the folder it is used in.
    """
    if not isinstance(x, str):
        raise TypeError(f"{name} must be a string, got {type(x).__name__} {x!r}")
    if not _CAMERA_NAME.fullmatch(x):
        raise ValueError(f"{name} {x!r} is not a plain camera name (1 to 64 of the characters A-Z a-z 0-9 _ . -, "
                         "not starting with '.' or '-')")
    return x


def check_finite_number(x: Any, *, name: str, minimum: float | None = None, maximum: float | None = None) -> float:
    """Check a finite real number (an int or a float; bools and strings are refused)
    within ``[minimum, maximum]``; returned as float."""
    if isinstance(x, (bool, np.bool_)) or not isinstance(x, (int, float, np.integer, np.floating)):
        raise TypeError(f"{name} must be a number, got {type(x).__name__} {x!r}")
    v = float(x)
    if not np.isfinite(v):
        raise ValueError(f"{name} must be finite, got {x!r}")
    if minimum is not None and v < minimum:
        raise ValueError(f"{name} must be >= {minimum:g}, got {v:g}")
    if maximum is not None and v > maximum:
        raise ValueError(f"{name} must be <= {maximum:g}, got {v:g}")
    return v


#: The largest image side [px] and image area [px] studiocap reads, records or renders:
#: an image size is checked against them before anything is allocated (issue 19).
MAX_IMAGE_SIDE = 16384
MAX_IMAGE_PIXELS = 64 * 2**20


def check_image_size(size: Any, *, name: str = "size") -> tuple[int, int]:
    """An image size ``(width, height)`` [px], each side in ``1 .. MAX_IMAGE_SIDE`` and at
    most ``MAX_IMAGE_PIXELS`` pixels: refused before any allocation."""
    try:
        w, h = size
    except (TypeError, ValueError):
        raise TypeError(f"{name} must be (width, height), got {size!r}") from None
    w = check_int(w, name=f"{name} width", minimum=1, maximum=MAX_IMAGE_SIDE)
    h = check_int(h, name=f"{name} height", minimum=1, maximum=MAX_IMAGE_SIDE)
    if w * h > MAX_IMAGE_PIXELS:
        raise ValueError(f"{name} {w}x{h} is {w * h / 2**20:.0f} Mpx, more than the {MAX_IMAGE_PIXELS // 2**20} Mpx "
                         "studiocap accepts")
    return w, h


#: The frame rates studiocap records, writes and reads [1/s]: below 0.1 a recording would
#: wait minutes per frame, and an export's key times would run to centuries (1e-300).
MIN_FPS = 0.1
MAX_FPS = 1000.0


def check_fps(fps: Any, *, name: str = "fps") -> float:
    """A frame rate [1/s] in ``[MIN_FPS, MAX_FPS]``, returned as float: of a recording, a
    take, a simulated session, an export (bools and strings are refused)."""
    v = check_positive(check_finite_number(fps, name=name), name=name)
    if not MIN_FPS <= v <= MAX_FPS:
        raise ValueError(f"{name} must lie in [{MIN_FPS:g}, {MAX_FPS:g}] frames per second, got {fps!r}")
    return v


# -- content: what a user would want told about images and silhouettes (issue 19) ------
def image_content_problem(image: Any, *, dark: float = 8.0, bright: float = 247.0, flat: float = 1.0) -> str | None:
    """What is wrong with an image's content, or None: ``"empty"``, ``"all black"``,
    ``"saturated"`` (all white) or ``"uniform"`` (one grey, no structure).

    Parameters
    ----------
    image : (h, w) or (h, w, 3) uint8 array
    dark, bright : float
        Mean levels [0..255] below / above which a flat image is all black / saturated.
    flat : float
        Standard deviation [levels] below which the image has no structure.
    """
    a = np.asarray(image)
    if a.size == 0:
        return "empty"
    step = max(1, int(np.sqrt(a.shape[0] * a.shape[1] / 4096)))  # a subsample is enough
    v = a[::step, ::step].astype(np.float32)
    mean, std = float(v.mean()), float(v.std())
    if mean <= dark and std <= max(flat, 2.0):
        return "all black"
    if mean >= bright and std <= max(flat, 2.0):
        return "saturated"
    if std < flat:
        return "uniform"
    return None


def mask_content_problem(mask: Any, *, low: float = 1e-4, high: float = 0.98) -> str | None:
    """``"all background"`` (no person: foreground fraction below ``low``), ``"all
    foreground"`` (above ``high``) or None, for a ``(h, w)`` bool silhouette."""
    m = np.asarray(mask, dtype=bool)
    frac = float(m.mean()) if m.size else 0.0
    if frac < low:
        return "all background"
    if frac > high:
        return "all foreground"
    return None


class SilhouetteAgreement(NamedTuple):
    """How far each camera's silhouette agrees with the others (:func:`silhouette_agreement`).

    Attributes
    ----------
    agreement : (n,) float64
        Per camera, the fraction of the voxels that every *other* camera sees as person
        (and camera ``i`` sees in its image) which fall inside camera ``i``'s silhouette:
        near 1 for consistent cameras, low for a camera whose silhouette is shifted, of
        another frame or another camera. NaN where fewer than two other cameras constrain
        it or nothing projects into it.
    hull_voxels : int
        Voxels that every camera sees inside its silhouette (the visual hull of the
        volume all cameras see); 0 means the silhouettes agree on no point there.
    voxel_m : float
        Edge of the voxels of the fine grid [m].
    """

    agreement: np.ndarray
    hull_voxels: int
    voxel_m: float


def silhouette_agreement(masks: Sequence[Any], cameras: Sequence[Any], *, bounds: Any = None,
                         n: int = 40) -> SilhouetteAgreement:
    """Voxel-carving consistency of one frame's silhouettes through the rig.

    A coarse grid over ``bounds`` is carved by the silhouettes, tolerating one camera
    that disagrees (a voxel stays if all cameras but at most one see it as person, or
    it lies outside their image); a fine ``n``-cubed grid is placed on what remains and
    carved again, for each camera ``i`` by all the others. The share of that hull that
    camera ``i`` sees inside its silhouette is its agreement.

    Parameters
    ----------
    masks : sequence of (h, w) bool
        One silhouette per camera.
    cameras : sequence of toolkit.camera.Camera
    bounds : (2, 3) float, optional
        World box [m] to carve; default the box of the camera centres, from the floor
        (z = 0) up to the highest camera.
    n : int
        Voxels along the longest side of the fine grid.

    Returns
    -------
    SilhouetteAgreement
    """
    cams = list(cameras)
    ms = [check_image_mask(m, name=f"masks[{i}]", shape=(c.height, c.width), copy=False)
          for i, (m, c) in enumerate(zip(masks, cams))]
    if len(ms) != len(cams) or not cams:
        raise ValueError(f"masks and cameras must be as many and not none, got {len(ms)} and {len(cams)}")
    n = check_int(n, name="n", minimum=4, maximum=256)
    if bounds is None:
        C = np.array([c.centre for c in cams])
        lo = np.array([C[:, 0].min(), C[:, 1].min(), min(0.0, C[:, 2].min())])
        hi = np.array([C[:, 0].max(), C[:, 1].max(), max(C[:, 2].max(), 0.5)])
    else:
        lo, hi = check_array(bounds, name="bounds", shape=(2, 3))
    k = len(cams)

    def votes(X: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        inside = np.zeros((k, len(X)), bool)   # projects inside camera's image and its silhouette
        seen = np.zeros((k, len(X)), bool)     # projects inside camera's image, in front of it
        for j, (c, m) in enumerate(zip(cams, ms)):
            uvf = c.project(X)
            ok = (c.depth(X) > 0) & np.all(np.abs(uvf) < 1e7, axis=1)  # False for NaN too
            uv = np.zeros(uvf.shape, np.int64)
            uv[ok] = np.rint(uvf[ok])
            ok &= (uv[:, 0] >= 0) & (uv[:, 1] >= 0) & (uv[:, 0] < c.width) & (uv[:, 1] < c.height)
            seen[j] = ok
            inside[j, ok] = m[uv[ok, 1], uv[ok, 0]]
        return inside, seen

    def grid(lo_: np.ndarray, hi_: np.ndarray, steps: int) -> tuple[np.ndarray, float]:
        size = float(np.max(hi_ - lo_))
        h = size / steps if size > 0 else 1.0
        axes = [np.arange(a + h / 2, b, h) if b - a > h else np.array([(a + b) / 2]) for a, b in zip(lo_, hi_)]
        X = np.stack(np.meshgrid(*axes, indexing="ij"), axis=-1).reshape(-1, 3)
        return X, h

    X, h = grid(lo, hi, 48)
    inside, seen = votes(X)
    against = (seen & ~inside).sum(axis=0)
    keep = (seen.sum(axis=0) >= max(2, k - 1)) & (against <= 1) & (inside.sum(axis=0) >= 2)
    if not keep.any():
        return SilhouetteAgreement(np.full(k, np.nan), 0, h)
    lo2, hi2 = X[keep].min(axis=0) - 2 * h, X[keep].max(axis=0) + 2 * h
    X, h = grid(lo2, hi2, n)
    inside, seen = votes(X)
    against = seen & ~inside
    hull = int(np.count_nonzero(inside.all(axis=0)))  # seen by every camera, inside every silhouette
    agreement = np.full(k, np.nan)
    for i in range(k):
        others = [j for j in range(k) if j != i]
        # leave one more camera out too (it may be the one that disagrees): the best agreement counts
        subsets = [others] if len(others) < 3 else [[j for j in others if j != x] for x in others]
        best = np.nan
        for sub in subsets:
            h_i = ~against[sub].any(axis=0) & (inside[sub].sum(axis=0) >= 2) & seen[i]
            if h_i.any():
                a = float(inside[i, h_i].mean())
                best = a if not best >= a else best
        agreement[i] = best
    return SilhouetteAgreement(agreement, hull, h)


def cameras_all_foreground(frames: Any) -> list[str]:
    """Cameras whose silhouette is all foreground (:func:`mask_content_problem`) in every
    frame checked where they have one, over two frames or more: a dead camera (black
    images), a wrong clean plate. Such a mask says nothing about the person, and its XOR
    energy pulls the model to fill the image. (All background is kept: a camera that does
    not see the person says where the person is not.)

    Parameters
    ----------
    frames : mapping of int to (names, masks)
        As for :func:`silhouette_problems`.

    Returns
    -------
    list of str
        In the order the frames name them.
    """
    seen: dict[str, list[bool]] = {}
    for f in sorted(frames):
        names, masks = frames[f]
        for c, m in zip(names, masks):
            seen.setdefault(c, []).append(mask_content_problem(m) == "all foreground")
    return [c for c, full in seen.items() if len(full) >= 2 and all(full)]


def frames_text(frames: Sequence[int], shown: int = 5) -> str:
    """``'0, 1, 2, 3, 4, ...'``: the first ``shown`` frame numbers of a message, and an
    ellipsis when there are more."""
    return ", ".join(map(str, frames[:shown])) + (", ..." if len(frames) > shown else "")


def silhouette_problems(frames: Any, cameras: Any, *, min_agreement: float = 0.4) -> tuple[list[str], str | None]:
    """What a user should be told about a take's silhouettes before fitting to them.

    Parameters
    ----------
    frames : mapping of int to (names, masks)
        Per frame checked, the camera names and their ``(h, w)`` bool silhouettes (as
        ``studiocap.silhouettes.frame_silhouettes`` gives them).
    cameras : mapping of str to toolkit.camera.Camera (e.g. a Rig)
    min_agreement : float
        A camera whose :func:`silhouette_agreement` stays below this, and below half the
        median of the others, in most frames checked is said to disagree.

    Returns
    -------
    warnings : list of str
        One line per camera: masks all foreground, all background, or silhouettes that
        disagree with the other cameras' (a voxel-carving test through the rig).
    refusal : str or None
        Set when nothing sensible can be fitted: every mask of every frame checked is
        all background (no person anywhere) or all foreground, or in most frames checked
        the silhouettes agree on no point in space (an empty visual hull), naming the
        cameras without which they would.
    """
    per_cam: dict[str, dict[str, list[int]]] = {}
    low: dict[str, list[int]] = {}
    empty_hull: list[int] = []  # frames whose silhouettes agree on no point in space
    blamed: dict[str, list[int]] = {}  # cameras without which they would
    all_kinds: set[str | None] = set()
    checked = sorted(frames)
    for f in checked:
        names, masks = frames[f]
        kinds = []
        for c, m in zip(names, masks):
            k = mask_content_problem(m)
            kinds.append(k)
            all_kinds.add(k)
            if k is not None:
                per_cam.setdefault(c, {}).setdefault(k, []).append(int(f))
        usable = [i for i, k in enumerate(kinds) if k is None]
        if len(usable) >= 2 and silhouette_agreement(masks, [cameras[c] for c in names]).hull_voxels == 0:
            empty_hull.append(int(f))
            for i, c in enumerate(names):
                kept = [j for j in range(len(names)) if j != i]
                if silhouette_agreement([masks[j] for j in kept], [cameras[names[j]] for j in kept]).hull_voxels > 0:
                    blamed.setdefault(c, []).append(int(f))
        if len(usable) >= 4:  # with fewer, two cameras facing each other cannot be told apart
            cams = [cameras[names[i]] for i in usable]
            agr = silhouette_agreement([masks[i] for i in usable], cams).agreement
            for j, i in enumerate(usable):
                rest = np.delete(agr, j)
                rest = rest[np.isfinite(rest)]
                if np.isfinite(agr[j]) and rest.size and agr[j] < min_agreement and agr[j] < 0.5 * float(np.median(rest)):
                    low.setdefault(names[i], []).append(int(f))
    if checked and all_kinds == {"all background"}:
        return [], (f"every camera's silhouette is empty (all background) in the frames checked {checked[:6]}: no "
                    "person to reconstruct (check the masks or the clean plates)")
    if checked and all_kinds == {"all foreground"}:
        return [], (f"every camera's silhouette covers the whole image (all foreground) in the frames checked "
                    f"{checked[:6]} (check the masks or the clean plates)")
    if checked and 2 * len(empty_hull) >= len(checked):
        why = "; ".join(f"without camera {c!r} they do in {len(fr)} of them" for c, fr in blamed.items())
        return [], (f"the silhouettes agree on no point in space (an empty visual hull through rig.toml) in "
                    f"{len(empty_hull)} of the {len(checked)} frames checked ({frames_text(empty_hull)})"
                    + (f"; {why} (check that camera's masks, clean plate and calibration)" if why else
                       " (check rig.toml and the masks)"))
    out = []
    for c, by_kind in per_cam.items():
        for k, frs in by_kind.items():
            out.append(f"camera {c!r}: masks {k} in {len(frs)} of the {len(checked)} frames checked ({frames_text(frs)})")
    for c, frs in low.items():
        if 2 * len(frs) >= len(checked):
            out.append(f"camera {c!r}: silhouettes disagree with the other cameras' in {len(frs)} of the {len(checked)} "
                       f"frames checked ({frames_text(frs)}; voxel carving through the rig): a wrong camera in rig.toml, "
                       "masks of another camera or frame, or a moved camera")
    return out, None


def _scalar(x: Any, name: str) -> float:
    if isinstance(x, bool):
        raise TypeError(f"{name} must be a number, got bool")
    try:
        v = float(x)
    except (TypeError, ValueError):
        raise TypeError(f"{name} must be a number, got {type(x).__name__} {x!r}") from None
    if not np.isfinite(v):
        raise ValueError(f"{name} must be finite, got {x!r}")
    return v

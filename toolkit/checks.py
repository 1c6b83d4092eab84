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
from typing import Any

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
    "Progress",
]

#: The one progress callback of every long operation (fit, refine, calib, ingest,
#: simulate): it receives one human-readable line per step, without a trailing
#: newline. Library functions take ``progress: Progress | None = None`` (None is
#: silent) and never print; the command line decides the display (prefix, stderr).
#: :func:`check_progress` turns a bool, None or a callable into one.
Progress = Callable[[str], None]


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
    if raw.dtype == object or not (np.issubdtype(raw.dtype, np.number) or raw.dtype == bool):
        raise TypeError(f"{name} must be a numeric array, got dtype {raw.dtype}")
    if np.issubdtype(raw.dtype, np.complexfloating):  # numpy would drop the imaginary part
        raise TypeError(f"{name} must be real, got dtype {raw.dtype}")
    target = np.dtype(dtype)
    if np.issubdtype(target, np.integer) and np.issubdtype(raw.dtype, np.floating):
        if raw.size and (not np.all(np.isfinite(raw)) or np.any(raw != np.round(raw))):
            raise TypeError(f"{name} must hold integers, got non-integral values of dtype {raw.dtype}")
    arr = np.array(raw, dtype=target, copy=True)
    if shape is not None:
        if arr.ndim != len(shape) or any(s is not None and s != a for s, a in zip(shape, arr.shape)):
            raise ValueError(f"{name} must have shape {_shape_str(shape)}, got {arr.shape}")
    if not allow_empty and arr.size == 0:
        raise ValueError(f"{name} must not be empty, got shape {arr.shape}")
    if finite and np.issubdtype(target, np.floating) and arr.size and not np.all(np.isfinite(arr)):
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

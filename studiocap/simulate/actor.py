"""The simulated actor: a true body shape, dynamic surface detail and a clothed albedo.

Ground truth for the paper's pipeline (Sect. 5-7) must differ from what the pipeline
starts from, in the ways the paper recovers:

- :func:`true_shape`: the body model's template with seeded, plausible bone scales
  (within about +-8 %, left and right nearly equal, a common stature factor) and
  B-spline FFD control values (within about +-12 %, smooth along each curve), what
  skeleton adaptation and the spatio-temporal FFD fit (Sect. 6) must find;
- :func:`dynamic_detail`: per-frame displacements along the template normals (the
  model's normal displacement layer) that silhouettes alone cannot explain, what the
  colour-consistency refinement (Sect. 7) must find: a muscle bulge on the front of the
  upper arms and thighs driven by elbow and knee flexion, and cloth ripples travelling
  up and around the torso. Amplitudes 5-15 mm, smooth over the surface (products of
  sines and smoothstep windows in rest-pose coordinates, zero at the segment ends);
- :func:`actor_albedo`: a Lambertian reflectance with clothing regions (hair, skin,
  a plaid shirt with short sleeves, jeans, a belt, shoes) and a mid-frequency pattern
  (2-10 cm), evaluated procedurally at rest-pose (template) coordinates so texture
  follows the body and is finer than the mesh (``toolkit.scene``'s ``albedo``
  callback). Colours are saturated or dark, unlike the grey studio, as clothes for
  background subtraction would be chosen.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np

from toolkit.body.ffd import N_CONTROLS, N_CURVES
from toolkit.body.model import BodyModel, BodyShape
from toolkit.body.skeleton import PARAM_NAMES, SEGMENT_JOINT, SEGMENT_MIRROR, SEGMENT_NAMES, check_pose
from toolkit.checks import check_nonnegative, check_rng

__all__ = ["true_shape", "dynamic_detail", "actor_albedo", "clothing_albedo", "REGIONS", "vertex_regions", "axial_coordinate"]

_SEG = {n: i for i, n in enumerate(SEGMENT_NAMES)}
_PI = {n: i for i, n in enumerate(PARAM_NAMES)}

#: Clothing regions of :func:`vertex_regions` (index = label).
REGIONS = ("hair", "skin", "shirt", "trousers", "belt", "shoes")


def true_shape(
    model: BodyModel,
    *,
    bone_scale_spread: float = 0.08,
    ffd_spread: float = 0.12,
    rng: np.random.Generator | int | None = 0,
) -> BodyShape:
    """A plausible actor that differs from the template.

    Parameters
    ----------
    model : BodyModel
    bone_scale_spread : float
        Bone scales lie in ``1 +- bone_scale_spread``: a common stature factor (half the
        spread) times a per-segment factor, left and right within 1 % of each other.
    ffd_spread : float
        FFD control values lie in ``1 +- ffd_spread``, smooth along each curve
        (neighbouring controls correlated), mirrored sides similar.
    rng : Generator, int or None

    Returns
    -------
    BodyShape
        ``displacements`` None.
    """
    if not isinstance(model, BodyModel):
        raise TypeError(f"model must be a BodyModel, got {type(model).__name__}")
    bs = check_nonnegative(bone_scale_spread, name="bone_scale_spread")
    fs = check_nonnegative(ffd_spread, name="ffd_spread")
    if bs >= 0.5 or fs >= 0.5:
        raise ValueError(f"bone_scale_spread and ffd_spread must be < 0.5, got {bs} and {fs}")
    gen = check_rng(rng)
    n = len(SEGMENT_NAMES)
    stature = gen.uniform(-0.5, 0.5) * bs
    own = gen.uniform(-0.5, 0.5, n) * bs
    ffd_raw = gen.uniform(-1.0, 1.0, (n, N_CURVES, N_CONTROLS + 2))
    asym = gen.uniform(-0.01, 0.01, n)
    ffd_asym = gen.uniform(-0.2, 0.2, (n, N_CURVES, N_CONTROLS))
    for s, name in enumerate(SEGMENT_NAMES):  # mirrored segments share their draw
        if name.endswith("_r"):
            own[s] = own[SEGMENT_MIRROR[s]]
            ffd_raw[s] = ffd_raw[SEGMENT_MIRROR[s]]
    scales = np.clip((1 + stature) * (1 + own + asym) , 1 - bs, 1 + bs)
    # smooth along the curve: moving average over three neighbours of a longer draw
    smooth = (ffd_raw[..., :-2] + ffd_raw[..., 1:-1] + ffd_raw[..., 2:]) / 3.0
    smooth = smooth / max(np.abs(smooth).max(), 1e-12)
    ffd = 1.0 + fs * np.clip(smooth + ffd_asym * 0.25, -1.0, 1.0)
    return BodyShape(bone_scales=scales, ffd=ffd, displacements=None)


def axial_coordinate(model: BodyModel) -> np.ndarray:
    """Per vertex the position along its segment's axis, 0 at the segment's lowest and 1
    at its highest template point (the FFD parameter ``t``), (n,) float64."""
    t = model.template
    seg = model.vertex_segment
    J = model.skeleton.joints[np.asarray(SEGMENT_JOINT)[seg]]
    axis = t.frames[seg, 0]
    h = np.einsum("ij,ij->i", model.rest_vertices - J, axis)
    lo, hi = t.t_ranges[seg, 0], t.t_ranges[seg, 1]
    return np.clip((h - lo) / np.maximum(hi - lo, 1e-9), 0.0, 1.0)


def _window(t: np.ndarray, a: float, b: float) -> np.ndarray:
    """Smooth bump: 0 outside [a, b], rising and falling with sin^2, 1 at the middle."""
    x = np.clip((t - a) / (b - a), 0.0, 1.0)
    return np.sin(np.pi * x) ** 2


def dynamic_detail(
    model: BodyModel,
    pose: Any,
    *,
    time_s: float,
    bulge_m: float = 0.012,
    ripple_m: float = 0.008,
) -> np.ndarray:
    """Per-vertex displacement along the template normals for one frame, (n,) [m].

    Parameters
    ----------
    model : BodyModel
    pose : (35,) float
        The frame's pose; elbow and knee flexion drive the muscle bulges.
    time_s : float
        The frame's time [s]; the torso ripples travel with it (0.7 Hz, wavelength 0.11 m).
    bulge_m : float
        Bulge at full flexion (elbow 90 degrees, knee 60 degrees) [m].
    ripple_m : float
        Amplitude of the cloth ripples [m].

    Returns
    -------
    (n,) float64
        Positive outwards; ``BodyShape(..., displacements=d)`` applies it.
    """
    if not isinstance(model, BodyModel):
        raise TypeError(f"model must be a BodyModel, got {type(model).__name__}")
    p = check_pose(pose)
    t_s = float(time_s)
    if not np.isfinite(t_s):
        raise ValueError(f"time_s must be finite, got {time_s!r}")
    bulge = check_nonnegative(bulge_m, name="bulge_m")
    ripple = check_nonnegative(ripple_m, name="ripple_m")
    seg = model.vertex_segment
    X = model.rest_vertices
    N = model.rest_normals
    frames = model.template.frames[seg]  # rows e_axis, e_front, e_left per vertex
    front = np.einsum("ij,ij->i", N, frames[:, 1])
    t = axial_coordinate(model)
    d = np.zeros(model.n_vertices)
    for side in ("l", "r"):
        flex_elbow = np.clip(p[_PI[f"elbow_{side}_rx"]] / (np.pi / 2), 0.0, 1.0)
        flex_knee = np.clip(-p[_PI[f"knee_{side}_rx"]] / (np.pi / 3), 0.0, 1.0)
        for segname, flex, (a, b) in ((f"upper_arm_{side}", flex_elbow, (0.2, 0.85)),
                                      (f"thigh_{side}", flex_knee, (0.25, 0.9))):
            v = seg == _SEG[segname]
            # biceps / quadriceps: a bump on the front that swells with flexion
            d[v] += bulge * flex * _window(t[v], a, b) * np.clip(front[v], 0.0, None) ** 2
    torso = np.isin(seg, [_SEG["pelvis"], _SEG["abdomen"], _SEG["thorax"]])
    q = X[torso]
    root = model.skeleton.joints[0]
    angle = np.arctan2(q[:, 1] - root[1], q[:, 0] - root[0])
    z = q[:, 2]
    wave = np.sin(2 * np.pi * (z / 0.11 - 0.7 * t_s) + 2.0 * angle)
    # ripples between the belt and the chest, fading out smoothly at both ends
    d[torso] += ripple * wave * _window(z, 0.93, 1.42)
    return d


def vertex_regions(model: BodyModel) -> np.ndarray:
    """Clothing region of every template vertex, (n,) int (indices into :data:`REGIONS`)."""
    return _regions(model, model.rest_vertices, model.vertex_segment)


def _regions(model: BodyModel, X: np.ndarray, seg: np.ndarray) -> np.ndarray:
    J = model.skeleton.joints
    head_c = J[4]
    out = np.full(len(X), REGIONS.index("skin"), np.int64)
    name = np.asarray(SEGMENT_NAMES)[seg]
    is_ = lambda *names: np.isin(name, names)  # noqa: E731
    out[is_("thorax", "abdomen")] = REGIONS.index("shirt")
    out[is_("pelvis", "thigh_l", "thigh_r", "shank_l", "shank_r")] = REGIONS.index("trousers")
    out[is_("foot_l", "foot_r")] = REGIONS.index("shoes")
    # short sleeves: the upper arm from the shoulder to 60 % of its length
    for side in ("l", "r"):
        v = seg == _SEG[f"upper_arm_{side}"]
        sh, el = J[5 if side == "l" else 6], J[7 if side == "l" else 8]
        u = el - sh
        frac = (X[v] - sh) @ u / (u @ u)
        out[np.flatnonzero(v)[frac < 0.6]] = REGIONS.index("shirt")
    # belt: a band around the waist on the trousers
    belt = is_("pelvis") & (X[:, 2] > J[0, 2] + 0.03) & (X[:, 2] < J[0, 2] + 0.075)
    out[belt] = REGIONS.index("belt")
    # hair: the top and the back of the head
    hd = is_("head")
    rel = X - head_c
    hair = hd & ((rel[:, 2] > 0.02) | ((rel[:, 1] < -0.03) & (rel[:, 2] > -0.07)))
    out[hair] = REGIONS.index("hair")
    return out


def _waves(p: np.ndarray, period_m: float, seed: int, n: int = 4) -> np.ndarray:
    gen = np.random.default_rng(seed)
    dirs = gen.normal(size=(n, 3))
    dirs /= np.linalg.norm(dirs, axis=1, keepdims=True)
    ph = gen.uniform(0, 2 * np.pi, n)
    # einsum, not @: numpy's BLAS product with an inner dimension of 3 is slow under load
    return np.sin(np.einsum("ij,kj->ik", p, dirs * (2 * np.pi / period_m)) + ph).mean(axis=1)


def actor_albedo(model: BodyModel) -> Callable[[np.ndarray, np.ndarray], np.ndarray]:
    """The actor's reflectance as a ``toolkit.scene`` albedo callback.

    Returns
    -------
    callable
        ``albedo(rest_points (k, 3) [m], face_ids (k,)) -> (k, 3)`` in [0, 1], where
        ``rest_points`` are the hit points in template (rest-pose) coordinates, i.e.
        ``model.rest_vertices`` interpolated with the hit's barycentrics, and
        ``face_ids`` index ``model.faces``.
    """
    if not isinstance(model, BodyModel):
        raise TypeError(f"model must be a BodyModel, got {type(model).__name__}")
    face_seg = model.vertex_segment[model.faces[:, 0]]
    return clothing_albedo(lambda X, fid: _regions(model, X, face_seg[fid]))


_COLORS = {
    "hair": np.array([0.20, 0.12, 0.07]),
    "skin": np.array([0.86, 0.60, 0.46]),
    "shirt_a": np.array([0.78, 0.14, 0.12]),  # red
    "shirt_b": np.array([0.92, 0.68, 0.10]),  # ochre
    "shirt_c": np.array([0.10, 0.12, 0.30]),  # dark blue
    "trousers": np.array([0.17, 0.25, 0.55]),
    "belt": np.array([0.30, 0.16, 0.06]),
    "shoes": np.array([0.10, 0.07, 0.06]),
}


def clothing_albedo(
    regions: Callable[[np.ndarray, np.ndarray], np.ndarray],
) -> Callable[[np.ndarray, np.ndarray], np.ndarray]:
    """The clothed reflectance of any actor as a ``toolkit.scene`` albedo callback.

    Parameters
    ----------
    regions : callable
        ``regions(rest_points (k, 3) [m], face_ids (k,)) -> (k,) int``: the clothing
        region (index into :data:`REGIONS`) of each hit point.

    Returns
    -------
    callable
        ``albedo(rest_points (k, 3) [m], face_ids (k,)) -> (k, 3)`` in [0, 1]: per region
        a colour and a pattern evaluated at the rest-pose point (plaid shirt, woven
        trousers, skin, hair, shoes, belt).
    """
    if not callable(regions):
        raise TypeError(f"regions must be callable, got {type(regions).__name__}")
    cols = _COLORS

    def albedo(points: np.ndarray, face_ids: np.ndarray) -> np.ndarray:
        X = np.asarray(points, dtype=np.float64)
        fid = np.asarray(face_ids, dtype=np.int64)
        reg = np.asarray(regions(X, fid), dtype=np.int64)
        out = np.empty((len(X), 3))
        for r, name in enumerate(REGIONS):
            v = reg == r
            if not v.any():
                continue
            q = X[v]
            if name == "shirt":
                # plaid: ochre bands across (z) and along (x, y), thin dark blue lines
                bz = 0.5 + 0.5 * np.sin(2 * np.pi * q[:, 2] / 0.09)
                bx = 0.5 + 0.5 * np.sin(2 * np.pi * (q[:, 0] + q[:, 1]) / 0.09)
                band = np.clip((np.maximum(bz, bx) - 0.75) / 0.1, 0, 1)[:, None]
                line = (np.abs(np.sin(2 * np.pi * q[:, 2] / 0.045)) < 0.12)[:, None]
                c = (1 - band) * cols["shirt_a"] + band * cols["shirt_b"]
                out[v] = np.where(line, cols["shirt_c"], c)
            elif name == "trousers":
                out[v] = cols["trousers"] * (1.0 + 0.22 * _waves(q, 0.035, 7))[:, None]
            elif name == "skin":
                out[v] = cols["skin"] * (1.0 + 0.05 * _waves(q, 0.05, 11))[:, None]
            elif name == "hair":
                out[v] = cols["hair"] * (1.0 + 0.3 * _waves(q, 0.02, 13))[:, None]
            elif name == "shoes":
                out[v] = cols["shoes"] * (1.0 + 0.25 * _waves(q, 0.03, 17))[:, None]
            else:
                out[v] = cols["belt"] * (1.0 + 0.15 * np.sin(2 * np.pi * q[:, 0] / 0.03))[:, None]
        return np.clip(out, 0.0, 1.0)

    return albedo

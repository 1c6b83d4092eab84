"""Procedural template geometry of the 16 body segments (de Aguiar et al. 2005, Sect. 5).

No third-party assets: each segment is generated in code as a closed, watertight,
manifold, capsule-like triangle mesh around its bone axis. Its cross-sections are
ellipses whose half-width (along the segment's left direction ``e_left``), half-depth
(along its front direction ``e_front``) and centre offset vary along the axis according
to a hand-made anthropometric profile (:data:`SEGMENT_PROFILES`: torso wider than deep,
calf behind the shin, chin in front of the neck, flat hands and feet); both ends close
with rounded caps ending in a pole vertex. Neighbouring segments overlap at the joints,
as in the paper's segmented model.

Each segment's frame: ``e_axis`` along its bone (from its joint to the bone end, see
:mod:`.skeleton`), ``e_front`` the actor's front (+Y) made perpendicular to the axis
(for the feet, whose bone runs forward, the dorsal direction +Z), ``e_left`` the actor's
left (-X) made perpendicular to both.

Faces are counter-clockwise seen from outside (outward normals). All segments are
concatenated, in :data:`~.skeleton.SEGMENT_NAMES` order, into one ``(V, F)`` with a
per-vertex segment label.

Resolution: ``resolution`` is the number of vertices around the widest cross-section
of the thorax; every segment is meshed with about the same edge length (that
perimeter / ``resolution``), so the vertex count grows as ``resolution**2``.
"""

from __future__ import annotations

from typing import Any, NamedTuple

import numpy as np
from scipy.interpolate import PchipInterpolator

from ..checks import check_int
from .skeleton import SEGMENT_JOINT, SEGMENT_NAMES, Skeleton

__all__ = ["SEGMENT_PROFILES", "PROFILE_BONE_LENGTHS", "DEFAULT_RESOLUTION", "MIN_RESOLUTION", "MAX_RESOLUTION", "Template", "segment_frames", "capsule_mesh", "build_template"]

DEFAULT_RESOLUTION = 64
MIN_RESOLUTION = 8
#: Above this the mesh (about 4 x resolution**2 vertices) outgrows any fit's memory and time.
MAX_RESOLUTION = 256

# Profile keypoints per segment: (h, half_width, half_depth, front_offset, lateral_offset)
# [m], h along the bone axis from the segment's joint; a lateral offset moves the
# section away from the body's midline (mirrored between the sides). Then the cap
# lengths [m] at the low and high end of h.
_P = tuple[tuple[tuple[float, float, float, float, float], ...], float, float]
SEGMENT_PROFILES: dict[str, _P] = {
    "pelvis": (
        ((-0.15, 0.125, 0.085, -0.010, 0.0), (-0.10, 0.160, 0.105, -0.015, 0.0), (-0.04, 0.176, 0.112, -0.015, 0.0),
         (0.03, 0.170, 0.105, -0.005, 0.0), (0.10, 0.155, 0.097, 0.005, 0.0), (0.17, 0.147, 0.093, 0.010, 0.0)),
        0.06, 0.04),
    "abdomen": (
        ((-0.06, 0.150, 0.095, 0.008, 0.0), (0.00, 0.144, 0.096, 0.012, 0.0), (0.08, 0.142, 0.097, 0.016, 0.0),
         (0.16, 0.150, 0.102, 0.018, 0.0), (0.22, 0.156, 0.106, 0.018, 0.0)),
        0.04, 0.04),
    "thorax": (
        ((-0.05, 0.152, 0.102, 0.018, 0.0), (0.04, 0.160, 0.112, 0.022, 0.0), (0.12, 0.172, 0.116, 0.022, 0.0),
         (0.175, 0.192, 0.104, 0.012, 0.0), (0.215, 0.182, 0.090, 0.004, 0.0), (0.25, 0.140, 0.074, 0.000, 0.0),
         (0.28, 0.090, 0.062, -0.004, 0.0), (0.31, 0.062, 0.056, -0.006, 0.0)),
        0.04, 0.035),
    "head": (
        ((-0.05, 0.060, 0.060, 0.000, 0.0), (0.00, 0.057, 0.058, 0.000, 0.0), (0.04, 0.056, 0.058, 0.006, 0.0),
         (0.07, 0.066, 0.080, 0.020, 0.0), (0.10, 0.074, 0.094, 0.016, 0.0), (0.15, 0.078, 0.100, 0.010, 0.0),
         (0.25, 0.076, 0.096, 0.000, 0.0)),
        0.02, 0.11),
    "upper_arm": (
        ((-0.06, 0.052, 0.054, 0.000, 0.0), (0.00, 0.058, 0.058, 0.000, 0.0), (0.06, 0.054, 0.054, 0.000, 0.0),
         (0.15, 0.048, 0.049, 0.000, 0.0), (0.26, 0.042, 0.044, 0.000, 0.0), (0.33, 0.039, 0.042, 0.000, 0.0)),
        0.06, 0.04),
    "forearm": (
        ((-0.04, 0.038, 0.040, 0.000, 0.0), (0.03, 0.042, 0.046, 0.000, 0.0), (0.10, 0.039, 0.043, 0.000, 0.0),
         (0.20, 0.030, 0.035, 0.000, 0.0), (0.27, 0.021, 0.031, 0.000, 0.0)),
        0.03, 0.03),
    "hand": (
        ((-0.02, 0.018, 0.028, 0.000, 0.0), (0.03, 0.017, 0.041, 0.000, 0.0), (0.09, 0.015, 0.044, 0.000, 0.0),
         (0.12, 0.013, 0.042, 0.000, 0.0), (0.17, 0.011, 0.038, 0.000, 0.0), (0.20, 0.009, 0.032, 0.000, 0.0)),
        0.02, 0.03),
    "thigh": (
        ((-0.08, 0.075, 0.080, 0.000, 0.000), (-0.02, 0.086, 0.088, 0.003, 0.005), (0.08, 0.081, 0.083, 0.005, 0.008),
         (0.20, 0.070, 0.072, 0.005, 0.006), (0.32, 0.058, 0.060, 0.003, 0.002), (0.42, 0.050, 0.052, 0.000, 0.0),
         (0.46, 0.048, 0.050, 0.000, 0.0)),
        0.05, 0.04),
    "shank": (
        ((-0.04, 0.048, 0.050, 0.000, 0.0), (0.03, 0.050, 0.052, -0.004, 0.0), (0.12, 0.052, 0.058, -0.012, 0.0),
         (0.22, 0.045, 0.050, -0.010, 0.0), (0.33, 0.033, 0.035, -0.003, 0.0), (0.40, 0.032, 0.035, 0.000, 0.0),
         (0.44, 0.030, 0.040, -0.005, 0.0)),
        0.03, 0.03),
    "foot": (
        ((-0.06, 0.030, 0.035, -0.040, 0.0), (-0.02, 0.033, 0.045, -0.035, 0.0), (0.05, 0.038, 0.040, -0.040, 0.003),
         (0.12, 0.045, 0.028, -0.052, 0.006), (0.17, 0.043, 0.018, -0.062, 0.006), (0.20, 0.035, 0.014, -0.066, 0.005)),
        0.03, 0.03),
}  # fmt: skip
"""Anthropometric profile of each segment kind (left and right share one)."""

#: Rest bone length [m] the thigh and shank profiles were drawn for (a knee at 0.48 m);
#: :func:`build_template` stretches their heights ``h`` to the skeleton's own bones, so the
#: default skeleton's knee at the adult norm (0.50 m, 0.286 H: issue 13 in
#: ``docs/EXPERIMENTS.md``) and any other skeleton get legs without gaps or overlaps. The
#: other segments keep their profiles as drawn.
PROFILE_BONE_LENGTHS: dict[str, float] = {"thigh": 0.42, "shank": float(np.hypot(0.40, 0.01))}


def _kind(segment: str) -> str:
    return segment[:-2] if segment.endswith(("_l", "_r")) else segment


class Template(NamedTuple):
    """The rest-pose template mesh of the whole body.

    Attributes
    ----------
    V : (n, 3) float64
        Rest vertex positions [m] (world, rest pose of the skeleton).
    F : (m, 3) int64
        Triangles, counter-clockwise seen from outside.
    vertex_segment : (n,) int64
        Segment index of each vertex (:data:`~.skeleton.SEGMENT_NAMES`).
    vertex_ranges : (16, 2) int64
        ``[start, stop)`` of each segment's vertices (segments are contiguous).
    face_ranges : (16, 2) int64
        ``[start, stop)`` of each segment's faces.
    frames : (16, 3, 3) float64
        Per segment the rows ``e_axis, e_front, e_left`` (unit, orthonormal).
    t_ranges : (16, 2) float64
        Axial distance from the segment's joint of its lowest and highest point [m]:
        the FFD parameter ``t`` runs from 0 to 1 over it.
    """

    V: np.ndarray
    F: np.ndarray
    vertex_segment: np.ndarray
    vertex_ranges: np.ndarray
    face_ranges: np.ndarray
    frames: np.ndarray
    t_ranges: np.ndarray


def segment_frames(skeleton: Skeleton) -> np.ndarray:
    """Per-segment frames ``(e_axis, e_front, e_left)`` of the rest skeleton, (16, 3, 3).

    ``e_axis`` runs from the segment's joint to its bone end; ``e_front`` is +Y (+Z for
    the feet) and ``e_left`` is -X, each made perpendicular to the previous ones.
    """
    out = np.empty((len(SEGMENT_NAMES), 3, 3))
    for s, name in enumerate(SEGMENT_NAMES):
        u = skeleton.bone_vectors[s] / skeleton.bone_lengths[s]
        f = np.array([0.0, 0.0, 1.0]) if _kind(name) == "foot" else np.array([0.0, 1.0, 0.0])
        f = f - (f @ u) * u
        f /= np.linalg.norm(f)
        left = np.array([-1.0, 0.0, 0.0])
        left = left - (left @ u) * u - (left @ f) * f
        left /= np.linalg.norm(left)
        out[s] = (u, f, left)
    return out


def _ellipse_perimeter(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    # Ramanujan's approximation; exact for circles, within 0.5 % for our aspect ratios.
    return np.pi * (3 * (a + b) - np.sqrt((3 * a + b) * (a + 3 * b)))


def capsule_mesh(
    profile: Any,
    *,
    caps: tuple[float, float],
    edge_length: float,
    min_around: int = 6,
    min_rings: int = 3,
) -> tuple[np.ndarray, np.ndarray]:
    """A closed capsule-like tube around the z axis with a varying elliptical section.

    Parameters
    ----------
    profile : (k, 5) float
        Keypoints ``(h, a, b, c, d)`` with strictly increasing ``h`` [m]: at height
        ``h`` the section is the ellipse centred at ``(x, y) = (d, c)`` with half-axes
        ``a`` along x and ``b`` along y [m]. Interpolated by monotone cubic (PCHIP)
        between the keypoints.
    caps : (float, float)
        Lengths [m] of the rounded (circular-profile) caps at the low and high end; the
        section shrinks to a pole vertex at each end.
    edge_length : float
        Target edge length [m].
    min_around, min_rings : int
        Lower bounds on vertices per ring and number of rings.

    Returns
    -------
    V : (n, 3) float64
        Vertices in the local frame (x, y as above, z = h) [m]: ``rings * around + 2``.
    F : (m, 3) int64
        Triangles, counter-clockwise seen from outside.
    """
    P = np.asarray(profile, dtype=np.float64)
    if P.ndim != 2 or P.shape[1] != 5 or len(P) < 2 or np.any(np.diff(P[:, 0]) <= 0):
        raise ValueError(f"profile must be (k >= 2, 5) with increasing h, got shape {P.shape}")
    h0, h1 = P[0, 0], P[-1, 0]
    c0, c1 = (float(c) for c in caps)
    if not (0 < c0 and 0 < c1 and c0 + c1 <= h1 - h0):
        raise ValueError(f"caps must be > 0 and fit in the profile's length {h1 - h0:.3f} m, got {caps!r}")
    interp = PchipInterpolator(P[:, 0], P[:, 1:], axis=0)

    def cap_factor(h: np.ndarray) -> np.ndarray:
        x0 = np.clip((h - h0) / c0, 0.0, 1.0)
        x1 = np.clip((h1 - h) / c1, 0.0, 1.0)
        return np.sqrt(np.clip(1 - (1 - x0) ** 2, 0, 1)) * np.sqrt(np.clip(1 - (1 - x1) ** 2, 0, 1))

    # Rings evenly spaced in arc length along the meridian of the mean radius, so that
    # the caps get as many rings as their curved length needs.
    hs = np.linspace(h0, h1, 2001)
    prof = interp(hs)
    r = 0.5 * (prof[:, 0] + prof[:, 1]) * cap_factor(hs)
    arc = np.concatenate([[0.0], np.cumsum(np.hypot(np.diff(hs), np.diff(r)))])
    n_rings = max(min_rings, int(round(arc[-1] / edge_length)) - 1)
    ring_h = np.interp(np.linspace(0, arc[-1], n_rings + 2)[1:-1], arc, hs)
    n_around = max(min_around, int(round(_ellipse_perimeter(prof[:, 0], prof[:, 1]).max() / edge_length)))
    n_around += n_around % 2  # even: left/right symmetric sections
    ring = interp(ring_h)
    k = cap_factor(ring_h)
    theta = 2 * np.pi * np.arange(n_around) / n_around
    a, b, c, d = (ring[:, i : i + 1] for i in range(4))
    x = d + a * k[:, None] * np.cos(theta)
    y = c + b * k[:, None] * np.sin(theta)
    z = np.broadcast_to(ring_h[:, None], x.shape)
    ends = interp(np.array([h0, h1]))
    V = np.concatenate(
        [np.stack([x, y, z], axis=-1).reshape(-1, 3), [[ends[0, 3], ends[0, 2], h0], [ends[1, 3], ends[1, 2], h1]]]
    )
    # Faces: counter-clockwise seen from outside for theta counter-clockwise about +z.
    i = np.arange(n_rings - 1)[:, None] * n_around
    j = np.arange(n_around)[None, :]
    jn = (j + 1) % n_around
    v00, v01, v10, v11 = i + j, i + jn, i + n_around + j, i + n_around + jn
    quads = np.concatenate(
        [np.stack([v00, v01, v11], -1).reshape(-1, 3), np.stack([v00, v11, v10], -1).reshape(-1, 3)]
    )
    bottom, top = n_rings * n_around, n_rings * n_around + 1
    last = (n_rings - 1) * n_around
    fan_lo = np.stack([np.full(n_around, bottom), jn.ravel(), j.ravel()], -1)
    fan_hi = np.stack([np.full(n_around, top), last + j.ravel(), last + jn.ravel()], -1)
    F = np.concatenate([fan_lo, quads, fan_hi]).astype(np.int64)
    return V, F


def build_template(skeleton: Skeleton, *, resolution: int = DEFAULT_RESOLUTION) -> Template:
    """Generate the whole-body template in the rest pose of ``skeleton``.

    Parameters
    ----------
    skeleton : Skeleton
        Rest skeleton; each segment is placed at its joint along its bone.
    resolution : int, default 64
        Vertices around the thorax's widest section (>= 8); the default gives a body
        of about 15.5k vertices.

    Returns
    -------
    Template
    """
    if not isinstance(skeleton, Skeleton):
        raise TypeError(f"skeleton must be a Skeleton, got {type(skeleton).__name__}")
    res = check_int(resolution, name="resolution", minimum=MIN_RESOLUTION, maximum=MAX_RESOLUTION)
    thorax = np.asarray(SEGMENT_PROFILES["thorax"][0])
    edge = float(_ellipse_perimeter(thorax[:, 1], thorax[:, 2]).max()) / res
    frames = segment_frames(skeleton)
    Vs, Fs, labels, t_ranges = [], [], [], []
    offset = 0
    for s, name in enumerate(SEGMENT_NAMES):
        prof, cap0, cap1 = SEGMENT_PROFILES[_kind(name)]
        P = np.array(prof, dtype=np.float64)
        drawn = PROFILE_BONE_LENGTHS.get(_kind(name))
        if drawn is not None:
            P[:, 0] *= skeleton.bone_lengths[s] / drawn
        side = 1.0 if name.endswith("_l") else -1.0  # e_left points away from the midline on the left side only
        P[:, 4] *= side
        Vl, Fl = capsule_mesh(P, caps=(cap0, cap1), edge_length=edge)
        u, f, left = frames[s]
        # local (x, y, z) = (left, front, axis)
        Vw = skeleton.joints[SEGMENT_JOINT[s]] + Vl[:, 0:1] * left + Vl[:, 1:2] * f + Vl[:, 2:3] * u
        if np.linalg.det(np.stack([left, f, u], axis=1)) < 0:
            Fl = Fl[:, ::-1]  # the local frame is mirrored: keep the faces' outside outward
        Vs.append(Vw)
        Fs.append(Fl + offset)
        labels.append(np.full(len(Vw), s, dtype=np.int64))
        t_ranges.append((P[0, 0], P[-1, 0]))
        offset += len(Vw)
    V = np.concatenate(Vs)
    F = np.concatenate(Fs)
    nv = np.cumsum([0] + [len(v) for v in Vs])
    nf = np.cumsum([0] + [len(f) for f in Fs])
    out = Template(
        V=V,
        F=F,
        vertex_segment=np.concatenate(labels),
        vertex_ranges=np.stack([nv[:-1], nv[1:]], axis=1),
        face_ranges=np.stack([nf[:-1], nf[1:]], axis=1),
        frames=frames,
        t_ranges=np.array(t_ranges),
    )
    for a in out:
        a.setflags(write=False)
    return out

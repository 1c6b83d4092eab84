"""Motions of the simulated actor: the initialization pose, a walk with a turn, Tai Chi, squats.

Every take of the paper starts with the actor striking the initialization pose for a
short moment, then moving freely (Sect. 3); the paper's showcase is a Tai Chi take.
:func:`actor_motion` builds such a sequence as pose parameter vectors (the 35
parameters of :data:`toolkit.body.skeleton.PARAM_NAMES`, absolute: root translation
[m] and joint angles [rad], all zero = the rest pose = the initialization pose):

- ``init_frames`` frames of the initialization pose (rest pose) at a position in the
  capture area and a facing direction drawn from ``rng``;
- ``'walk'``: arms lower, the actor walks along a circular arc (a turn of about 180
  degrees over four seconds) around the centre of the capture area, legs and arms
  swinging in opposition, the pelvis bobbing so that the straight stance leg stays on
  the floor;
- ``'taichi'``: knees bent, weight shifting from side to side, both arms raised in front
  and circling in opposition ("cloud hands") while the torso twists;
- ``'both'``: the walk, then Tai Chi at the point where the walk ends;
- ``'squat'``: deep knee bends (hips to 95 degrees, knees to 115 degrees, every 3.2 s,
  feet flat and in place, the trunk leaning forward) while both arms, raised in front,
  cross the body and open again (every 2.0 s; the right arm above the left).

Phases are joined by smoothstep cross-fades of 0.6 s, so every parameter is C1 in time.
Every pose is clipped to the joint limits (:func:`toolkit.body.skeleton.clip_to_limits`).
Sign conventions are those of :mod:`toolkit.body.skeleton` (e.g. hip ``rx`` + is
flexion, knee ``rx`` - is flexion, right shoulder ``ry`` + lowers the arm).
"""

from __future__ import annotations

from typing import Any, NamedTuple

import numpy as np

from toolkit.body.skeleton import N_PARAMS, PARAM_NAMES, check_pose, clip_to_limits
from toolkit.checks import check_choice, check_int, check_nonnegative, check_positive, check_rng

__all__ = ["Motion", "MOTIONS", "actor_motion"]

MOTIONS = ("both", "walk", "taichi", "squat", "still")

_I = {n: i for i, n in enumerate(PARAM_NAMES)}
_D = np.pi / 180.0
_FADE_S = 0.6


class Motion(NamedTuple):
    """A pose sequence.

    Attributes
    ----------
    poses : (n_frames, 35) float64
        Pose parameters per frame ([m], [rad]).
    init_frames : list of int
        Frames that show the initialization pose.
    fps : float
        Frame rate [1/s].
    """

    poses: np.ndarray
    init_frames: list[int]
    fps: float


def _smoothstep(x: np.ndarray) -> np.ndarray:
    x = np.clip(x, 0.0, 1.0)
    return x * x * (3.0 - 2.0 * x)


def _ramp_integral(t: np.ndarray, fade: float) -> np.ndarray:
    """Integral of the smoothstep ramp ``s(u / fade)`` from 0 to ``t`` (distance walked at unit speed)."""
    t = np.asarray(t, dtype=float)
    x = np.clip(t / fade, 0.0, 1.0)
    inside = fade * (x**3 - x**4 / 2.0)  # integral of 3x^2 - 2x^3, times fade
    return np.where(t <= fade, inside, fade / 2.0 + (t - fade))


def _lowered_arms(p: np.ndarray, w: np.ndarray, deg: float) -> None:
    # right shoulder ry + lowers the right arm, left shoulder ry - lowers the left arm
    p[:, _I["shoulder_r_ry"]] += w * deg * _D
    p[:, _I["shoulder_l_ry"]] -= w * deg * _D


def _legs_bent(p: np.ndarray, w: np.ndarray, hip_deg: float, knee_deg: float, thigh_m: float, shank_m: float) -> None:
    """Bend both legs, feet flat: hip flexion, knee flexion, ankle dorsiflexion, pelvis lowered."""
    a_h, a_k = w * hip_deg * _D, w * knee_deg * _D
    shank_tilt = a_k - a_h  # forward tilt of the shank
    for s in ("l", "r"):
        p[:, _I[f"hip_{s}_rx"]] += a_h
        p[:, _I[f"knee_{s}_rx"]] -= a_k
        p[:, _I[f"ankle_{s}_rx"]] += shank_tilt
    p[:, _I["root_tz"]] -= thigh_m * (1 - np.cos(a_h)) + shank_m * (1 - np.cos(shank_tilt))


def _squats(p: np.ndarray, w: np.ndarray, t: np.ndarray, heading: np.ndarray, thigh_m: float, shank_m: float) -> None:
    """Deep knee bends with the arms crossing the body (the ``'squat'`` motion)."""
    bend = w * 0.5 * (1.0 - np.cos(2 * np.pi * t / 3.2))
    _legs_bent(p, bend, 95.0, 115.0, thigh_m, shank_m)
    a_h, tilt = 95.0 * _D * bend, 20.0 * _D * bend
    # feet stay in place: the pelvis moves back by as much as the bent legs reach forward
    back = thigh_m * np.sin(a_h) - shank_m * np.sin(tilt)
    p[:, _I["root_tx"]] += back * np.sin(heading)  # forward at heading h is (-sin h, cos h)
    p[:, _I["root_ty"]] -= back * np.cos(heading)
    p[:, _I["spine_rx"]] -= 25.0 * _D * bend  # lean forward for balance
    # arms: raised in front, crossing the body and opening again
    lift = w * _smoothstep(t / 1.5)  # arms rise over 1.5 s
    cross = 0.5 * (1.0 - np.cos(2 * np.pi * t / 2.0))
    p[:, _I["shoulder_r_rx"]] += lift * 85.0 * _D
    p[:, _I["shoulder_l_rx"]] += lift * 70.0 * _D
    p[:, _I["shoulder_r_ry"]] += lift * (40.0 * cross - 10.0 * (1 - cross)) * _D
    p[:, _I["shoulder_l_ry"]] -= lift * (40.0 * cross - 10.0 * (1 - cross)) * _D
    p[:, _I["elbow_r_rx"]] += lift * (20.0 + 30.0 * cross) * _D
    p[:, _I["elbow_l_rx"]] += lift * (20.0 + 30.0 * cross) * _D


def actor_motion(
    n_frames: int,
    rest_pose: Any,
    *,
    motion: str = "both",
    fps: float = 25.0,
    init_frames: int = 8,
    walk_radius_m: float = 0.9,
    walk_speed_m_s: float = 0.75,
    area_half_m: float = 2.0,
    clip: bool = True,
    leg_lengths_m: tuple[float, float] | None = None,
    rng: np.random.Generator | int | None = 0,
) -> Motion:
    """The actor's pose sequence: initialization pose, then the chosen motion.

    Parameters
    ----------
    n_frames : int
        Number of frames, >= 1.
    rest_pose : (35,) float
        The actor's rest pose (``BodyModel.rest_pose(shape)``: feet on the floor at the
        origin); its root height is kept, its root x, y and heading replaced.
    motion : {'both', 'walk', 'taichi', 'squat', 'still'}
        What follows the initialization pose ('still' holds it throughout).
    fps : float
        Frame rate [1/s].
    init_frames : int
        Frames of the initialization pose at the start (all frames if fewer).
    walk_radius_m : float
        Radius of the walked arc about the centre of the capture area [m].
    walk_speed_m_s : float
        Walking speed [m/s].
    area_half_m : float
        The capture area is ``[-area_half_m, area_half_m]^2`` [m]; the start position is
        drawn so that the whole motion stays at least 0.5 m inside it.
    clip : bool
        Clip the poses to the joint limits (the motion is designed within them; a turn
        of more than a full circle wraps the heading instead).
    leg_lengths_m : (float, float), optional
        The actor's thigh (hip to knee) and shank (knee to ankle) lengths [m], which keep
        the feet on the floor when the legs bend; default 0.44 and 0.42 times the rest
        root height (the body model's default proportions).
    rng : Generator, int or None
        Draws the start position (the arc's centre) and the initial heading.

    Returns
    -------
    Motion
    """
    n = check_int(n_frames, name="n_frames", minimum=1)
    rest = check_pose(rest_pose, name="rest_pose")
    kind = check_choice(motion, MOTIONS, name="motion")
    rate = check_positive(fps, name="fps")
    n_init = min(check_int(init_frames, name="init_frames", minimum=0), n)
    radius = check_positive(walk_radius_m, name="walk_radius_m")
    speed = check_nonnegative(walk_speed_m_s, name="walk_speed_m_s")
    half = check_positive(area_half_m, name="area_half_m")
    slack = half - 0.5 - radius
    if slack < 0:
        raise ValueError(
            f"walk_radius_m ({radius}) must be at most area_half_m - 0.5 ({half - 0.5}) to stay inside the capture area"
        )
    gen = check_rng(rng)
    centre = gen.uniform(-min(slack, 0.3), min(slack, 0.3), 2)
    u_heading = float(gen.uniform(0.0, 1.0))
    # the actor stands on the arc, facing along it (counter-clockwise turn)
    heading0 = 0.0  # set below, once the total turn is known

    root_z = rest[_I["root_tz"]]
    if leg_lengths_m is None:
        thigh_m, shank_m = 0.44 * root_z, 0.42 * root_z  # leg segment lengths of the default proportions
    else:
        thigh_m, shank_m = (check_positive(x, name="leg_lengths_m") for x in leg_lengths_m)
    leg_m = thigh_m + shank_m

    t = (np.arange(n) - n_init) / rate  # time since the end of the initialization pose [s]
    t_move = np.maximum(t, 0.0)
    P = np.repeat(rest[None], n, axis=0)
    if kind == "still":
        heading0 = -np.pi + 2 * np.pi * u_heading
        # the actor's right at heading h is (cos h, sin h); it stands on the arc
        P[:, _I["root_tx"]] = centre[0] + radius * np.cos(heading0)
        P[:, _I["root_ty"]] = centre[1] + radius * np.sin(heading0)
        P[:, _I["root_rz"]] = heading0
        return Motion(poses=clip_to_limits(P) if clip else P, init_frames=list(range(n)), fps=rate)

    walk_s = 4.0 if kind == "both" else np.inf  # duration of the walk in 'both' [s]
    if kind in ("taichi", "squat"):
        w_walk = np.zeros(n)
        w_tai = _smoothstep(t_move / _FADE_S)
        t_tai = t_move
    elif kind == "walk":
        w_walk = _smoothstep(t_move / _FADE_S)
        w_tai = np.zeros(n)
        t_tai = np.zeros(n)
    else:
        w_tai = _smoothstep((t_move - walk_s) / _FADE_S)
        w_walk = _smoothstep(t_move / _FADE_S) * (1.0 - w_tai)
        t_tai = np.maximum(t_move - walk_s, 0.0)

    # -- where the actor is: along the arc, speed ramping up and down smoothly --------
    if kind in ("taichi", "squat"):
        dist = np.zeros(n)
    elif kind == "walk":
        dist = speed * _ramp_integral(t_move, _FADE_S)
    else:
        up = _ramp_integral(t_move, _FADE_S)
        down = _ramp_integral(np.maximum(t_move - walk_s, 0.0), _FADE_S)
        dist = speed * (up - down)  # speed fades out as Tai Chi fades in
    # the heading parameter is bounded to [-pi, pi]: start where the whole turn fits
    turn = float(dist[-1] / radius)
    heading0 = -np.pi + 1e-3 + u_heading * max(2 * np.pi - 2e-3 - turn, 0.0)
    heading = heading0 + dist / radius
    heading = (heading + np.pi) % (2 * np.pi) - np.pi if turn > 2 * np.pi - 2e-3 else heading
    P[:, _I["root_tx"]] = centre[0] + radius * np.cos(heading0 + dist / radius)
    P[:, _I["root_ty"]] = centre[1] + radius * np.sin(heading0 + dist / radius)
    P[:, _I["root_rz"]] = heading

    # -- walking: gait phase follows the distance walked (stride 1.1 m) ----------------
    phase = 2 * np.pi * dist / 1.1
    g = w_walk
    hip_amp, arm_amp = 24 * _D, 18 * _D
    sw = np.sin(phase)
    P[:, _I["hip_l_rx"]] += g * hip_amp * sw
    P[:, _I["hip_r_rx"]] -= g * hip_amp * sw
    # knee flexes during each leg's swing (when the leg moves forward)
    P[:, _I["knee_l_rx"]] -= g * (5 * _D + 40 * _D * np.clip(np.cos(phase), 0, None) ** 2)
    P[:, _I["knee_r_rx"]] -= g * (5 * _D + 40 * _D * np.clip(-np.cos(phase), 0, None) ** 2)
    P[:, _I["ankle_l_rx"]] += g * 8 * _D * np.cos(phase)
    P[:, _I["ankle_r_rx"]] -= g * 8 * _D * np.cos(phase)
    # pelvis lower when the legs are spread, so the straight stance leg reaches the floor
    P[:, _I["root_tz"]] -= g * (leg_m * (1 - np.cos(hip_amp * sw)) + 0.01)
    # arms down, swinging opposite to the same side's leg
    _lowered_arms(P, g, 33.0)
    P[:, _I["shoulder_l_rx"]] -= g * arm_amp * sw
    P[:, _I["shoulder_r_rx"]] += g * arm_amp * sw
    P[:, _I["elbow_l_rx"]] += g * (15 + 10 * np.clip(-sw, 0, None)) * _D
    P[:, _I["elbow_r_rx"]] += g * (15 + 10 * np.clip(sw, 0, None)) * _D
    P[:, _I["spine_rz"]] += g * 6 * _D * sw  # counter-rotation of the torso
    P[:, _I["neck_rz"]] -= g * 4 * _D * sw

    # -- Tai Chi: cloud hands, slow (period 4 s) ------------------------------------
    w = w_tai if kind != "squat" else np.zeros(n)
    om = 2 * np.pi / 4.0
    c = np.sin(om * t_tai)
    _legs_bent(P, w, 14.0, 30.0, thigh_m, shank_m)
    _lowered_arms(P, w, 20.0)
    lift = _smoothstep(t_tai / 1.5)  # arms rise in front over the first 1.5 s
    P[:, _I["shoulder_l_rx"]] += w * lift * (55 + 25 * c) * _D
    P[:, _I["shoulder_r_rx"]] += w * lift * (55 - 25 * c) * _D
    P[:, _I["elbow_l_rx"]] += w * lift * (45 - 15 * c) * _D
    P[:, _I["elbow_r_rx"]] += w * lift * (45 + 15 * c) * _D
    P[:, _I["wrist_l_ry"]] += w * lift * 15 * c * _D
    P[:, _I["wrist_r_ry"]] += w * lift * 15 * c * _D
    P[:, _I["spine_rz"]] += w * 22 * _D * c
    P[:, _I["chest_rx"]] += w * 4 * _D * np.cos(om * t_tai)
    P[:, _I["neck_rz"]] += w * 15 * _D * c
    # weight shift sideways along the actor's own x axis (its right is +x at heading 0)
    shift = w * 0.06 * c
    P[:, _I["root_tx"]] += shift * np.cos(heading)
    P[:, _I["root_ty"]] += shift * np.sin(heading)
    P[:, _I["spine_ry"]] -= w * 4 * _D * c

    if kind == "squat":
        _squats(P, w_tai, t_tai, heading, thigh_m, shank_m)

    if P.shape != (n, N_PARAMS):  # pragma: no cover - construction guarantees it
        raise RuntimeError("pose array has the wrong shape")
    return Motion(poses=clip_to_limits(P) if clip else P, init_frames=list(range(n_init)), fps=rate)

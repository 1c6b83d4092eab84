"""The kinematic skeleton of the body model (de Aguiar et al. 2005, Sect. 5).

17 joints, 16 segments (bones) and 35 pose parameters. World frame: +Z up, metres; with
zero root rotation the actor faces +Y, so the actor's right is +X and left is -X.

Rest pose
---------
All pose angles zero is the rest pose, which is the initialization pose of FORMATS.md:
standing upright, legs straight, both arms raised sideways 45 degrees from the body,
palms facing the body. The default proportions are those of an average adult of
1.75 m (:meth:`Skeleton.default`), each joint at its anatomical joint centre and
``head`` at the centre of the head.

Joint frames and degrees of freedom
-----------------------------------
Every joint ``j`` has a rest frame ``A_j`` (a rotation, its local axes expressed in the
world at rest). A joint's angles rotate about the axes of that frame, carried along by
the parent: the joint's world rotation is ``Q_j = Q_parent @ A_j @ R_j(angles) @ A_j.T``
(so ``Q_j = I`` in the rest pose). ``R_j`` is built from the joint's Euler angles:

* the root: ``R = Rz(rz) @ Ry(ry) @ Rx(rx)`` (intrinsic z-y-x: heading first), in the
  world frame (``A = I``); the root translation is the world position of the ``root``
  joint [m].
* every other joint: ``R = Rx(rx) @ Ry(ry) @ Rz(rz)`` (intrinsic x-y-z: the swing about x
  and y first, the twist about the local z axis last); joints with fewer degrees of
  freedom use only the axes named below (the others stay zero).

Angles are in radians, right-handed (a positive angle turns counter-clockwise seen
from the tip of the axis). The joints, their degrees of freedom (in parameter order)
and frames:

========== ==== ============ ==========================================================
joint      DOF  frame A      meaning of the angles (at the rest pose)
========== ==== ============ ==========================================================
root       6    world        tx ty tz [m]; rx ry rz (Euler z-y-x, see above)
spine      3    world        rx: -flexion (lean forward) / +extension; ry: lateral bend
                             (+ towards the actor's right, +X); rz: axial twist
chest      1    world        rx: as spine
neck       3    world        rx: -flexion (chin down) / +extension; ry: lateral bend;
                             rz: turning the head
head       0    world        the centre of the head; carried by the neck
shoulder   3    arm frame    rx: swing forward (+) / backward; ry: in the frontal plane
                             (right arm: + lowers it towards the body; left arm:
                             + raises it); rz: twist about the upper arm
elbow      1    arm frame    rx: flexion (+, forearm swings forward)
wrist      2    arm frame    rx: radial/ulnar deviation (in the palm's plane);
                             ry: flexion/extension (right hand: + flexes towards the
                             palm; left hand: - flexes)
hip        3    world        rx: flexion (+, leg forward); ry: in the frontal plane
                             (right leg: + adducts; left leg: + abducts); rz: twist
                             about the leg
knee       1    world        rx: flexion is negative (shank swings backward)
ankle      1    world        rx: + dorsiflexion (toes up), - plantarflexion
========== ==== ============ ==========================================================

The *arm frame* of a side is the world frame turned about +Y so that its local -Z runs
along the rest arm (from shoulder to wrist): ``A = Ry(-45 deg)`` for the right arm,
``Ry(+45 deg)`` for the left. Its local +Y stays the world +Y (forward) and its local X is
the elbow's hinge axis. Left and right use the same right-handed axes, so the mirror
image of a motion has the opposite sign on the other side for ``ry`` and ``rz`` (and the
wrist's ``rx``, ``ry``); the asymmetric limits are mirrored accordingly.

Joint limits
------------
:data:`PARAM_BOUNDS` [rad], in degrees (right side; the left mirrors ``ry`` where marked):

* spine rx -50..30, ry -30..30, rz -35..35; chest rx -30..20
* neck rx -60..50, ry -40..40, rz -70..70
* shoulder rx -60..170, ry -135..60 (left: -60..135), rz -90..90
* elbow rx 0..150; wrist rx -30..30, ry -70..80 (left: -80..70)
* hip rx -30..120, ry -45..30 (left: -30..45), rz -45..45
* knee rx -150..0; ankle rx -50..25
* root rx -180..180, ry -90..90, rz -180..180; translation x, y -10..10 m, z -1..3 m

Bone scales
-----------
``bone_scales`` (16,) holds one uniform scale per segment (the paper's first set of
shape parameters). Each segment is driven by one joint (:data:`SEGMENT_JOINT`); its
scale multiplies the rest offsets of all joints carried by that segment (its child
joints, e.g. the thorax scale moves the neck and both shoulders away from the chest
joint) and the segment's geometry about its joint. So a bone's length (joint to child
joint, or to the end point for the head, hands and feet, :data:`SEGMENT_END`) scales by
exactly its scale, and every joint further down the chain is translated rigidly with
its parent's end.
"""

from __future__ import annotations

from dataclasses import dataclass
from collections.abc import Mapping
from typing import Any, NamedTuple

import numpy as np
from scipy.spatial.transform import Rotation

from ..checks import check_array

__all__ = [
    "JOINT_NAMES",
    "JOINT_PARENTS",
    "SEGMENT_NAMES",
    "SEGMENT_JOINT",
    "SEGMENT_END",
    "SEGMENT_MIRROR",
    "PARAM_NAMES",
    "PARAM_BOUNDS",
    "N_PARAMS",
    "JOINT_DOFS",
    "Skeleton",
    "Kinematics",
    "forward_kinematics",
    "joint_rotations",
    "check_pose",
    "check_bone_scales",
    "clip_to_limits",
    "within_limits",
    "pose_to_dict",
    "pose_from_dict",
]

JOINT_NAMES: tuple[str, ...] = (
    "root", "spine", "chest", "neck", "head",
    "shoulder_l", "shoulder_r", "elbow_l", "elbow_r", "wrist_l", "wrist_r",
    "hip_l", "hip_r", "knee_l", "knee_r", "ankle_l", "ankle_r",
)  # fmt: skip
"""The 17 joints; every joint comes after its parent."""

_PARENT_NAME = {
    "root": None, "spine": "root", "chest": "spine", "neck": "chest", "head": "neck",
    "shoulder_l": "chest", "shoulder_r": "chest", "elbow_l": "shoulder_l", "elbow_r": "shoulder_r",
    "wrist_l": "elbow_l", "wrist_r": "elbow_r", "hip_l": "root", "hip_r": "root",
    "knee_l": "hip_l", "knee_r": "hip_r", "ankle_l": "knee_l", "ankle_r": "knee_r",
}  # fmt: skip
JOINT_PARENTS: tuple[int, ...] = tuple(
    -1 if _PARENT_NAME[j] is None else JOINT_NAMES.index(_PARENT_NAME[j]) for j in JOINT_NAMES  # type: ignore[arg-type]
)
"""Index of each joint's parent in :data:`JOINT_NAMES` (-1 for the root)."""

SEGMENT_NAMES: tuple[str, ...] = (
    "pelvis", "abdomen", "thorax", "head",
    "upper_arm_l", "upper_arm_r", "forearm_l", "forearm_r", "hand_l", "hand_r",
    "thigh_l", "thigh_r", "shank_l", "shank_r", "foot_l", "foot_r",
)  # fmt: skip
"""The 16 body segments, in the order of the template's vertices."""

SEGMENT_MIRROR: tuple[int, ...] = tuple(
    SEGMENT_NAMES.index(n[:-2] + ("_r" if n.endswith("_l") else "_l")) if n.endswith(("_l", "_r")) else i
    for i, n in enumerate(SEGMENT_NAMES)
)
"""Index of each segment's mirror image (``thigh_l`` <-> ``thigh_r``); itself on the midline."""

_SEGMENT_JOINT_NAME = {
    "pelvis": "root", "abdomen": "spine", "thorax": "chest", "head": "neck",
    "upper_arm_l": "shoulder_l", "upper_arm_r": "shoulder_r", "forearm_l": "elbow_l",
    "forearm_r": "elbow_r", "hand_l": "wrist_l", "hand_r": "wrist_r", "thigh_l": "hip_l",
    "thigh_r": "hip_r", "shank_l": "knee_l", "shank_r": "knee_r", "foot_l": "ankle_l", "foot_r": "ankle_r",
}  # fmt: skip
SEGMENT_JOINT: tuple[int, ...] = tuple(JOINT_NAMES.index(_SEGMENT_JOINT_NAME[s]) for s in SEGMENT_NAMES)
"""Index of the joint that drives each segment (the segment moves rigidly with it)."""

_SEGMENT_END_NAME = {
    "pelvis": "spine", "abdomen": "chest", "thorax": "neck", "head": "head",
    "upper_arm_l": "elbow_l", "upper_arm_r": "elbow_r", "forearm_l": "wrist_l", "forearm_r": "wrist_r",
    "hand_l": None, "hand_r": None, "thigh_l": "knee_l", "thigh_r": "knee_r",
    "shank_l": "ankle_l", "shank_r": "ankle_r", "foot_l": None, "foot_r": None,
}  # fmt: skip
SEGMENT_END: tuple[int, ...] = tuple(
    -1 if _SEGMENT_END_NAME[s] is None else JOINT_NAMES.index(_SEGMENT_END_NAME[s]) for s in SEGMENT_NAMES  # type: ignore[arg-type]
)
"""Joint at the far end of each segment's bone; -1 where the bone ends in a free end
point (hands, feet: :attr:`Skeleton.end_points`)."""

# Degrees of freedom per joint, in parameter order (root translation comes first).
JOINT_DOFS: dict[str, tuple[str, ...]] = {
    "root": ("rx", "ry", "rz"), "spine": ("rx", "ry", "rz"), "chest": ("rx",),
    "neck": ("rx", "ry", "rz"), "head": (),
    "shoulder_l": ("rx", "ry", "rz"), "shoulder_r": ("rx", "ry", "rz"),
    "elbow_l": ("rx",), "elbow_r": ("rx",), "wrist_l": ("rx", "ry"), "wrist_r": ("rx", "ry"),
    "hip_l": ("rx", "ry", "rz"), "hip_r": ("rx", "ry", "rz"),
    "knee_l": ("rx",), "knee_r": ("rx",), "ankle_l": ("rx",), "ankle_r": ("rx",),
}  # fmt: skip
"""The rotational degrees of freedom of each joint (the root adds tx ty tz first)."""

_PARAM_ORDER = (
    "root", "spine", "chest", "neck", "shoulder_l", "shoulder_r", "elbow_l", "elbow_r",
    "wrist_l", "wrist_r", "hip_l", "hip_r", "knee_l", "knee_r", "ankle_l", "ankle_r",
)  # fmt: skip

PARAM_NAMES: tuple[str, ...] = ("root_tx", "root_ty", "root_tz") + tuple(
    f"{j}_{a}" for j in _PARAM_ORDER for a in JOINT_DOFS[j]
)
"""The 35 pose parameter names: ``root_tx root_ty root_tz root_rx root_ry root_rz``, then
``<joint>_<axis>`` for each joint in :data:`JOINT_NAMES` order."""
N_PARAMS = len(PARAM_NAMES)

_D = np.pi / 180.0
_BOUNDS_DEG: dict[str, tuple[float, float]] = {
    "root_rx": (-180, 180), "root_ry": (-90, 90), "root_rz": (-180, 180),
    "spine_rx": (-50, 30), "spine_ry": (-30, 30), "spine_rz": (-35, 35),
    "chest_rx": (-30, 20),
    "neck_rx": (-60, 50), "neck_ry": (-40, 40), "neck_rz": (-70, 70),
    "shoulder_l_rx": (-60, 170), "shoulder_l_ry": (-60, 135), "shoulder_l_rz": (-90, 90),
    "shoulder_r_rx": (-60, 170), "shoulder_r_ry": (-135, 60), "shoulder_r_rz": (-90, 90),
    "elbow_l_rx": (0, 150), "elbow_r_rx": (0, 150),
    "wrist_l_rx": (-30, 30), "wrist_l_ry": (-80, 70),
    "wrist_r_rx": (-30, 30), "wrist_r_ry": (-70, 80),
    "hip_l_rx": (-30, 120), "hip_l_ry": (-30, 45), "hip_l_rz": (-45, 45),
    "hip_r_rx": (-30, 120), "hip_r_ry": (-45, 30), "hip_r_rz": (-45, 45),
    "knee_l_rx": (-150, 0), "knee_r_rx": (-150, 0),
    "ankle_l_rx": (-50, 25), "ankle_r_rx": (-50, 25),
}  # fmt: skip
PARAM_BOUNDS: np.ndarray = np.array(
    [(-10.0, 10.0), (-10.0, 10.0), (-1.0, 3.0)] + [(lo * _D, hi * _D) for lo, hi in (_BOUNDS_DEG[n] for n in PARAM_NAMES[3:])]
)
"""(35, 2) float: lower and upper bound of each parameter ([m] for the root translation,
[rad] for angles). The angles are anatomical joint limits; the root rotation's bounds
cover every orientation; the root translation's cover a 20 m x 20 m studio."""
PARAM_BOUNDS.setflags(write=False)

# Where each angle parameter lands in the (17, 3) per-joint Euler array.
_AXIS = {"rx": 0, "ry": 1, "rz": 2}
_ANGLE_SLOTS = np.array([JOINT_NAMES.index(n.rsplit("_", 1)[0]) * 3 + _AXIS[n.rsplit("_", 1)[1]] for n in PARAM_NAMES[6:]])

_ARM_ANGLE = 45.0 * _D

# Precomputed index arrays for the batched forward kinematics (constants of the hierarchy).
_PARENTS_1 = np.array(JOINT_PARENTS[1:])
_PARENT_SEGMENT = np.array([SEGMENT_JOINT.index(p) if p in SEGMENT_JOINT else -1 for p in JOINT_PARENTS[1:]])


def _levels() -> tuple[tuple[np.ndarray, np.ndarray], ...]:
    depth = [0] * len(JOINT_NAMES)
    for j in range(1, len(JOINT_NAMES)):
        depth[j] = depth[JOINT_PARENTS[j]] + 1
    out = []
    for d in range(1, max(depth) + 1):
        idx = np.array([j for j in range(len(JOINT_NAMES)) if depth[j] == d])
        out.append((idx, np.array([JOINT_PARENTS[j] for j in idx])))
    return tuple(out)


_LEVELS = _levels()


def _ry(angle: float) -> np.ndarray:
    return Rotation.from_euler("y", angle).as_matrix()


@dataclass(frozen=True, eq=False)
class Skeleton:
    """Rest geometry of the skeleton.

    Parameters
    ----------
    joints : (17, 3) float
        Rest positions of the joints in :data:`JOINT_NAMES` order [m] (the rest pose,
        feet on the floor for the default skeleton).
    frames : (17, 3, 3) float
        Rest frame ``A_j`` of each joint (columns: local axes in the world).
    end_points : (16, 3) float
        Rest position of each segment bone's far end [m]: the child joint where
        :data:`SEGMENT_END` names one, a free end point otherwise (finger tips, toes).
    """

    joints: np.ndarray
    frames: np.ndarray
    end_points: np.ndarray

    def __post_init__(self) -> None:
        joints = check_array(self.joints, name="joints", shape=(len(JOINT_NAMES), 3))
        frames = check_array(self.frames, name="frames", shape=(len(JOINT_NAMES), 3, 3))
        ends = check_array(self.end_points, name="end_points", shape=(len(SEGMENT_NAMES), 3))
        if not np.allclose(frames @ frames.transpose(0, 2, 1), np.eye(3), atol=1e-9) or np.any(
            np.linalg.det(frames) < 0
        ):
            raise ValueError("frames must be rotations (orthonormal, det +1)")
        for s, e in enumerate(SEGMENT_END):
            if e >= 0 and not np.array_equal(ends[s], joints[e]):
                raise ValueError(f"end_points[{s}] ({SEGMENT_NAMES[s]}) must equal joint {JOINT_NAMES[e]!r}")
        for a in (joints, frames, ends):
            a.setflags(write=False)
        object.__setattr__(self, "joints", joints)
        object.__setattr__(self, "frames", frames)
        object.__setattr__(self, "end_points", ends)

    @classmethod
    def default(cls) -> "Skeleton":
        """The default skeleton: an average adult of 1.75 m in the initialization pose.

        Proportions follow common anthropometric tables (fractions of stature H):
        hip joint centres at 0.51 H, knees 0.286 H, ankles 0.045 H, shoulder joints
        0.81 H, 0.36 m apart; upper arm 0.30 m, forearm 0.26 m, hand 0.19 m; head
        centre 0.93 H. The root (pelvis centre) is at x = y = 0.
        """
        J = {
            "root": (0.0, 0.0, 0.95),
            "spine": (0.0, -0.01, 1.07),
            "chest": (0.0, -0.01, 1.24),
            "neck": (0.0, -0.02, 1.50),
            "head": (0.0, 0.0, 1.635),
            "hip_l": (-0.09, 0.0, 0.90),
            "hip_r": (0.09, 0.0, 0.90),
            "knee_l": (-0.09, 0.0, 0.50),
            "knee_r": (0.09, 0.0, 0.50),
            "ankle_l": (-0.09, -0.01, 0.08),
            "ankle_r": (0.09, -0.01, 0.08),
        }
        sh = np.array([0.18, -0.01, 1.42])
        arm_dir = np.array([np.sin(_ARM_ANGLE), 0.0, -np.cos(_ARM_ANGLE)])
        for side, sx in (("r", 1.0), ("l", -1.0)):
            m = np.array([sx, 1.0, 1.0])
            J[f"shoulder_{side}"] = tuple(sh * m)
            J[f"elbow_{side}"] = tuple((sh + 0.30 * arm_dir) * m)
            J[f"wrist_{side}"] = tuple((sh + 0.56 * arm_dir) * m)
        joints = np.array([J[n] for n in JOINT_NAMES])
        frames = np.repeat(np.eye(3)[None], len(JOINT_NAMES), axis=0)
        for name in JOINT_NAMES:
            if name.startswith(("shoulder", "elbow", "wrist")):
                frames[JOINT_NAMES.index(name)] = _ry(-_ARM_ANGLE if name.endswith("_r") else _ARM_ANGLE)
        ends = np.zeros((len(SEGMENT_NAMES), 3))
        for s, e in enumerate(SEGMENT_END):
            if e >= 0:
                ends[s] = joints[e]
        for side, sx in (("r", 1.0), ("l", -1.0)):
            w = joints[JOINT_NAMES.index(f"wrist_{side}")]
            ends[SEGMENT_NAMES.index(f"hand_{side}")] = w + 0.19 * arm_dir * np.array([sx, 1.0, 1.0])
            a = joints[JOINT_NAMES.index(f"ankle_{side}")]
            ends[SEGMENT_NAMES.index(f"foot_{side}")] = a + np.array([0.0, 0.19, 0.0])
        return cls(joints=joints, frames=frames, end_points=ends)

    @property
    def bone_vectors(self) -> np.ndarray:
        """(16, 3) float: rest vector from each segment's joint to its bone end [m]."""
        return self.end_points - self.joints[list(SEGMENT_JOINT)]

    @property
    def bone_lengths(self) -> np.ndarray:
        """(16,) float: rest length of each segment's bone [m]."""
        return np.linalg.norm(self.bone_vectors, axis=1)


class Kinematics(NamedTuple):
    """Result of :func:`forward_kinematics`.

    Attributes
    ----------
    positions : (17, 3) float
        World positions of the joints [m].
    rotations : (17, 3, 3) float
        World rotation ``Q_j`` of each joint relative to its rest orientation; a point
        ``x`` of the rest body carried by joint ``j`` goes to
        ``positions[j] + rotations[j] @ (s * (x - rest_joints[j]))``.
    """

    positions: np.ndarray
    rotations: np.ndarray


def check_pose(pose: Any, *, name: str = "pose") -> np.ndarray:
    """Check a pose parameter vector.

    Parameters
    ----------
    pose : (35,) float
        Pose parameters in :data:`PARAM_NAMES` order ([m], [rad]).
    name : str
        The argument's name for error messages.

    Returns
    -------
    (35,) float64
        A copy.

    Raises
    ------
    ValueError
        If the length is not 35 or a value is NaN or infinite. Joint limits are not
        checked here (see :func:`within_limits`, :func:`clip_to_limits`).
    TypeError
        If ``pose`` is not numeric.
    """
    return check_array(pose, name=name, shape=(N_PARAMS,), dtype=np.float64)


def check_bone_scales(bone_scales: Any, *, name: str = "bone_scales") -> np.ndarray:
    """Check bone scales: ``(16,)`` finite and > 0; returns a float64 copy."""
    s = check_array(bone_scales, name=name, shape=(len(SEGMENT_NAMES),), dtype=np.float64)
    if np.any(s <= 0):
        bad = [SEGMENT_NAMES[i] for i in np.flatnonzero(s <= 0)]
        raise ValueError(f"{name} must be > 0, got non-positive values for {', '.join(bad)}")
    return s


def clip_to_limits(pose: Any) -> np.ndarray:
    """Clip a pose to :data:`PARAM_BOUNDS` (joint limits and root bounds).

    Parameters
    ----------
    pose : (35,) or (k, 35) float
        Pose parameter vector(s).

    Returns
    -------
    same shape as ``pose``, float64
        A new array with every value clamped into ``[lower, upper]`` of its parameter.
    """
    arr = check_array(pose, name="pose")
    if arr.shape[-1:] != (N_PARAMS,) or arr.ndim not in (1, 2):
        raise ValueError(f"pose must have shape ({N_PARAMS},) or (k, {N_PARAMS}), got {arr.shape}")
    return np.clip(arr, PARAM_BOUNDS[:, 0], PARAM_BOUNDS[:, 1])


def within_limits(pose: Any) -> np.ndarray:
    """Per-parameter flags: True where ``pose`` lies inside :data:`PARAM_BOUNDS` (35,) bool."""
    p = check_pose(pose)
    return (p >= PARAM_BOUNDS[:, 0]) & (p <= PARAM_BOUNDS[:, 1])


def pose_to_dict(pose: Any) -> dict[str, float]:
    """A pose vector as ``{name: value}`` in :data:`PARAM_NAMES` order."""
    p = check_pose(pose)
    return {n: float(v) for n, v in zip(PARAM_NAMES, p)}


def pose_from_dict(values: Mapping[str, Any], *, default: Any = None) -> np.ndarray:
    """A pose vector from ``{name: value}``.

    Parameters
    ----------
    values : mapping of str to float
        Parameter values by name; every key must be one of :data:`PARAM_NAMES`.
    default : (35,) float, optional
        Values for the names missing from ``values``. Without it every name is required.

    Returns
    -------
    (35,) float64
    """
    if not isinstance(values, Mapping):
        raise TypeError(f"values must be a mapping of parameter name to value, got {type(values).__name__}")
    unknown = sorted(set(values) - set(PARAM_NAMES))
    if unknown:
        raise ValueError(f"values has unknown parameter name(s): {', '.join(map(str, unknown))}")
    if default is None:
        missing = [n for n in PARAM_NAMES if n not in values]
        if missing:
            raise ValueError(f"values is missing {len(missing)} parameter(s): {', '.join(missing)}")
        out = np.zeros(N_PARAMS)
    else:
        out = check_pose(default, name="default")
    for i, n in enumerate(PARAM_NAMES):
        if n in values:
            out[i] = values[n]
    return check_pose(out, name="values")


def joint_rotations(pose: Any) -> np.ndarray:
    """Local rotation ``R_j`` of every joint from its Euler angles, in the joint's frame.

    Parameters
    ----------
    pose : (35,) float
        Pose parameters.

    Returns
    -------
    (17, 3, 3) float
        ``R_root = Rz Ry Rx``; other joints ``Rx Ry Rz`` (see the module docstring).
    """
    return _joint_rotations(check_pose(pose))


def _joint_rotations(p: np.ndarray) -> np.ndarray:
    """:func:`joint_rotations` of a checked pose."""
    flat = np.zeros(len(JOINT_NAMES) * 3)
    flat[_ANGLE_SLOTS] = p[6:]
    flat[0:3] = p[3:6]
    angles = flat.reshape(-1, 3)
    R = np.empty((len(JOINT_NAMES), 3, 3))
    R[0] = Rotation.from_euler("ZYX", angles[0, ::-1]).as_matrix()
    R[1:] = Rotation.from_euler("XYZ", angles[1:]).as_matrix()
    return R


def forward_kinematics(skeleton: Skeleton, pose: Any, *, bone_scales: Any = None, joint_offsets: Any = None) -> Kinematics:
    """Joint positions and rotations of a posed, scaled skeleton.

    Parameters
    ----------
    skeleton : Skeleton
        Rest geometry.
    pose : (35,) float
        Pose parameters ([m], [rad]); not clipped to the limits.
    bone_scales : (16,) float, optional
        Uniform scale per segment (> 0), default all ones. A segment's scale multiplies
        the rest offsets of the joints it carries (module docstring).
    joint_offsets : (17, 3) float, optional
        Rest-pose offsets of the joint pivots from ``skeleton.joints`` [m]
        (:class:`toolkit.body.model.BodyShape`); default none. The chain runs through
        the moved pivots: ``positions`` are theirs.

    Returns
    -------
    Kinematics
        ``positions (17, 3)`` [m] and ``rotations (17, 3, 3)``.
    """
    if not isinstance(skeleton, Skeleton):
        raise TypeError(f"skeleton must be a Skeleton, got {type(skeleton).__name__}")
    p = check_pose(pose)
    scales = np.ones(len(SEGMENT_NAMES)) if bone_scales is None else check_bone_scales(bone_scales)
    if joint_offsets is not None:
        joint_offsets = check_array(joint_offsets, name="joint_offsets", shape=(len(JOINT_NAMES), 3))
    return _kinematics(skeleton, p, scales, joint_offsets)


def _kinematics(skeleton: Skeleton, p: np.ndarray, scales: np.ndarray, joint_offsets: np.ndarray | None) -> Kinematics:
    """:func:`forward_kinematics` of checked input (the body model's per-evaluation call
    on a shape it checked: the same arithmetic without checking every array again)."""
    R = _joint_rotations(p)
    A = skeleton.frames
    L = A @ R @ A.transpose(0, 2, 1)
    # Each joint's rest offset from its parent, scaled by the segment its parent drives.
    parent_scale = np.where(_PARENT_SEGMENT >= 0, scales[_PARENT_SEGMENT], 1.0)
    J = skeleton.joints
    if joint_offsets is not None:
        J = J + joint_offsets
    offsets = (J[1:] - J[_PARENTS_1]) * parent_scale[:, None]
    Q = np.empty((len(JOINT_NAMES), 3, 3))
    P = np.empty((len(JOINT_NAMES), 3))
    Q[0] = L[0]
    P[0] = p[0:3]
    # One batched step per depth of the tree (5) instead of one per joint (16).
    for idx, par in _LEVELS:
        Qp = Q[par]
        Q[idx] = Qp @ L[idx]
        P[idx] = P[par] + (Qp @ offsets[idx - 1, :, None])[:, :, 0]
    return Kinematics(positions=P, rotations=Q)

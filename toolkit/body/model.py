"""The adaptable body model: template, shape parameters, posing (de Aguiar et al. 2005, Sect. 5).

``BodyModel`` holds the template (16 segment meshes, :mod:`.template`), the skeleton
(:mod:`.skeleton`) and the precomputed free-form deformation operators (:mod:`.ffd`);
:meth:`BodyModel.evaluate` turns shape parameters (:class:`BodyShape`) and a pose
(35 values, :data:`~.skeleton.PARAM_NAMES`) into the posed surface.

Evaluation, per segment ``s`` driven by joint ``j`` (rest offsets ``X = V_rest - J_rest[j]``):

1. free-form deformation (Sect. 5, Fig. 2): ``X' = ffd(X; shape.ffd[s])``;
2. uniform bone scale about the joint: ``X'' = bone_scales[s] * X'``;
3. normal displacement layer: ``X''' = X'' + displacements * N_rest`` where ``N_rest``
   are the template's unit outward vertex normals (angle weighted) and
   ``displacements`` [m] is not scaled;
4. rigid transform of the posed joint: ``V = P[j] + Q[j] @ X'''`` (forward kinematics,
   :func:`~.skeleton.forward_kinematics`).

With joint offsets ``o`` (``BodyShape.joint_offsets``, beyond the paper) the pivot of joint
``j`` is ``J_rest[j] + o[j]``: step 2 scales about it (``s * (X' - o[j])``) and the forward
kinematics chains the moved pivots, so the rest surface stays put (scales one) and only the
centres the segments turn about move.

Everything is linear per segment, so one evaluation is a handful of small matrix
products per segment (``bench/bench_body.py`` measures it).

File format ``body.json``::

    {"format": "studiocap-body/1", "resolution": 64, "n_vertices": n,
     "skeleton": {"joints": [17 x 3], "frames": [17 x 3 x 3], "end_points": [16 x 3]},
     "segments": [16 names], "bone_scales": [16 floats],
     "ffd": [16 x 4 x 4 floats], "ffd_curves": [4 names],
     "displacements": [n floats] or null,
     "joint_offsets": [17 x 3 floats]}   (optional; absent = zeros)

``skeleton`` is the rest skeleton (:class:`~.skeleton.Skeleton`, [m]); a reader takes
the default skeleton where it is absent. The template geometry is rebuilt from the
skeleton and ``resolution``, so the file stays small apart from the displacements.
"""

from __future__ import annotations

import os
from collections.abc import Sequence
from typing import Any, NamedTuple

import numpy as np

from ..checks import check_array, check_int
from ..fileio import check_format_tag, read_json, write_json
from ..mesh import per_vertex_normals, write_mesh
from .ffd import CURVE_NAMES, N_CONTROLS, N_CURVES, FFDFactors, _displacement, axis_coordinates, ffd_factors
from .skeleton import (
    JOINT_NAMES,
    N_PARAMS,
    PARAM_NAMES,
    SEGMENT_JOINT,
    SEGMENT_NAMES,
    Skeleton,
    _kinematics,
    check_bone_scales,
    check_pose,
    forward_kinematics,
)
from .template import DEFAULT_RESOLUTION, Template, build_template

__all__ = [
    "BODY_FORMAT",
    "BONE_SCALE_NAMES",
    "FFD_NAMES",
    "BodyShape",
    "PosedBody",
    "BodyModel",
    "shape_to_dict",
    "shape_from_dict",
    "write_body_json",
    "read_body_json",
    "POSES_FORMAT",
    "write_poses_json",
    "read_poses_json",
    "write_posed_ply",
]

BODY_FORMAT = "studiocap-body/1"
POSES_FORMAT = "studiocap-poses/1"
N_SEGMENTS = len(SEGMENT_NAMES)

BONE_SCALE_NAMES: tuple[str, ...] = tuple(f"scale_{s}" for s in SEGMENT_NAMES)
"""Names of the 16 bone scales: ``scale_<segment>``."""
FFD_NAMES: tuple[str, ...] = tuple(
    f"ffd_{s}_{c}_{k}" for s in SEGMENT_NAMES for c in CURVE_NAMES for k in range(N_CONTROLS)
)
"""Names of the 256 FFD control values in ``ffd.ravel()`` order: ``ffd_<segment>_<curve>_<k>``
(e.g. ``ffd_thorax_sagittal_front_0``)."""


class BodyShape(NamedTuple):
    """Shape parameters of the body.

    Attributes
    ----------
    bone_scales : (16,) float
        Uniform scale per segment (> 0), :data:`~.skeleton.SEGMENT_NAMES` order.
    ffd : (16, 4, 4) float
        B-spline control values ``ffd[segment, curve, control]``, curves ordered
        (sagittal front, sagittal back, frontal left, frontal right); all ones is the
        identity.
    displacements : (n,) float or None
        Per-vertex displacement along the template's outward normal [m]; None = zeros.
    joint_offsets : (17, 3) float or None
        Where each joint's pivot lies relative to the skeleton's rest joint, in the world
        at rest [m] (:data:`~.skeleton.JOINT_NAMES` order); None = zeros. The template's
        geometry stays where it is: only the centres the segments turn about (and the
        joint positions reported) move. With all bone scales one the rest surface is
        unchanged; a bone scale scales its segment about the moved pivot.
    """

    bone_scales: np.ndarray
    ffd: np.ndarray
    displacements: np.ndarray | None = None
    joint_offsets: np.ndarray | None = None

    @classmethod
    def identity(cls, model: "BodyModel | None" = None) -> "BodyShape":
        """The template's own shape: scales and control values all one, no displacements.

        ``model`` is accepted for symmetry with the other constructors; the identity shape
        is the same for every resolution.
        """
        return cls(bone_scales=np.ones(N_SEGMENTS), ffd=np.ones((N_SEGMENTS, N_CURVES, N_CONTROLS)), displacements=None)


class PosedBody(NamedTuple):
    """Result of :meth:`BodyModel.evaluate`.

    Attributes
    ----------
    V : (n, 3) float64
        Posed vertices [m] (only the requested segments' when ``segments`` was given).
    F : (m, 3) int64
        Faces into ``V``, counter-clockwise seen from outside (for a full evaluation the
        model's own read-only ``faces`` array, not a copy).
    joints : (17, 3) float64
        World joint positions [m], :data:`~.skeleton.JOINT_NAMES` order.
    segment_transforms : (16, 4, 4) float64
        Per segment the rigid transform ``[Q | P]`` of its joint; a point ``x`` in the
        segment's deformed, scaled rest offsets (relative to its rest joint) goes to
        ``T[:3, :3] @ x + T[:3, 3]``.
    """

    V: np.ndarray
    F: np.ndarray
    joints: np.ndarray
    segment_transforms: np.ndarray


class BodyModel:
    """The template body with precomputed deformation operators.

    Parameters
    ----------
    resolution : int, default 64
        Template resolution (vertices around the thorax); see
        :func:`~.template.build_template`. 64 gives 15,524 vertices, 12 a coarse body of 598.
    skeleton : Skeleton, optional
        Rest skeleton; the default adult of 1.75 m.

    Attributes
    ----------
    faces : (m, 3) int64
    vertex_segment : (n,) int64
    n_vertices : int
    rest_vertices : (n, 3) float64
        Template in the skeleton's rest pose [m].
    rest_normals : (n, 3) float64
        Unit outward normals of the template (the displacement directions).
    ffd_t : (n,) float64
        Each vertex's FFD curve parameter ``t`` in [0, 1] along its segment's bone axis.
    ffd_basis : (n, 4) float64
        The clamped cubic B-spline basis at ``ffd_t`` (rows sum to 1), computed once.
    template : Template
    skeleton : Skeleton
    """

    def __init__(self, resolution: int = DEFAULT_RESOLUTION, *, skeleton: Skeleton | None = None) -> None:
        self.resolution = check_int(resolution, name="resolution", minimum=8)
        self.skeleton = Skeleton.default() if skeleton is None else skeleton
        if not isinstance(self.skeleton, Skeleton):
            raise TypeError(f"skeleton must be a Skeleton, got {type(skeleton).__name__}")
        t: Template = build_template(self.skeleton, resolution=self.resolution)
        self.template = t
        self.faces = t.F
        self.vertex_segment = t.vertex_segment
        self.n_vertices = int(len(t.V))
        self.rest_vertices = t.V
        self.rest_normals = per_vertex_normals(t.V, t.F)
        self.rest_normals.setflags(write=False)
        self._slices = [slice(int(a), int(b)) for a, b in t.vertex_ranges]
        self._offsets: list[np.ndarray] = []
        self._factors: list[FFDFactors] = []
        self._seg_faces: list[np.ndarray] = []
        for s in range(N_SEGMENTS):
            X = t.V[self._slices[s]] - self.skeleton.joints[SEGMENT_JOINT[s]]
            u, f, left = t.frames[s]
            self._offsets.append(X)
            self._factors.append(ffd_factors(X, axis=u, front=f, left=left, t_range=tuple(t.t_ranges[s])))
            a, b = t.face_ranges[s]
            self._seg_faces.append(t.F[a:b] - t.vertex_ranges[s, 0])
        self.ffd_basis = np.concatenate([fa.basis for fa in self._factors])
        self.ffd_t = np.concatenate(
            [axis_coordinates(X, axis=fr[0], front=fr[1], left=fr[2], t_range=tuple(tr)).t for X, fr, tr in zip(self._offsets, t.frames, t.t_ranges)]
        )
        for arr in (self.ffd_t, self.ffd_basis, *self._offsets, *(a for fa in self._factors for a in fa)):
            arr.setflags(write=False)

    # -- parameters ---------------------------------------------------------------
    @property
    def param_names(self) -> tuple[str, ...]:
        return PARAM_NAMES

    @property
    def joint_names(self) -> tuple[str, ...]:
        return JOINT_NAMES

    @property
    def segment_names(self) -> tuple[str, ...]:
        return SEGMENT_NAMES

    def check_shape(self, shape: Any, *, name: str = "shape") -> BodyShape:
        """Validate a :class:`BodyShape` for this model; returns checked float64 copies."""
        if not isinstance(shape, BodyShape):
            raise TypeError(f"{name} must be a BodyShape, got {type(shape).__name__}")
        scales = check_bone_scales(shape.bone_scales, name=f"{name}.bone_scales")
        ffd = check_array(shape.ffd, name=f"{name}.ffd", shape=(N_SEGMENTS, N_CURVES, N_CONTROLS))
        disp = None
        if shape.displacements is not None:
            disp = check_array(shape.displacements, name=f"{name}.displacements", shape=(self.n_vertices,))
        offsets = None
        if shape.joint_offsets is not None:
            offsets = check_array(shape.joint_offsets, name=f"{name}.joint_offsets", shape=(len(JOINT_NAMES), 3))
        return BodyShape(scales, ffd, disp, offsets)

    def segment_indices(self, segments: Sequence[str | int] | np.ndarray) -> np.ndarray:
        """Sorted unique segment indices of names or indices, (k,) int64."""
        if isinstance(segments, (str, int, np.integer)):
            segments = [segments]
        out = []
        for s in segments:
            if isinstance(s, str):
                if s not in SEGMENT_NAMES:
                    raise ValueError(f"segments: unknown segment {s!r}; expected one of {', '.join(SEGMENT_NAMES)}")
                out.append(SEGMENT_NAMES.index(s))
            else:
                out.append(check_int(s, name="segments", minimum=0, maximum=N_SEGMENTS - 1))
        return np.unique(np.array(out, dtype=np.int64))

    def vertex_indices(self, segments: Sequence[str | int] | np.ndarray) -> np.ndarray:
        """Indices into the full vertex array of the given segments' vertices, in the
        order :meth:`evaluate` returns them with ``segments=``, (k,) int64."""
        idx = self.segment_indices(segments)
        return np.concatenate([np.arange(self._slices[s].start, self._slices[s].stop) for s in idx]).astype(np.int64)

    # -- evaluation ---------------------------------------------------------------
    def deformed_offsets(self, shape: BodyShape, segment: str | int) -> np.ndarray:
        """A segment's deformed, scaled and displaced rest offsets from its joint, (n_s, 3) [m].

        These are the segment's vertices before the rigid transform:
        ``V = offsets @ T[:3, :3].T + T[:3, 3]`` with ``T = segment_transforms[segment]``.
        """
        shape = self.check_shape(shape)
        s = int(self.segment_indices([segment])[0])
        return self._posed_segment(shape, s, np.eye(3), np.zeros(3))

    def _posed_segment(self, shape: BodyShape, s: int, Q: np.ndarray, P: np.ndarray) -> np.ndarray:
        # (ffd(X) * scale + d * N) @ Q.T + P, with the scale and rotation folded into the
        # small matrices so that each per-vertex array is read once.
        sc = shape.bone_scales[s]
        M = Q * sc
        V = self._offsets[s] @ M.T
        C = shape.ffd[s]
        if np.any(C != 1.0):
            V += _displacement(self._factors[s], C, M)
        if shape.displacements is not None:
            sl = self._slices[s]
            V += shape.displacements[sl, None] * (self.rest_normals[sl] @ Q.T)
        if shape.joint_offsets is not None:
            # the offsets are from the moved pivot: (X - o) scaled and turned
            P = P - M @ shape.joint_offsets[SEGMENT_JOINT[s]]
        V += P
        return V

    def evaluate(self, shape: BodyShape, pose: Any, *, segments: Sequence[str | int] | np.ndarray | None = None) -> PosedBody:
        """Pose the shaped body.

        Parameters
        ----------
        shape : BodyShape
            Shape parameters.
        pose : (35,) float
            Pose parameters (:data:`~.skeleton.PARAM_NAMES`; [m], [rad]); not clipped.
        segments : sequence of str or int, optional
            Evaluate only these segments: ``V`` then holds their vertices only, in
            segment order (see :meth:`vertex_indices`), and ``F`` their faces
            re-indexed into that ``V``. The joints and transforms are always complete.

        Returns
        -------
        PosedBody
        """
        shape = self.check_shape(shape)
        kin = _kinematics(self.skeleton, check_pose(pose), shape.bone_scales, shape.joint_offsets)
        seg_idx = range(N_SEGMENTS) if segments is None else self.segment_indices(segments)
        T = np.zeros((N_SEGMENTS, 4, 4))
        T[:, 3, 3] = 1.0
        jr = list(SEGMENT_JOINT)
        T[:, :3, :3] = kin.rotations[jr]
        T[:, :3, 3] = kin.positions[jr]
        if segments is None:
            V = np.empty((self.n_vertices, 3))
            for s in seg_idx:
                V[self._slices[s]] = self._posed_segment(shape, s, T[s, :3, :3], T[s, :3, 3])
            F = self.faces
        else:
            Vs, Fs, off = [], [], 0
            for s in seg_idx:
                Vs.append(self._posed_segment(shape, int(s), T[s, :3, :3], T[s, :3, 3]))
                Fs.append(self._seg_faces[s] + off)
                off += len(Vs[-1])
            V = np.concatenate(Vs) if Vs else np.zeros((0, 3))
            F = np.concatenate(Fs) if Fs else np.zeros((0, 3), dtype=np.int64)
        return PosedBody(V=V, F=F, joints=kin.positions, segment_transforms=T)

    def joint_positions(self, shape: BodyShape, pose: Any) -> dict[str, np.ndarray]:
        """World position of every joint by name, ``{name: (3,)}`` [m]."""
        shape = self.check_shape(shape)
        P = forward_kinematics(self.skeleton, pose, bone_scales=shape.bone_scales, joint_offsets=shape.joint_offsets).positions
        return {n: P[i].copy() for i, n in enumerate(JOINT_NAMES)}

    def rest_pose(self, shape: BodyShape) -> np.ndarray:
        """The initialization pose standing on the floor at the origin, (35,).

        All angles zero, root x = y = 0 and the root height such that the lowest vertex
        of the feet (the shaped body, displacements included) touches z = 0.
        """
        shape = self.check_shape(shape)
        pose = np.zeros(N_PARAMS)
        feet = [SEGMENT_NAMES.index("foot_l"), SEGMENT_NAMES.index("foot_r")]
        low = self.evaluate(shape, pose, segments=feet).V[:, 2].min()
        pose[2] = -low
        return pose

    def __repr__(self) -> str:
        return f"BodyModel(resolution={self.resolution}, n_vertices={self.n_vertices}, n_faces={len(self.faces)})"


def shape_to_dict(shape: BodyShape) -> dict[str, float]:
    """Bone scales and FFD control values as ``{name: value}`` (:data:`BONE_SCALE_NAMES`,
    then :data:`FFD_NAMES`); the per-vertex displacements are not included."""
    if not isinstance(shape, BodyShape):
        raise TypeError(f"shape must be a BodyShape, got {type(shape).__name__}")
    scales = check_bone_scales(shape.bone_scales, name="shape.bone_scales")
    ffd = check_array(shape.ffd, name="shape.ffd", shape=(N_SEGMENTS, N_CURVES, N_CONTROLS))
    out = {n: float(v) for n, v in zip(BONE_SCALE_NAMES, scales)}
    out.update((n, float(v)) for n, v in zip(FFD_NAMES, ffd.ravel()))
    return out


def shape_from_dict(values: Any, *, default: BodyShape | None = None) -> BodyShape:
    """A :class:`BodyShape` from ``{name: value}`` (inverse of :func:`shape_to_dict`).

    Parameters
    ----------
    values : mapping of str to float
        Keys from :data:`BONE_SCALE_NAMES` and :data:`FFD_NAMES`.
    default : BodyShape, optional
        Supplies missing values and the displacements; default the identity shape.
    """
    if not isinstance(values, dict):
        raise TypeError(f"values must be a dict of parameter name to value, got {type(values).__name__}")
    base = BodyShape.identity() if default is None else default
    if not isinstance(base, BodyShape):
        raise TypeError(f"default must be a BodyShape, got {type(base).__name__}")
    flat = np.concatenate([check_bone_scales(base.bone_scales, name="default.bone_scales"),
                           check_array(base.ffd, name="default.ffd", shape=(N_SEGMENTS, N_CURVES, N_CONTROLS)).ravel()])
    index = {n: i for i, n in enumerate(BONE_SCALE_NAMES + FFD_NAMES)}
    unknown = sorted(set(values) - set(index))
    if unknown:
        raise ValueError(f"values has unknown shape parameter name(s): {', '.join(map(str, unknown[:5]))}")
    for n, v in values.items():
        flat[index[n]] = v
    flat = check_array(flat, name="values")
    return BodyShape(
        bone_scales=check_bone_scales(flat[:N_SEGMENTS], name="values (bone scales)"),
        ffd=flat[N_SEGMENTS:].reshape(N_SEGMENTS, N_CURVES, N_CONTROLS),
        displacements=None if base.displacements is None else np.array(base.displacements, dtype=np.float64),
        joint_offsets=None if base.joint_offsets is None else np.array(base.joint_offsets, dtype=np.float64),
    )


def write_body_json(path: str | os.PathLike, model: BodyModel, shape: BodyShape) -> None:
    """Write ``body.json`` (format ``studiocap-body/1``): enough to rebuild the shaped model.

    Floats are written with full precision (``repr``), so :func:`read_body_json` gives
    back the same arrays bit for bit.
    """
    if not isinstance(model, BodyModel):
        raise TypeError(f"model must be a BodyModel, got {type(model).__name__}")
    shape = model.check_shape(shape)
    doc = {
        "format": BODY_FORMAT,
        "resolution": model.resolution,
        "skeleton": {
            "joints": model.skeleton.joints.tolist(),
            "frames": model.skeleton.frames.tolist(),
            "end_points": model.skeleton.end_points.tolist(),
        },
        "n_vertices": model.n_vertices,
        "segments": list(SEGMENT_NAMES),
        "ffd_curves": list(CURVE_NAMES),
        "bone_scales": shape.bone_scales.tolist(),
        "ffd": shape.ffd.tolist(),
        "displacements": None if shape.displacements is None else shape.displacements.tolist(),
    }
    if shape.joint_offsets is not None:
        doc["joint_offsets"] = shape.joint_offsets.tolist()
    write_json(path, doc)  # strict JSON: no NaN or Infinity


def write_poses_json(path: str | os.PathLike, poses: Any, joints: Any, *, frames: Any = None) -> None:
    """Write ``poses.json`` (FORMATS.md, ``studiocap-poses/1``), atomically.

    Parameters
    ----------
    path : path
    poses : (k, 35) float
        Pose parameters per frame ([m], [rad]) in ``PARAM_NAMES`` order.
    joints : (k, 17, 3) float
        World joint positions per frame [m] in ``JOINT_NAMES`` order.
    frames : (k,) int, optional
        Frame indices; default ``0 .. k-1``.
    """
    P = check_array(poses, name="poses", shape=(None, len(PARAM_NAMES)))
    J = check_array(joints, name="joints", shape=(len(P), len(JOINT_NAMES), 3))
    idx = list(range(len(P))) if frames is None else [int(f) for f in frames]
    if len(idx) != len(P):
        raise ValueError(f"frames must have {len(P)} entries, got {len(idx)}")
    doc = {
        "format": POSES_FORMAT,
        "params": list(PARAM_NAMES),
        "joints": list(JOINT_NAMES),
        "frames": [{"frame": f, "values": P[i].tolist(), "positions": J[i].tolist()} for i, f in enumerate(idx)],
    }
    write_json(path, doc)  # strict JSON: no NaN or Infinity


def read_poses_json(path: str | os.PathLike) -> dict[str, Any]:
    """Read ``poses.json``; the document as written (``params``, ``joints``, ``frames``).

    Raises
    ------
    ValueError
        Naming the file: missing, not JSON, another format or major version.
    """
    p = os.fspath(path)
    doc = read_json(p, missing="no such poses file")
    check_format_tag(doc.get("format") if isinstance(doc, dict) else None, POSES_FORMAT, path=p)
    for key in ("params", "joints", "frames"):
        if key not in doc:
            raise ValueError(f"{p}: lacks the key {key!r}")
    _check_pose_frames(doc, p)
    return doc


def _check_pose_frames(doc: dict[str, Any], p: str) -> None:
    """Every entry of ``frames``: a whole ``frame`` >= 0 (each once), ``values`` of one
    finite number per parameter, and where given ``positions`` of a point per joint."""
    if not isinstance(doc["frames"], list) or not isinstance(doc["params"], list) or not isinstance(doc["joints"], list):
        raise ValueError(f"{p}: params, joints and frames must be lists")
    n_par, n_joint, seen = len(doc["params"]), len(doc["joints"]), set()
    for i, fr in enumerate(doc["frames"]):
        f = fr.get("frame") if isinstance(fr, dict) else None
        if isinstance(f, bool) or not isinstance(f, int) or f < 0:
            raise ValueError(f"{p}: frames[{i}]: 'frame' must be a whole number >= 0, got {f!r}")
        if f in seen:
            raise ValueError(f"{p}: frame {f} is listed twice")
        seen.add(f)
        for key, shape in (("values", (n_par,)), ("positions", (n_joint, 3))):
            if key not in fr:
                if key == "values":
                    raise ValueError(f"{p}: frame {f} lacks 'values'")
                continue
            try:
                a = np.asarray(fr[key], dtype=float)
            except (TypeError, ValueError):
                a = None
            if a is None or a.shape != shape or not np.isfinite(a).all():
                raise ValueError(f"{p}: frame {f}: {key!r} must be {' x '.join(map(str, shape))} finite numbers")


def read_body_json(path: str | os.PathLike) -> tuple[BodyModel, BodyShape]:
    """Read ``body.json`` and rebuild the model and its shape.

    Returns
    -------
    model : BodyModel
    shape : BodyShape

    Raises
    ------
    ValueError
        Naming the file: missing, not JSON, another format or major version, or
        inconsistent arrays.
    """
    p = os.fspath(path)
    doc = read_json(p, missing="no such body file")
    if not isinstance(doc, dict):
        raise ValueError(f"{p}: expected a JSON object")
    check_format_tag(doc.get("format"), BODY_FORMAT, path=p)
    try:
        if doc.get("segments", list(SEGMENT_NAMES)) != list(SEGMENT_NAMES):
            raise ValueError("segments do not match this version's segment names")
        sk = doc.get("skeleton")
        if sk is None:
            skeleton = Skeleton.default()
        elif isinstance(sk, dict):
            skeleton = Skeleton(
                joints=np.array(sk["joints"], dtype=np.float64),
                frames=np.array(sk["frames"], dtype=np.float64),
                end_points=np.array(sk["end_points"], dtype=np.float64),
            )
        else:
            raise ValueError(f"skeleton must be an object with joints, frames and end_points, got {type(sk).__name__}")
        model = BodyModel(resolution=doc["resolution"], skeleton=skeleton)
        if "n_vertices" in doc and doc["n_vertices"] != model.n_vertices:
            raise ValueError(f"n_vertices {doc['n_vertices']} does not match the rebuilt model's {model.n_vertices}")
        disp = doc.get("displacements")
        offs = doc.get("joint_offsets")
        shape = model.check_shape(
            BodyShape(
                bone_scales=np.array(doc["bone_scales"], dtype=np.float64),
                ffd=np.array(doc["ffd"], dtype=np.float64),
                displacements=None if disp is None else np.array(disp, dtype=np.float64),
                joint_offsets=None if offs is None else np.array(offs, dtype=np.float64),
            )
        )
    except KeyError as exc:
        raise ValueError(f"{p}: missing key {exc.args[0]!r}") from None
    except (ValueError, TypeError) as exc:
        raise ValueError(f"{p}: {exc}") from None
    return model, shape


def write_posed_ply(path: str | os.PathLike, posed: PosedBody, model: BodyModel) -> None:
    """Write a posed body as binary PLY with the per-vertex property ``segment`` (int).

    ``posed`` must be a full evaluation (all segments) of ``model``. The label is the
    index into :data:`~.skeleton.SEGMENT_NAMES`; :func:`toolkit.mesh.read_vertex_labels`
    (``name='segment'``) reads it back.
    """
    if not isinstance(posed, PosedBody):
        raise TypeError(f"posed must be a PosedBody, got {type(posed).__name__}")
    if not isinstance(model, BodyModel):
        raise TypeError(f"model must be a BodyModel, got {type(model).__name__}")
    if len(posed.V) != model.n_vertices:
        raise ValueError(
            f"posed must hold all {model.n_vertices} vertices of model, got {len(posed.V)} (a partial evaluation?)"
        )
    write_mesh(path, posed.V, posed.F, labels=model.vertex_segment, label_name="segment")

"""USD export of a performance (``usd-core``): the surface as time-sampled points, the skeleton as UsdSkel.

Stage layout (``.usda`` text, ``.usdc`` binary or ``.usd`` binary, as the file's suffix
says); the studio frame as it is (``upAxis = "Z"``, ``metersPerUnit = 1``), one time code
per frame index, ``timeCodesPerSecond`` the take's frame rate::

    /Performance                 Xform (defaultPrim, kind = component)
        Surface                  Mesh: the refined surface of meshes/ (Sect. 7), world;
                                 points and extent time-sampled, topology constant,
                                 subdivisionScheme = none, CCW seen from outside
                                 (rightHanded); displayColor where the PLYs have colours
        Skel                     SkelRoot
            Skeleton             Skeleton: the 17 joints of the body model (Sect. 5) as
                                 paths ("root/spine/chest/..."), bindTransforms = restTransforms
                                 = the fitted bind pose (bone lengths with the fitted bone
                                 scales); skel:animationSource -> Motion
                Motion           SkelAnimation: per joint translation (constant bind
                                 offsets, the root's time-sampled), rotation (quatf,
                                 relative to the parent) per frame; unit scales

The surface is not bound to the skeleton: it is the reconstructed surface itself, frame
by frame, so that every DCC tool plays it without a skinning step; the skeleton carries
the motion for retargeting and analysis.
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np
from scipy.spatial.transform import Rotation

from toolkit.body.skeleton import JOINT_NAMES, JOINT_PARENTS

from .performance import Performance

__all__ = ["write_usd", "read_usd", "joint_paths"]


def joint_paths() -> list[str]:
    """UsdSkel joint paths of :data:`~toolkit.body.JOINT_NAMES` (``root/spine/chest``)."""
    out: list[str] = []
    for j, p in enumerate(JOINT_PARENTS):
        out.append(JOINT_NAMES[j] if p < 0 else f"{out[p]}/{JOINT_NAMES[j]}")
    return out


def _matrix(R: np.ndarray, t: np.ndarray):
    from pxr import Gf

    M = np.eye(4)
    M[:3, :3] = R
    M[:3, 3] = t
    # USD multiplies row vectors from the left: its matrix is the transpose.
    return Gf.Matrix4d(M.T.tolist())


def write_usd(perf: Performance, path: str | os.PathLike) -> None:
    """Write a performance as a USD stage (see the module docstring).

    Parameters
    ----------
    perf : Performance
    path : path
        ``.usda``, ``.usdc`` or ``.usd``.
    """
    from pxr import Gf, Kind, Sdf, Usd, UsdGeom, UsdSkel, Vt

    if not isinstance(perf, Performance):
        raise TypeError(f"perf must be a Performance, got {type(perf).__name__}")
    p = Path(path)
    if p.suffix not in (".usda", ".usdc", ".usd"):
        raise ValueError(f"{p}: a USD file must end in .usda, .usdc or .usd")
    if p.exists():
        p.unlink()
    stage = Usd.Stage.CreateNew(str(p))
    if stage is None:
        raise OSError(f"{p}: USD could not create the stage")
    UsdGeom.SetStageUpAxis(stage, UsdGeom.Tokens.z)
    UsdGeom.SetStageMetersPerUnit(stage, 1.0)
    frames = [float(f) for f in perf.frames]
    stage.SetStartTimeCode(frames[0])
    stage.SetEndTimeCode(frames[-1])
    stage.SetTimeCodesPerSecond(perf.fps)
    stage.SetFramesPerSecond(perf.fps)
    top = UsdGeom.Xform.Define(stage, "/Performance")
    stage.SetDefaultPrim(top.GetPrim())
    Usd.ModelAPI(top.GetPrim()).SetKind(Kind.Tokens.component)

    mesh = UsdGeom.Mesh.Define(stage, "/Performance/Surface")
    F = perf.faces
    mesh.CreateFaceVertexCountsAttr(Vt.IntArray.FromNumpy(np.full(len(F), 3, dtype=np.int32)))
    mesh.CreateFaceVertexIndicesAttr(Vt.IntArray.FromNumpy(F.reshape(-1).astype(np.int32)))
    mesh.CreateSubdivisionSchemeAttr(UsdGeom.Tokens.none)
    mesh.CreateOrientationAttr(UsdGeom.Tokens.rightHanded)
    pts = mesh.CreatePointsAttr()
    ext = mesh.CreateExtentAttr()
    for f, V in zip(frames, perf.vertices):
        a = Vt.Vec3fArray.FromNumpy(V.astype(np.float32))
        pts.Set(a, Usd.TimeCode(f))
        ext.Set(UsdGeom.PointBased.ComputeExtent(a), Usd.TimeCode(f))
    if perf.colors is not None:
        pv = UsdGeom.PrimvarsAPI(mesh).CreatePrimvar("displayColor", Sdf.ValueTypeNames.Color3fArray,
                                                     UsdGeom.Tokens.vertex)
        for f, c in zip(frames, perf.colors):
            pv.Set(Vt.Vec3fArray.FromNumpy(c.astype(np.float32)), Usd.TimeCode(f))

    UsdSkel.Root.Define(stage, "/Performance/Skel")
    skel = UsdSkel.Skeleton.Define(stage, "/Performance/Skel/Skeleton")
    paths = joint_paths()
    skel.CreateJointsAttr(paths)
    skel.CreateJointNamesAttr(list(JOINT_NAMES))
    offs = perf.offsets
    bind = Vt.Matrix4dArray([_matrix(np.eye(3), perf.bind_joints[j]) for j in range(len(JOINT_NAMES))])
    rest = Vt.Matrix4dArray([_matrix(np.eye(3), offs[j]) for j in range(len(JOINT_NAMES))])
    skel.CreateBindTransformsAttr(bind)
    skel.CreateRestTransformsAttr(rest)
    anim = UsdSkel.Animation.Define(stage, "/Performance/Skel/Skeleton/Motion")
    anim.CreateJointsAttr(paths)
    tr = anim.CreateTranslationsAttr()
    rot = anim.CreateRotationsAttr()
    anim.CreateScalesAttr(Vt.Vec3hArray([Gf.Vec3h(1, 1, 1)] * len(JOINT_NAMES)))
    quats = Rotation.from_matrix(perf.local_rotations.reshape(-1, 3, 3)).as_quat().reshape(len(frames), -1, 4)
    for i, f in enumerate(frames):
        t = offs.copy()
        t[0] = perf.poses[i, :3]
        tr.Set(Vt.Vec3fArray.FromNumpy(t.astype(np.float32)), Usd.TimeCode(f))
        rot.Set(Vt.QuatfArray([Gf.Quatf(float(q[3]), float(q[0]), float(q[1]), float(q[2])) for q in quats[i]]),
                Usd.TimeCode(f))
    binding = UsdSkel.BindingAPI.Apply(skel.GetPrim())
    binding.CreateAnimationSourceRel().SetTargets([anim.GetPath()])
    stage.GetRootLayer().Save()


def read_usd(path: str | os.PathLike) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Read a stage of :func:`write_usd` back.

    Returns
    -------
    times : (k,) float
        Time codes (frame indices).
    vertices : (k, n, 3) float
        ``/Performance/Surface`` points per time code [m].
    faces : (m, 3) int64
    joints : (k, 17, 3) float
        Joint positions computed by UsdSkel (``ComputeJointSkelTransforms``) [m].
    """
    from pxr import Usd, UsdGeom, UsdSkel

    p = os.fspath(path)
    stage = Usd.Stage.Open(p)
    if stage is None:
        raise ValueError(f"{p}: not a USD stage")
    mesh = UsdGeom.Mesh(stage.GetPrimAtPath("/Performance/Surface"))
    skel = UsdSkel.Skeleton(stage.GetPrimAtPath("/Performance/Skel/Skeleton"))
    if not mesh or not skel:
        raise ValueError(f"{p}: no /Performance/Surface mesh or /Performance/Skel/Skeleton")
    times = np.array(mesh.GetPointsAttr().GetTimeSamples())
    V = np.stack([np.array(mesh.GetPointsAttr().Get(Usd.TimeCode(t)), dtype=np.float64) for t in times])
    F = np.array(mesh.GetFaceVertexIndicesAttr().Get(), dtype=np.int64).reshape(-1, 3)
    query = UsdSkel.Cache().GetSkelQuery(skel)
    J = np.stack([np.array(query.ComputeJointSkelTransforms(Usd.TimeCode(t)))[:, 3, :3] for t in times])
    return times, V, F, J

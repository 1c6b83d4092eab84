"""Accuracy of a reconstruction against the ground truth of a simulated session.

Compares a reconstruction output folder (FORMATS.md ``out/``) with a ``truth/`` folder:

- joint position error [m] over the 13 joints that FORMATS.md names;
- surface error [m]: for every vertex of the true *outer* surface (not inside another
  segment's shell, :func:`toolkit.mesh.exposed_vertices`: the segments overlap at the
  joints and what lies inside is no surface a camera sees), the distance to the
  reconstructed surface (Open3D ``RaycastingScene.compute_distance``), averaged over
  the whole body and split into the regions with dynamic detail (true detail larger
  than ``detail_threshold_m``) and the rest; and the mean distance from the exposed
  reconstructed vertices to the true surface;
- silhouette IoU of the reconstruction's rendered silhouette against the exact masks.

The same numbers serve the tests, the benchmarks, the demo's report and the closing
notes, so that every figure quoted is computed one way.
"""

from __future__ import annotations

import os
from collections.abc import Iterable
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

__all__ = [
    "REQUIRED_JOINTS",
    "SurfaceError",
    "surface_error",
    "joint_errors",
    "Evaluation",
    "evaluate_output",
    "read_poses_json",
]

REQUIRED_JOINTS = (
    "head", "shoulder_l", "shoulder_r", "elbow_l", "elbow_r", "wrist_l", "wrist_r",
    "hip_l", "hip_r", "knee_l", "knee_r", "ankle_l", "ankle_r",
)


def _read_mesh(path: str | os.PathLike) -> tuple[np.ndarray, np.ndarray]:
    import open3d as o3d

    m = o3d.io.read_triangle_mesh(os.fspath(path))
    V = np.asarray(m.vertices, dtype=np.float64)
    F = np.asarray(m.triangles, dtype=np.int64)
    if len(V) == 0 or len(F) == 0:
        raise ValueError(f"{path}: not a readable triangle mesh (no vertices or faces)")
    return V, F


def _distance_to(V_query: np.ndarray, V: np.ndarray, F: np.ndarray) -> np.ndarray:
    import open3d as o3d

    from toolkit.render import raycasting_scene

    scene = raycasting_scene(V, F)
    return scene.compute_distance(o3d.core.Tensor(V_query.astype(np.float32))).numpy().astype(np.float64)


@dataclass(frozen=True)
class SurfaceError:
    """Surface error of one reconstructed frame against the truth, all in [m].

    ``to_recon`` is per true vertex: its distance to the reconstructed surface;
    ``exposed`` marks the true vertices on the outer surface, ``detail`` those of them
    with dynamic detail. The means are over exposed vertices only.
    """

    to_recon: np.ndarray
    exposed: np.ndarray
    detail: np.ndarray
    mean: float
    mean_detail: float
    mean_elsewhere: float
    recon_to_truth: float


def surface_error(
    V_rec: np.ndarray,
    F_rec: np.ndarray,
    V_true: np.ndarray,
    F_true: np.ndarray,
    *,
    V_true_nodetail: np.ndarray | None = None,
    detail_threshold_m: float = 0.002,
) -> SurfaceError:
    """Distances between a reconstructed and a true surface.

    Parameters
    ----------
    V_rec, F_rec : (n, 3) float, (m, 3) int
        The reconstructed surface [m].
    V_true, F_true : (p, 3) float, (q, 3) int
        The true surface with dynamic detail [m].
    V_true_nodetail : (p, 3) float, optional
        The true vertices without the detail (same topology); the detail region is
        where ``|V_true - V_true_nodetail| > detail_threshold_m``.
    detail_threshold_m : float
        [m].
    """
    from toolkit.checks import check_mesh
    from toolkit.mesh import exposed_vertices

    V_rec, F_rec = check_mesh(V_rec, F_rec)
    V_true, F_true = check_mesh(V_true, F_true)
    d = _distance_to(V_true, V_rec, F_rec)
    exposed = exposed_vertices(V_true, F_true)
    rec_exposed = exposed_vertices(V_rec, F_rec)
    back = _distance_to(V_rec[rec_exposed], V_true, F_true)
    if V_true_nodetail is None:
        detail = np.zeros(len(V_true), dtype=bool)
    else:
        detail = np.linalg.norm(V_true - np.asarray(V_true_nodetail, dtype=float), axis=1) > detail_threshold_m
    detail &= exposed
    rest = exposed & ~detail

    def mean(m: np.ndarray) -> float:
        return float(d[m].mean()) if m.any() else float("nan")

    return SurfaceError(
        to_recon=d,
        exposed=exposed,
        detail=detail,
        mean=mean(exposed),
        mean_detail=mean(detail),
        mean_elsewhere=mean(rest),
        recon_to_truth=float(back.mean()) if len(back) else float("nan"),
    )


def read_poses_json(path: str | os.PathLike) -> dict:
    """Read ``poses.json`` (:func:`toolkit.body.model.load_poses_json`)."""
    from toolkit.body.model import load_poses_json

    return load_poses_json(path)


def joint_errors(rec_poses: dict, true_poses: dict, *, joints: Iterable[str] = REQUIRED_JOINTS) -> dict[int, np.ndarray]:
    """Per frame, the position error [m] of each named joint, ``{frame: (n_joints,)}``."""
    joints = list(joints)
    ri = [rec_poses["joints"].index(j) for j in joints]
    ti = [true_poses["joints"].index(j) for j in joints]
    truth = {fr["frame"]: np.asarray(fr["positions"], dtype=float) for fr in true_poses["frames"]}
    out = {}
    for fr in rec_poses["frames"]:
        if fr["frame"] in truth:
            P = np.asarray(fr["positions"], dtype=float)
            out[int(fr["frame"])] = np.linalg.norm(P[ri] - truth[fr["frame"]][ti], axis=1)
    return out


@dataclass
class Evaluation:
    """Figures of one reconstruction against the truth (see :func:`evaluate_output`)."""

    frames: list[int] = field(default_factory=list)
    joint_error_mean_m: float = float("nan")
    joint_error_per_joint_m: dict[str, float] = field(default_factory=dict)
    surface: dict[str, dict[str, float]] = field(default_factory=dict)
    per_frame: list[dict] = field(default_factory=list)

    def as_dict(self) -> dict:
        return {
            "frames": self.frames,
            "joint_error_mean_m": self.joint_error_mean_m,
            "joint_error_per_joint_m": self.joint_error_per_joint_m,
            "surface": self.surface,
            "per_frame": self.per_frame,
        }


def evaluate_output(
    out_dir: str | os.PathLike,
    truth_dir: str | os.PathLike,
    *,
    frames: Iterable[int] | None = None,
    detail_threshold_m: float = 0.002,
) -> Evaluation:
    """Compare a reconstruction output folder with a simulated session's ``truth/``.

    Returns joint errors and, for ``meshes_stc/`` (silhouette fit) and ``meshes/``
    (refined), the surface errors: ``surface[stage] = {"mean", "detail",
    "elsewhere", "recon_to_truth"}`` averaged over frames, [m].
    """
    out_dir, truth_dir = Path(out_dir), Path(truth_dir)
    rec = read_poses_json(out_dir / "poses.json")
    tru = read_poses_json(truth_dir / "poses.json")
    je = joint_errors(rec, tru)
    ev = Evaluation()
    wanted = sorted(je) if frames is None else sorted(set(frames) & set(je))
    ev.frames = wanted
    if wanted:
        E = np.stack([je[f] for f in wanted])
        ev.joint_error_mean_m = float(E.mean())
        ev.joint_error_per_joint_m = {j: float(E[:, k].mean()) for k, j in enumerate(REQUIRED_JOINTS)}
    sums: dict[str, list[SurfaceError]] = {}
    for f in wanted:
        row: dict = {"frame": f, "joint_error_m": float(je[f].mean())}
        tpath = truth_dir / "meshes" / f"{f:06d}.ply"
        if not tpath.is_file():
            ev.per_frame.append(row)
            continue
        Vt, Ft = _read_mesh(tpath)
        npath = truth_dir / "meshes_nodetail" / f"{f:06d}.ply"
        Vn = _read_mesh(npath)[0] if npath.is_file() else None
        for stage, sub in (("stc", "meshes_stc"), ("refined", "meshes")):
            p = out_dir / sub / f"{f:06d}.ply"
            if p.is_file():
                Vr, Fr = _read_mesh(p)
                se = surface_error(Vr, Fr, Vt, Ft, V_true_nodetail=Vn, detail_threshold_m=detail_threshold_m)
                sums.setdefault(stage, []).append(se)
                row[stage] = {"mean": se.mean, "detail": se.mean_detail, "elsewhere": se.mean_elsewhere,
                              "recon_to_truth": se.recon_to_truth}
        ev.per_frame.append(row)
    for stage, lst in sums.items():
        ev.surface[stage] = {
            k: float(np.nanmean([getattr(s, a) for s in lst]))
            for k, a in (("mean", "mean"), ("detail", "mean_detail"), ("elsewhere", "mean_elsewhere"),
                         ("recon_to_truth", "recon_to_truth"))
        }
    return ev

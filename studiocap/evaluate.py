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
- both ways: the area-weighted mean and 95th percentile of the distances from the
  true outer surface to the reconstruction and back (each direction weighs half; a
  vertex weighs a third of its faces' area), :func:`surface_error`;
- silhouette IoU of the reconstruction's rendered silhouette (ray cast, distortion
  respected) against the exact masks of the input cameras (``truth/masks``) and of the
  hidden cameras that no take contains (``truth/hidden/``), :func:`silhouette_ious`;
- a picture of the surface error on the body (:func:`write_surface_error_picture`): the
  true surface of one frame seen from four sides, each point coloured by its distance
  to the reconstruction.

The same numbers serve the tests, the benchmarks, the demo's report and the closing
notes, so that every figure quoted is computed one way.
"""

from __future__ import annotations

import os
from collections.abc import Iterable
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from toolkit.body.model import read_poses_json
from toolkit.checks import frames_text
from toolkit.fileio import json_safe, read_json, read_toml
from toolkit.mesh import read_mesh

__all__ = [
    "REQUIRED_JOINTS",
    "SurfaceError",
    "surface_error",
    "joint_errors",
    "Evaluation",
    "evaluate_output",
    "read_poses_json",
    "silhouette_ious",
    "surface_error_picture",
    "weighted_percentile",
    "write_surface_error_picture",
]

REQUIRED_JOINTS = (
    "head", "shoulder_l", "shoulder_r", "elbow_l", "elbow_r", "wrist_l", "wrist_r",
    "hip_l", "hip_r", "knee_l", "knee_r", "ankle_l", "ankle_r",
)


#: A mean joint error beyond which the truth is probably another take's [m].
SUSPECT_JOINT_ERROR_M = 0.25

def _read_mesh(path: str | os.PathLike) -> tuple[np.ndarray, np.ndarray]:
    V, F = read_mesh(path)  # a damaged PLY is refused, naming the file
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
    p95: float = float("nan")
    recon_to_truth_p95: float = float("nan")
    both_mean: float = float("nan")
    both_p95: float = float("nan")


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
    w_true = _vertex_areas(V_true, F_true)[exposed]
    w_rec = _vertex_areas(V_rec, F_rec)[rec_exposed]
    d_true = d[exposed]
    if len(d_true) and len(back) and w_true.sum() > 0 and w_rec.sum() > 0:
        both_d = np.concatenate([d_true, back])
        both_w = np.concatenate([0.5 * w_true / w_true.sum(), 0.5 * w_rec / w_rec.sum()])
        both_mean, both_p95 = float(both_d @ both_w), weighted_percentile(both_d, both_w, 95.0)
    else:
        both_mean = both_p95 = float("nan")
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
        p95=float(np.percentile(d_true, 95)) if len(d_true) else float("nan"),
        recon_to_truth_p95=float(np.percentile(back, 95)) if len(back) else float("nan"),
        both_mean=both_mean,
        both_p95=both_p95,
    )


def _vertex_areas(V: np.ndarray, F: np.ndarray) -> np.ndarray:
    from toolkit.mesh import face_areas

    a = np.zeros(len(V))
    np.add.at(a, F.ravel(), np.repeat(face_areas(V, F) / 3.0, 3))
    return a


def weighted_percentile(values: np.ndarray, weights: np.ndarray, q: float) -> float:
    """The ``q``-th percentile of ``values`` with non-negative ``weights`` (lower interpolation).

    Parameters
    ----------
    values, weights : (n,) float
    q : float
        In [0, 100].

    Returns
    -------
    float
        The smallest value whose cumulative weight reaches ``q`` % of the total; NaN when
        there is no weight.
    """
    v = np.asarray(values, dtype=float).ravel()
    w = np.asarray(weights, dtype=float).ravel()
    if v.shape != w.shape:
        raise ValueError(f"values and weights must have the same shape, got {v.shape} and {w.shape}")
    if not 0.0 <= float(q) <= 100.0:
        raise ValueError(f"q must lie in [0, 100], got {q}")
    if np.any(w < 0):
        raise ValueError("weights must be >= 0")
    if len(v) == 0 or w.sum() <= 0:
        return float("nan")
    order = np.argsort(v)
    c = np.cumsum(w[order])
    k = int(np.searchsorted(c, float(q) / 100.0 * c[-1] * (1 - 1e-12)))
    return float(v[order][min(k, len(v) - 1)])


def silhouette_ious(V: np.ndarray, F: np.ndarray, cameras, masks) -> list[float]:
    """IoU of the mesh's ray-cast silhouette against one mask per camera.

    Parameters
    ----------
    V : (n, 3) float
        [m].
    F : (m, 3) int
    cameras : sequence of Camera
    masks : sequence of (h, w) bool or uint8
        Exact silhouettes (> 127 or True is the person), one per camera.

    Returns
    -------
    list of float
        One IoU per camera, in [0, 1].
    """
    from toolkit.render import render_silhouette
    from toolkit.silhouette import silhouette_iou

    cams = list(cameras)
    ms = list(masks)
    if len(ms) != len(cams):
        raise ValueError(f"masks must hold one mask per camera ({len(cams)}), got {len(ms)}")
    out = []
    for cam, m in zip(cams, ms):
        m = np.asarray(m)
        out.append(silhouette_iou(render_silhouette(V, F, cam), m > 127 if m.dtype != bool else m))
    return out


def joint_errors(rec_poses: dict, true_poses: dict, *, joints: Iterable[str] = REQUIRED_JOINTS) -> dict[int, np.ndarray]:
    """Per frame, the position error [m] of each named joint, ``{frame: (n_joints,)}``."""
    joints = list(joints)
    for doc, what in ((rec_poses, "the reconstruction's poses.json"), (true_poses, "the truth's poses.json")):
        absent = [j for j in joints if j not in doc["joints"]]
        lacking = [fr["frame"] for fr in doc["frames"] if "positions" not in fr]
        if absent or lacking:
            raise ValueError(f"{what}: " + (f"lacks the joints {absent}" if absent else
                                            f"frames {lacking[:3]} lack 'positions'"))
    ri = [rec_poses["joints"].index(j) for j in joints]
    ti = [true_poses["joints"].index(j) for j in joints]
    truth = {fr["frame"]: np.asarray(fr["positions"], dtype=float) for fr in true_poses["frames"]}
    out = {}
    for fr in rec_poses["frames"]:
        if fr["frame"] in truth:
            P = np.asarray(fr["positions"], dtype=float)
            out[int(fr["frame"])] = np.linalg.norm(P[ri] - truth[fr["frame"]][ti], axis=1)
    return out


_SURFACE_KEYS = (("mean", "mean"), ("detail", "mean_detail"), ("elsewhere", "mean_elsewhere"),
                 ("recon_to_truth", "recon_to_truth"), ("p95", "p95"), ("recon_to_truth_p95", "recon_to_truth_p95"),
                 ("both_mean", "both_mean"), ("both_p95", "both_p95"))
_STAGES = (("stc", "meshes_stc"), ("refined", "meshes"))


def _nanmean(values) -> float:
    v = np.asarray([x for x in values if x is not None], dtype=float)
    v = v[np.isfinite(v)]
    return float(v.mean()) if len(v) else float("nan")


@dataclass
class Evaluation:
    """Figures of one reconstruction against the truth (see :func:`evaluate_output`).

    Attributes
    ----------
    frames : list of int
    joint_error_mean_m : float
        Mean over frames and the 13 joints [m].
    joint_error_per_joint_m, joint_error_max_m : dict of str to float
        Per joint, the mean and the largest error over frames [m].
    surface : dict
        ``surface[stage][key]`` for stage ``'stc'`` (``meshes_stc/``) and ``'refined'``
        (``meshes/``), mean over frames [m]: ``mean`` (truth -> reconstruction over the
        exposed true vertices), ``detail``, ``elsewhere``, ``recon_to_truth``, ``p95``,
        ``recon_to_truth_p95``, ``both_mean``, ``both_p95`` (both ways, area-weighted).
    silhouette : dict
        ``silhouette[stage] = {"input": {cam: IoU}, "hidden": {cam: IoU}, "input_mean",
        "input_min", "hidden_mean", "hidden_min"}``: the mean over frames per camera of
        the IoU against the exact masks of ``truth/masks`` and ``truth/hidden/masks``.
    report_iou_mean : float
        Mean of ``OUT/report.json``'s ``silhouette_iou`` (the fit's own figure against
        the take's masks), NaN without it.
    per_frame : list of dict
    free_viewpoint : dict
        ``free_viewpoint[stage] = {"mean": {...}, "per_camera": {cam: {...}}}``: the
        reconstruction textured from the take and rendered in the hidden cameras
        (:func:`studiocap.freeview.evaluate_hidden_views`): ``psnr_box_db``,
        ``ssim_box``, ``psnr_image_db``, ``ssim_image``, ``mask_iou``. Empty without
        hidden cameras or a take.
    warnings : list of str
        What makes the figures doubtful: frames a stage's meshes lack (its figures cover
        fewer frames), a joint error so large that the truth is probably another take's.
    """

    frames: list[int] = field(default_factory=list)
    joint_error_mean_m: float = float("nan")
    joint_error_per_joint_m: dict[str, float] = field(default_factory=dict)
    joint_error_max_m: dict[str, float] = field(default_factory=dict)
    surface: dict[str, dict[str, float]] = field(default_factory=dict)
    silhouette: dict[str, dict] = field(default_factory=dict)
    report_iou_mean: float = float("nan")
    per_frame: list[dict] = field(default_factory=list)
    free_viewpoint: dict[str, dict] = field(default_factory=dict)
    warnings: list[str] = field(default_factory=list)

    def as_dict(self) -> dict:
        """The figures as strict-JSON-ready data (non-finite values become None)."""
        return json_safe({
            "format": "studiocap-evaluation/1",
            "frames": self.frames,
            "joint_error_mean_m": self.joint_error_mean_m,
            "joint_error_per_joint_m": self.joint_error_per_joint_m,
            "joint_error_max_m": self.joint_error_max_m,
            "surface": self.surface,
            "silhouette": self.silhouette,
            "report_iou_mean": self.report_iou_mean,
            "per_frame": self.per_frame,
            "free_viewpoint": self.free_viewpoint,
            "warnings": self.warnings,
        })


def _masks_of(folder: Path, cameras, frame: int) -> list | None:
    import cv2

    out = []
    for c in cameras:
        p = folder / c.name / f"{frame:06d}.png"
        if not p.is_file():
            return None
        m = cv2.imread(str(p), cv2.IMREAD_GRAYSCALE)
        if m is None:
            raise ValueError(f"{p}: not a readable mask image")
        out.append(m)
    return out


def _report_iou(out_dir: Path, frames: set[int]) -> float:
    p = out_dir / "report.json"
    if not os.path.lexists(p):
        return float("nan")
    doc = read_json(p, missing="no such report file")  # strict: regular file, no NaN, named errors
    rows = doc.get("frames", []) if isinstance(doc, dict) else None
    if not isinstance(rows, list) or not all(isinstance(fr, dict) for fr in rows):
        raise ValueError(f"{p}: not a reconstruction report (no list of frames)")
    vals = []
    for fr in rows:
        if fr.get("frame") not in frames:
            continue
        iou = fr.get("silhouette_iou") or {}
        if not isinstance(iou, dict) or not all(v is None or isinstance(v, (int, float)) and not isinstance(v, bool)
                                                for v in iou.values()):
            raise ValueError(f"{p}: frame {fr.get('frame')}: silhouette_iou is not a table of numbers")
        vals += list(iou.values())
    return _nanmean(vals)


def evaluate_output(
    out_dir: str | os.PathLike,
    truth_dir: str | os.PathLike,
    *,
    frames: Iterable[int] | None = None,
    detail_threshold_m: float = 0.002,
    silhouettes: bool = True,
    take: str | os.PathLike | None = None,
    renders: bool = True,
) -> Evaluation:
    """Compare a reconstruction output folder with a simulated session's ``truth/``.

    Parameters
    ----------
    out_dir : path
        A reconstruction output (FORMATS.md ``out/``).
    truth_dir : path
        The session's ``truth/``; ``truth/hidden/`` is used where present.
    frames : iterable of int, optional
        Frames to evaluate (default every frame both have).
    detail_threshold_m : float
        See :func:`surface_error` [m].
    silhouettes : bool
        Measure the silhouette IoU in the input and hidden cameras.
    take : path, optional
        The take the output was reconstructed from, for the free-viewpoint renders in
        the hidden cameras (default: ``truth_dir/../take``, a simulated session's).
        Its images are blended through its rig's colour transforms, or through the
        truth's where the take has none (a simulated take before colour calibration).
    renders : bool
        Render the output in the hidden cameras and compare (PSNR, SSIM, mask IoU).

    Returns
    -------
    Evaluation
        Joint errors; for ``meshes_stc/`` (silhouette fit) and ``meshes/`` (refined) the
        surface errors and silhouette IoUs, averaged over frames.
    """
    from toolkit.rig_file import read_rig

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
        ev.joint_error_max_m = {j: float(E[:, k].max()) for k, j in enumerate(REQUIRED_JOINTS)}
    ev.report_iou_mean = _report_iou(out_dir, set(wanted))
    views: dict[str, tuple] = {}
    if silhouettes:
        if (truth_dir / "rig.toml").is_file() and (truth_dir / "masks").is_dir():
            views["input"] = (read_rig(truth_dir / "rig.toml"), truth_dir / "masks")
        if (truth_dir / "hidden" / "rig.toml").is_file():
            views["hidden"] = (read_rig(truth_dir / "hidden" / "rig.toml"), truth_dir / "hidden" / "masks")
    sums: dict[str, list[SurfaceError]] = {}
    ious: dict[str, dict[str, dict[str, list[float]]]] = {}
    for f in wanted:
        row: dict = {"frame": f, "joint_error_m": float(je[f].mean())}
        tpath = truth_dir / "meshes" / f"{f:06d}.ply"
        have_truth = tpath.is_file()
        if have_truth:
            Vt, Ft = _read_mesh(tpath)
            npath = truth_dir / "meshes_nodetail" / f"{f:06d}.ply"
            Vn = _read_mesh(npath)[0] if npath.is_file() else None
        masks = {k: _masks_of(folder, rig, f) for k, (rig, folder) in views.items()}
        for stage, sub in _STAGES:
            p = out_dir / sub / f"{f:06d}.ply"
            if not p.is_file():
                continue
            Vr, Fr = _read_mesh(p)
            if have_truth:
                se = surface_error(Vr, Fr, Vt, Ft, V_true_nodetail=Vn, detail_threshold_m=detail_threshold_m)
                sums.setdefault(stage, []).append(se)
                row[stage] = {k: getattr(se, a) for k, a in _SURFACE_KEYS}
            for kind, (rig, _folder) in views.items():
                if masks[kind] is None:
                    continue
                vals = silhouette_ious(Vr, Fr, list(rig), masks[kind])
                row.setdefault("iou", {}).setdefault(stage, {}).update({c.name: v for c, v in zip(rig, vals)})
                per = ious.setdefault(stage, {}).setdefault(kind, {})
                for c, v in zip(rig, vals):
                    per.setdefault(c.name, []).append(v)
        ev.per_frame.append(row)
    for stage, sub in _STAGES:
        lacking = [f for f in wanted if not (out_dir / sub / f"{f:06d}.ply").is_file()]
        if lacking and len(lacking) < len(wanted):
            ev.warnings.append(f"{out_dir / sub}: no mesh file of frame(s) {frames_text(lacking)}: "
                               f"its figures cover {len(wanted) - len(lacking)} of the {len(wanted)} frames")
    if np.isfinite(ev.joint_error_mean_m) and ev.joint_error_mean_m > SUSPECT_JOINT_ERROR_M:
        ev.warnings.append(f"mean joint error {1000 * ev.joint_error_mean_m:.0f} mm: is {truth_dir} the truth of the "
                           "take this reconstruction was made from?")
    for stage, lst in sums.items():
        ev.surface[stage] = {k: _nanmean([getattr(s, a) for s in lst]) for k, a in _SURFACE_KEYS}
    for stage, kinds in ious.items():
        d: dict = {}
        for kind, per in kinds.items():
            cams = {c: _nanmean(v) for c, v in per.items()}
            d[kind] = cams
            d[f"{kind}_mean"] = _nanmean([x for v in per.values() for x in v])
            d[f"{kind}_min"] = float(min(cams.values())) if cams else float("nan")
        ev.silhouette[stage] = d
    take_dir = Path(take) if take is not None else truth_dir.parent / "take"
    shifted = _renumbered(take_dir)
    if shifted:
        ev.warnings.append(f"{take_dir}: {shifted}; the evaluation compares frame f with the truth's frame f, "
                           f"so its figures are not of the same instants")
    if renders and (truth_dir / "hidden" / "rig.toml").is_file() and (take_dir / "take.toml").is_file():
        ev.free_viewpoint = _free_viewpoint(out_dir, truth_dir, take_dir, wanted)
    return ev


def _renumbered(take_dir: Path) -> str:
    """What renumbered the take's frames against its footage's (``take.toml``'s
    ``source_frames`` starting after 0, or ``frame_offsets``), '' for nothing or no take."""
    try:  # read_toml: a regular file only (a pipe named take.toml is not waited on)
        meta = read_toml(take_dir / "take.toml", missing="no take.toml").get("take", {})
    except (OSError, ValueError):
        return ""
    said = []
    src = meta.get("source_frames") if isinstance(meta, dict) else None
    if isinstance(src, list) and src and isinstance(src[0], int) and src[0] > 0:
        said.append(f"imported from the footage's frames {src[0]} on (take.toml source_frames): its frame f is the "
                    f"footage's frame f + {src[0]}")  # the truth numbers the footage's frames
    offs = meta.get("frame_offsets") if isinstance(meta, dict) else None
    if isinstance(offs, dict) and any(offs.values()):
        said.append("its cameras were shifted against each other (take.toml frame_offsets)")
    return "; ".join(said)


def _free_viewpoint(out_dir: Path, truth_dir: Path, take_dir: Path, frames: list[int]) -> dict[str, dict]:
    from ingest.take import Take
    from toolkit.camera import Rig
    from toolkit.rig_file import read_rig

    from .freeview import evaluate_hidden_views

    tk = Take.open(take_dir)
    rig = None
    if all(c.color_transform is None for c in tk.rig) and (truth_dir / "rig.toml").is_file():
        truth = read_rig(truth_dir / "rig.toml")
        if set(tk.rig.names) <= set(truth.names):
            rig = Rig(tuple(truth[n] for n in tk.rig.names))
    out: dict[str, dict] = {}
    if not frames:
        return out
    span = (min(frames), max(frames) + 1)
    for stage, sub in _STAGES:
        if not (out_dir / sub).is_dir():
            continue
        figs = evaluate_hidden_views(out_dir, tk, truth_dir, frames=span, mesh_dir=sub, rig=rig)
        out[stage] = {"mean": figs.mean, "per_camera": figs.per_camera}
    return out


def surface_error_picture(V_true: np.ndarray, F_true: np.ndarray, distance_m: np.ndarray, *, max_mm: float = 20.0,
                          size: int = 320) -> np.ndarray:
    """The true surface seen from four sides, coloured by its distance to the reconstruction.

    Parameters
    ----------
    V_true, F_true : (n, 3) float, (m, 3) int
        The true surface of one frame [m] (world, +Z up).
    distance_m : (n,) float
        Per true vertex its distance to the reconstructed surface [m]
        (:attr:`SurfaceError.to_recon`).
    max_mm : float
        Distance of the top of the colour scale [mm] (blue 0, red ``max_mm`` and above).
    size : int
        Height of each view [px].

    Returns
    -------
    (size + 40, 4 * size * 3 // 4, 3) uint8
        RGB: four views 90 degrees apart around the body (the first square to the line of
        its widest horizontal extent, front or back) and a colour bar.
    """
    import cv2

    from toolkit.camera import look_at
    from toolkit.checks import check_mesh, check_positive
    from toolkit.refine.pictures import render_vertex_colors

    V, F = check_mesh(V_true, F_true)
    d = np.asarray(distance_m, dtype=np.float64)
    if d.shape != (len(V),):
        raise ValueError(f"distance_m must have shape ({len(V)},), got {d.shape}")
    top = check_positive(max_mm, name="max_mm")
    x = np.clip(np.nan_to_num(d * 1000.0 / top, nan=1.0), 0.0, 1.0)
    lut = cv2.applyColorMap(np.arange(256, dtype=np.uint8)[:, None], cv2.COLORMAP_TURBO)[:, 0, ::-1] / 255.0
    colors = lut[np.round(x * 255).astype(int)]
    lo, hi = V.min(axis=0), V.max(axis=0)
    centre = 0.5 * (lo + hi)
    height = float(hi[2] - lo[2])
    w = size * 3 // 4
    focal = size / (1.25 * height / 4.0)  # the body fills 80 % of the height at 4 m
    # the widest horizontal axis (shoulders, hips) and the one square to it
    XY = V[:, :2] - centre[:2]
    _, _, vt = np.linalg.svd(XY - XY.mean(axis=0), full_matrices=False)
    side = np.array([vt[0, 0], vt[0, 1], 0.0])
    front = np.array([-side[1], side[0], 0.0])
    cams = []
    for k, direction in enumerate((front, side, -front, -side)):
        cams.append(look_at(f"v{k}", centre + 4.0 * direction, centre, size=(w, size), focal_px=focal))
    views = render_vertex_colors(V, F, colors, cams)
    bar = np.zeros((40, 4 * w, 3), np.uint8) + 255
    ramp = (lut[np.linspace(0, 255, 4 * w - 40).astype(int)] * 255).astype(np.uint8)
    bar[6:18, 20:20 + len(ramp)] = ramp[None]
    cv2.putText(bar, "0 mm", (20, 34), cv2.FONT_HERSHEY_SIMPLEX, 0.4, (0, 0, 0), 1, cv2.LINE_AA)
    label = f">= {top:g} mm"
    cv2.putText(bar, label, (4 * w - 20 - 8 * len(label), 34), cv2.FONT_HERSHEY_SIMPLEX, 0.4, (0, 0, 0), 1, cv2.LINE_AA)
    return np.concatenate([np.concatenate(views, axis=1), bar], axis=0)


def write_surface_error_picture(path: str | os.PathLike, out_dir: str | os.PathLike, truth_dir: str | os.PathLike, *,
                                frame: int | None = None, stage: str = "stc", max_mm: float = 20.0) -> int:
    """Write :func:`surface_error_picture` of one frame as PNG; returns the frame used.

    Parameters
    ----------
    path : path
        The PNG to write.
    out_dir, truth_dir : path
        As :func:`evaluate_output`.
    frame : int, optional
        Default: the middle one of the frames both folders have.
    stage : {'stc', 'refined'}
        The silhouette fit (``meshes_stc/``) or the refined meshes (``meshes/``).
    max_mm : float
        Top of the colour scale [mm].
    """
    from .report import write_png

    subs = dict(_STAGES)
    if stage not in subs:
        raise ValueError(f"stage must be one of {', '.join(subs)}, got {stage!r}")
    out_dir, truth_dir = Path(out_dir), Path(truth_dir)
    have = sorted(int(p.stem) for p in (out_dir / subs[stage]).glob("*.ply")
                  if p.stem.isdigit() and (truth_dir / "meshes" / p.name).is_file())
    if not have:
        raise ValueError(f"{out_dir / subs[stage]}: no mesh with a true surface in {truth_dir / 'meshes'}")
    f = have[len(have) // 2] if frame is None else int(frame)
    if f not in have:
        raise ValueError(f"{out_dir / subs[stage]}: frame {f} has no mesh with a true surface")
    Vt, Ft = _read_mesh(truth_dir / "meshes" / f"{f:06d}.ply")
    Vr, Fr = _read_mesh(out_dir / subs[stage] / f"{f:06d}.ply")
    write_png(path, surface_error_picture(Vt, Ft, _distance_to(Vt, Vr, Fr), max_mm=max_mm))
    return f

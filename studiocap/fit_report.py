"""``report.json`` of a reconstruction: its rows per frame, the warnings, the writer.

Per frame, :func:`report_row` gives the XOR pixels and IoU per camera of the fitted
body against the silhouettes at the cameras' full resolution (with overlays), and
:func:`keypoint_rows` the keypoint figures; :func:`write_report` writes the document
(strict JSON). :func:`say_warning` tells a warning and keeps it for the report.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from ingest.take import Take
from toolkit.body.model import PosedBody
from toolkit.body.skeleton import JOINT_NAMES
from toolkit.checks import Progress, say
from toolkit.fileio import write_json
from toolkit.render import rasterize_silhouette
from toolkit.silhouette import silhouette_iou, silhouette_xor

if TYPE_CHECKING:
    from .take_keypoints import TakeKeypoints

__all__ = ["keypoint_rows", "report_row", "report_rows", "say_warning", "write_report"]

JOINT_INDEX = {n: i for i, n in enumerate(JOINT_NAMES)}


def say_warning(progress: Progress | None, warnings: list[str] | None, msg: str) -> None:
    """Say a warning (``warning: msg``) and keep it in ``warnings`` for ``report.json``."""
    say(progress, f"warning: {msg}")
    if warnings is not None:
        warnings.append(msg)


def write_report(path: Path, doc: dict[str, Any]) -> None:
    """Write ``report.json``: strict JSON (NaN and infinities as null), atomically."""
    write_json(path, doc)


def report_row(take: Take, posed: PosedBody, frame: int, camera_names: Sequence[str], masks: Sequence[np.ndarray], *,
               overlay_dir: Path | None = None) -> dict[str, Any]:
    """One frame's row of ``report.json``: XOR pixels and IoU per camera at full
    resolution of the posed body ``posed`` against the silhouettes (and its overlays
    under ``overlay_dir/overlays/<cam>/``)."""
    from .overlays import silhouette_overlay, write_overlay

    cameras = {c.name: c for c in take.rig}
    xor_px, iou = {}, {}
    for n, m in zip(camera_names, masks):
        sil = rasterize_silhouette(posed.V, posed.F, cameras[n])
        xor_px[n] = int(silhouette_xor(sil, m))
        iou[n] = float(silhouette_iou(sil, m))
        if overlay_dir is not None:
            img = take.image(n, frame) if take.has_image(n, frame) else None
            write_overlay(overlay_dir / "overlays" / n / f"{frame:06d}.png", silhouette_overlay(img, sil, m))
    return {"frame": frame, "silhouette_xor_px": xor_px, "silhouette_iou": iou}


def report_rows(take: Take, posed: dict[int, PosedBody], frames: list[int], overlay_dir: Path | None, *,
                 silhouettes: Callable[[int], tuple[list[str], list[np.ndarray]]]
                 ) -> tuple[list[dict[str, Any]], dict[str, list[float]]]:
    """:func:`report_row` of every frame, and the IoU values per camera name."""
    rows = [report_row(take, posed[f], f, *silhouettes(f), overlay_dir=overlay_dir) for f in frames]
    ious: dict[str, list[float]] = {c: [] for c in take.cameras}
    for row in rows:
        for n, v in row["silhouette_iou"].items():
            ious[n].append(v)
    return rows, ious


def keypoint_rows(take: Take, kps: TakeKeypoints, posed: dict[int, PosedBody], frames: list[int],
                  overlay_dir: Path | None) -> list[dict[str, Any]]:
    """Per frame: the RMS distance between the fitted model's joints and the 2D keypoints
    used, per camera [px] (``keypoint_model_px``), and the triangulated keypoints'
    reprojection error (``keypoint_reprojection_px``); with ``overlay_dir`` the
    pictures ``overlays/keypoints/<cam>/<frame>.png`` (:func:`studiocap.overlays.keypoint_overlay`:
    detections, reprojected 3D keypoints, the model's joints)."""
    from toolkit.fit.landmarks import KEYPOINT_JOINTS

    from .overlays import keypoint_overlay, write_overlay

    kj = [JOINT_INDEX[n] for n in KEYPOINT_JOINTS]
    cams = list(take.rig)
    rows = []
    for f in frames:
        i = kps.row(f)
        if i is None:
            rows.append({})
            continue
        model_px, rep_px = {}, {}
        P = kps.points[i]
        good = np.all(np.isfinite(P), axis=1)
        for j, cam in enumerate(cams):
            X = posed[f].joints[kj]
            uvm = cam.project(X)
            w = kps.conf[i, j] > 0
            if w.any():
                model_px[cam.name] = round(float(np.sqrt(np.mean(np.sum((uvm[w] - kps.uv[i, j, w]) ** 2, axis=1)))), 2)
            if np.isfinite(kps.reprojection_px[i, j]):
                rep_px[cam.name] = round(float(kps.reprojection_px[i, j]), 2)
            if overlay_dir is not None and take.has_image(cam.name, f):
                reproj = np.full((len(P), 2), np.nan)
                if good.any():
                    reproj[good] = cam.project(P[good])
                pic = keypoint_overlay(take.image(cam.name, f), kps.detected_uv[i, j], kps.detected_conf[i, j], reproj,
                                       model_joints=uvm)
                write_overlay(overlay_dir / "overlays" / "keypoints" / cam.name / f"{f:06d}.png", pic)
        rows.append({"keypoint_model_px": model_px, "keypoint_reprojection_px": rep_px})
    return rows

"""The calibration report: RMS per camera, error per view, corner coverage per camera, overlap matrix.

Written as a folder: ``index.html`` (tables and the pictures), ``summary.json`` (the
figures), ``coverage_<cam>.png`` (where the detected corners fell in each image,
coloured by their reprojection error), ``view_errors.png`` and ``overlap.png``.
"""

from __future__ import annotations

import html
import os
from pathlib import Path
from typing import Any

import cv2
import numpy as np

from toolkit.fileio import write_json

from .color import ColorCalibration
from .solve import RigCalibration

__all__ = ["calibration_summary", "coverage_image", "write_report"]


def calibration_summary(cal: RigCalibration, color: ColorCalibration | None = None) -> dict[str, Any]:
    """The report's figures as plain JSON-able data."""
    names = cal.rig.names
    out: dict[str, Any] = {
        "format": "studiocap-calibration-report/1",
        "rms_px": float(cal.rig.error_px) if cal.rig.error_px is not None else None,
        "world_frame": cal.world.description,
        "cameras": {},
        "overlap": {"names": names, "matrix": np.asarray(cal.overlap).tolist()},
    }
    for c, cam in enumerate(cal.rig):
        r = cal.intrinsics[c]
        out["cameras"][cam.name] = {
            "rms_px": float(cal.bundle.camera_rms_px[c]),
            "single_camera_rms_px": float(r.rms_px),
            "views": len(cal.view_errors_px[c]),
            "rejected_views": [int(f) for f in r.rejected],
            "fx": float(cam.K[0, 0]), "fy": float(cam.K[1, 1]), "cx": float(cam.K[0, 2]), "cy": float(cam.K[1, 2]),
            "dist": [float(v) for v in cam.dist],
            "centre_m": [float(v) for v in cam.centre],
            "view_errors_px": {str(f): e for f, e in sorted(cal.view_errors_px[c].items())},
        }
        m = cal.models[c] if cal.models is not None else None
        if m is not None:
            out["cameras"][cam.name]["intrinsics_model"] = {
                "model": m.model, "estimated": list(m.free), "held": list(m.held), "why": m.reason,
                "heldout_px": {k: (float(v) if np.isfinite(v) else None) for k, v in m.heldout_px.items()},
                "distinct_views": m.support.n_distinct, "max_tilt_deg": m.support.max_tilt_deg,
                "coverage": m.support.coverage, "warnings": list(m.support.warnings),
            }
    if color is not None:
        out["colour"] = {
            "mean_difference_before": color.before, "mean_difference_after": color.after,
            "reduction": color.reduction, "pairs": color.n_pairs, "inlier_fraction": color.inlier_fraction,
            "linked": {n: bool(v) for n, v in zip(names, color.linked)},
        }
    return out


def coverage_image(cal: RigCalibration, camera: int, *, max_side: int = 480) -> np.ndarray:
    """Where camera ``camera``'s corners fell: ``(h', w', 3)`` uint8 RGB, dots coloured by error.

    Green below 0.5 px, yellow to 1 px, red above; the image scaled to ``max_side``.
    """
    cam = cal.rig[camera]
    s = min(1.0, max_side / max(cam.size))
    w, h = max(1, int(round(cam.width * s))), max(1, int(round(cam.height * s)))
    img = np.full((h, w, 3), 40, dtype=np.uint8)
    obs = cal.observations
    sel = obs.camera == camera
    uv = obs.uv[sel] * s
    err = np.linalg.norm(cal.bundle.residuals[sel], axis=1)
    for (u, v), e in zip(uv, err):
        color = (80, 220, 80) if e < 0.5 else (230, 220, 60) if e < 1.0 else (240, 60, 60)
        if not np.isfinite(e):
            color = (120, 120, 120)
        cv2.circle(img, (int(round(u)), int(round(v))), 2, color, -1, lineType=cv2.LINE_AA)
    cv2.putText(img, f"{cam.name}: {int(sel.sum())} corners", (6, 18), cv2.FONT_HERSHEY_SIMPLEX, 0.5, (255, 255, 255), 1, cv2.LINE_AA)
    return img


def _plot_view_errors(cal: RigCalibration, path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    n = len(cal.rig)
    fig, axes = plt.subplots(n, 1, figsize=(8, 1.3 * n + 0.5), squeeze=False, sharex=True)
    for c, ax in enumerate(axes[:, 0]):
        ve = cal.view_errors_px[c]
        f = np.array(sorted(ve))
        ax.bar(f, [ve[k] for k in f], width=0.8, color="tab:blue")
        ax.set_ylabel(cal.rig[c].name, rotation=0, ha="right")
        ax.axhline(float(cal.bundle.camera_rms_px[c]), color="tab:red", lw=0.8)
    axes[-1, 0].set_xlabel("frame (bars: RMS reprojection error of the view [px]; red: camera RMS)")
    fig.tight_layout()
    fig.savefig(path, dpi=80)
    plt.close(fig)


def _plot_overlap(cal: RigCalibration, path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    M = np.asarray(cal.overlap)
    names = cal.rig.names
    fig, ax = plt.subplots(figsize=(1 + 0.5 * len(names), 0.8 + 0.5 * len(names)))
    ax.imshow(M, cmap="viridis")
    ax.set_xticks(range(len(names)), names)
    ax.set_yticks(range(len(names)), names)
    for i in range(len(names)):
        for j in range(len(names)):
            ax.text(j, i, str(int(M[i, j])), ha="center", va="center", color="w" if M[i, j] < M.max() / 2 else "k", fontsize=8)
    ax.set_title("shared board views")
    fig.tight_layout()
    fig.savefig(path, dpi=80)
    plt.close(fig)


def write_report(folder: str | os.PathLike, cal: RigCalibration, color: ColorCalibration | None = None) -> Path:
    """Write the report folder; returns the path of its ``index.html``."""
    if not isinstance(cal, RigCalibration):
        raise TypeError(f"cal must be a RigCalibration, got {type(cal).__name__}")
    out = Path(folder)
    out.mkdir(parents=True, exist_ok=True)
    summary = calibration_summary(cal, color)
    write_json(out / "summary.json", summary, indent=1)  # strict JSON: NaN as null
    for c, cam in enumerate(cal.rig):
        cv2.imwrite(str(out / f"coverage_{cam.name}.png"), cv2.cvtColor(coverage_image(cal, c), cv2.COLOR_RGB2BGR))
    _plot_view_errors(cal, out / "view_errors.png")
    _plot_overlap(cal, out / "overlap.png")
    rows = "".join(
        f"<tr><td>{html.escape(n)}</td><td>{d['rms_px']:.3f}</td><td>{d['single_camera_rms_px']:.3f}</td><td>{d['views']}</td>"
        f"<td>{len(d['rejected_views'])}</td><td>{d['fx']:.1f}</td><td>{d['fy']:.1f}</td><td>{d['cx']:.1f}</td><td>{d['cy']:.1f}</td>"
        f"<td>{' '.join(f'{v:.4f}' for v in d['dist'])}</td></tr>"
        for n, d in summary["cameras"].items()
    )
    models = "".join(
        f"<tr><td>{html.escape(n)}</td><td>{html.escape(' '.join(d['intrinsics_model']['estimated']))}</td>"
        f"<td>{html.escape(', '.join(d['intrinsics_model']['held']) or 'nothing')}</td>"
        f"<td>{html.escape(d['intrinsics_model']['why'])}</td>"
        f"<td>{html.escape('; '.join(d['intrinsics_model']['warnings']))}</td></tr>"
        for n, d in summary["cameras"].items() if "intrinsics_model" in d
    )
    if models:
        models = ("<h2>Intrinsics: estimated, held and why</h2><table><tr><th>camera</th><th>estimated</th><th>held</th>"
                  f"<th>why</th><th>warnings</th></tr>{models}</table>")
    col = ""
    if color is not None:
        col = (f"<h2>Colour</h2><p>Mean colour difference between cameras on the same board patch: "
               f"{color.before:.2f} before, {color.after:.2f} after ({100 * color.reduction:.1f}% less), "
               f"{color.n_pairs} pairs, {100 * color.inlier_fraction:.0f}% inliers.</p>")
    cov = "".join(f'<img src="coverage_{html.escape(c.name)}.png" alt="coverage {html.escape(c.name)}"> ' for c in cal.rig)
    page = f"""<!doctype html><html><head><meta charset="utf-8"><title>studiocap calibration</title>
<style>body{{font-family:sans-serif}} td,th{{padding:2px 8px;text-align:right}} img{{margin:4px}}</style></head><body>
<h1>Rig calibration</h1>
<p>RMS reprojection error {summary['rms_px']:.3f} px over {len(cal.observations.camera)} corners.
World frame: {html.escape(cal.world.description)}.</p>
<table><tr><th>camera</th><th>RMS [px]</th><th>single-camera RMS</th><th>views</th><th>dropped</th><th>fx</th><th>fy</th><th>cx</th><th>cy</th><th>k1 k2 p1 p2 k3</th></tr>{rows}</table>
{models}
{col}
<h2>Overlap matrix</h2><img src="overlap.png" alt="overlap matrix">
<h2>Error per view</h2><img src="view_errors.png" alt="error per view">
<h2>Corner coverage</h2><p>green &lt; 0.5 px, yellow &lt; 1 px, red above.</p>{cov}
</body></html>"""
    index = out / "index.html"
    index.write_text(page)
    return index

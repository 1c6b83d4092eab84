"""The demo's HTML report: the rig, calibration, silhouettes, the fit, refinement, accuracy.

Everything here is measured on what the demo wrote: the calibrated rig against the
simulation's true rig, the ingested masks against the exact silhouettes, the
reconstruction against the true poses and surfaces (:mod:`studiocap.evaluate`), and
the timings beside the paper's 2005 figures.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import cv2
import numpy as np

from .report import PAPER_TIMINGS_S, Report, plot_rig

__all__ = ["write_demo_report", "mask_accuracy", "portrait_cameras"]


def portrait_cameras(V: np.ndarray, *, n_views: int = 2, size: tuple[int, int] = (240, 360),
                     distance_m: float = 4.0) -> list:
    """Cameras framing a body (vertices ``V`` [m]) from ``n_views`` directions around it,
    for pictures of the surface (error maps, detail)."""
    from toolkit.camera import look_at

    lo, hi = V.min(0), V.max(0)
    c = (lo + hi) / 2
    extent = float(max(hi[2] - lo[2], np.linalg.norm(hi[:2] - lo[:2]), 0.1))
    f = 0.92 * size[1] * distance_m / extent
    cams = []
    for k in range(n_views):
        a = np.pi / 2 + 2 * np.pi * k / n_views  # first view from +Y, the facing at zero rotation
        eye = c + distance_m * np.array([np.cos(a), np.sin(a), 0.15])
        cams.append(look_at(f"view{k}", eye, c, size=size, focal_px=f))
    return cams


def mask_accuracy(take_dir: Path, truth_dir: Path) -> dict[str, float]:
    """Mean IoU of the take's masks against the exact masks, per camera."""
    from ingest.take import Take
    from toolkit.silhouette import silhouette_iou

    take = Take.open(take_dir)
    out: dict[str, float] = {}
    for cam in take.cameras:
        ious = []
        for f in range(take.frames):
            m = take.mask(cam, f) if take.has_image(cam, f) else None
            p = truth_dir / "masks" / cam / f"{f:06d}.png"
            if m is None or not p.is_file():
                continue
            import cv2

            t = cv2.imread(str(p), cv2.IMREAD_GRAYSCALE) > 127
            ious.append(silhouette_iou(m, t))
        out[cam] = float(np.mean(ious)) if ious else float("nan")
    return out


#: The paper's T_LOD sweep of Fig. 5a [(intensity level)^2, summed over RGB].
T_LOD_SWEEP = (100.0, 150.0, 175.0, 200.0, 225.0)


def consistency_sweep(take_dir: Path, recon: Path, frame: int) -> list[np.ndarray]:
    """Pictures of the colour consistency (Eqs. 1-2) of the silhouette-fit mesh of
    ``frame`` for the T_LOD sweep of the paper's Fig. 5a."""
    from ingest.take import Take
    from toolkit.consistency import color_consistency
    from toolkit.mesh import read_mesh
    from toolkit.refine.pictures import consistency_pictures
    from toolkit.render import vertex_visibility

    p = recon / "meshes_stc" / f"{frame:06d}.ply"
    if not p.is_file():
        return []
    take = Take.open(take_dir)
    cams = [c for c in take.rig if take.has_image(c.name, frame)]
    V, F = read_mesh(p)
    images = [c.apply_color_transform(take.image(c.name, frame)) for c in cams]
    vis = vertex_visibility(V, F, cams)
    energy = color_consistency(V, images, cams, vis).energy
    view = portrait_cameras(V, n_views=1, size=(200, 300))[0]
    return consistency_pictures(V, F, energy, view, t_lods=T_LOD_SWEEP)


def _grid(images: list[np.ndarray], *, cols: int) -> np.ndarray:
    h = max(i.shape[0] for i in images)
    w = max(i.shape[1] for i in images)
    rows = (len(images) + cols - 1) // cols
    canvas = np.full((rows * h, cols * w, 3), 255, np.uint8)
    for k, im in enumerate(images):
        r, c = divmod(k, cols)
        im = im if im.ndim == 3 else np.repeat(im[..., None], 3, axis=2)
        canvas[r * h:r * h + im.shape[0], c * w:c * w + im.shape[1]] = im
    return canvas


def _read_rgb(path: Path) -> np.ndarray:
    import cv2

    img = cv2.imread(str(path), cv2.IMREAD_COLOR)
    if img is None:
        raise OSError(f"{path}: unreadable image")
    return cv2.cvtColor(img, cv2.COLOR_BGR2RGB)


def _error_colors(err_m: np.ndarray, top_m: float) -> np.ndarray:
    from matplotlib import colormaps

    return colormaps["magma"](np.clip(err_m / top_m, 0, 1))[:, :3]


def write_demo_report(
    out: Path,
    *,
    session: Any,
    calibration: Any,
    imported: Any,
    result: Any,
    timings_s: dict[str, float],
) -> Path:
    """Write ``out/report.html`` (and ``out/figures/``) for a finished demo run."""
    from calib.compare import compare_rigs
    from studiocap.evaluate import evaluate_output, surface_error
    from toolkit.rig_file import read_rig
    from toolkit.mesh import read_mesh

    recon = Path(result.out)
    truth = Path(session.truth)
    rep = Report(out, title="studiocap demo: a simulated studio session, reconstructed")
    rep.paragraph(
        f"{len(session.cameras)} cameras, {session.frames} frames; the actor holds the initialization pose for "
        f"frames {session.init_frames[0]}-{session.init_frames[-1]}, then walks, turns and moves arms and torso. "
        "Every figure below is measured against the simulation's ground truth."
    )

    # -- timings -----------------------------------------------------------------
    rep.heading("Timings")
    recon_report = json.loads((recon / "report.json").read_text())
    stage = recon_report.get("timings_s", {})
    rows = [(k, v) for k, v in timings_s.items()]
    rep.table(rows, header=("demo stage", "seconds"))
    n_frames = max(1, len(result.frames))
    iterations = max(1, int(recon_report["config"]["skeleton_iterations"]))  # report.json always holds it
    ours = {
        "skeleton adaptation, per iteration": stage.get("skeleton_adaptation", float("nan")) / iterations,
        "spatio-temporal FFD, K = 5": stage.get("stc", float("nan")),
        "dynamic refinement, per frame": stage.get("refine", float("nan")) / n_frames,
    }
    rep.table([(k, ours[k], v) for k, v in PAPER_TIMINGS_S.items()],
              header=("step", "studiocap [s] (this machine)", "paper [s] (2005, Pentium 4 + GeForce 6800)"))
    rep.mapping({k: v for k, v in stage.items()}, header=("reconstruction stage", "seconds"))
    rep.paragraph(f"{n_frames} frames reconstructed; pose estimation "
                  f"{(stage.get('pose_tracking', 0) + stage.get('pose_final', 0)) / n_frames:.2f} s per frame.")

    # -- rig and calibration -----------------------------------------------------
    rep.heading("Calibration")
    rig = calibration.rig
    rep.figure(plot_rig(rig, rep.figures / "rig.png", title="calibrated rig"), caption="the calibrated rig")
    true_rig = read_rig(truth / "rig.toml")
    errs = compare_rigs(rig, true_rig)
    rep.table(
        [(c.name, 100 * errs.focal_rel[i], 1000 * errs.centre_m[i], errs.rotation_deg[i]) for i, c in enumerate(true_rig)],
        header=("camera", "focal error [%]", "centre error [mm]", "rotation error [deg]"),
    )
    rep.paragraph(f"RMS reprojection error {rig.error_px:.3f} px; scale of the aligning similarity {errs.scale:.5f}.")

    # -- silhouettes ---------------------------------------------------------------
    rep.heading("Silhouettes by background subtraction")
    ious = mask_accuracy(Path(imported.take), truth)
    rep.mapping(ious, header=("camera", "mask IoU vs exact"))

    # -- silhouette fit ------------------------------------------------------------
    rep.heading("Silhouette fit (Sect. 6)")
    over = recon / "overlays"
    if over.is_dir():
        frames = result.frames
        for f in sorted({frames[0], frames[len(frames) // 2], frames[-1]}):
            pics = [
                _read_rgb(over / cam / f"{f:06d}.png")
                for cam in session.cameras
                if (over / cam / f"{f:06d}.png").is_file()
            ]
            if pics:
                rep.image(f"overlay_{f:06d}", _grid(pics, cols=4),
                          caption=f"frame {f}: fitted silhouette over the images, XOR pixels coloured")
    mean_iou = {cam: float(np.mean([fr["silhouette_iou"][cam] for fr in recon_report["frames"]
                                    if cam in fr.get("silhouette_iou", {})] or [np.nan]))
                for cam in session.cameras}
    rep.mapping(mean_iou, header=("camera", "fit IoU, mean over frames"))

    # -- accuracy against the truth -------------------------------------------------
    rep.heading("Accuracy against the ground truth")
    ev = evaluate_output(recon, truth, take=imported.take)
    rep.mapping({"mean joint error [mm]": 1000 * ev.joint_error_mean_m,
                 **{f"  {j} [mm]": 1000 * e for j, e in ev.joint_error_per_joint_m.items()}},
                header=("joints", ""))
    srows = []
    for st, vals in ev.surface.items():
        srows.append((st, 1000 * vals["mean"], 1000 * vals["detail"], 1000 * vals["elsewhere"],
                      1000 * vals["recon_to_truth"]))
    rep.table(srows, header=("surface", "mean [mm]", "detail regions [mm]", "elsewhere [mm]", "recon -> truth [mm]"))
    if "stc" in ev.surface and "refined" in ev.surface:
        a, b = ev.surface["stc"], ev.surface["refined"]
        rep.paragraph(
            f"Refinement changes the error in the regions with dynamic detail by "
            f"{100 * (b['detail'] - a['detail']) / a['detail']:+.1f}% and elsewhere by "
            f"{100 * (b['elsewhere'] - a['elsewhere']) / a['elsewhere']:+.1f}%."
        )

    # -- error maps before and after refinement ----------------------------------------
    try:
        from toolkit.refine.pictures import render_vertex_colors
    except ImportError:  # pragma: no cover - refinement pictures are optional
        render_vertex_colors = None
    if render_vertex_colors is not None and ev.frames:
        f = ev.frames[len(ev.frames) // 2]
        Vt, Ft = read_mesh(truth / "meshes" / f"{f:06d}.ply")
        Vn = read_mesh(truth / "meshes_nodetail" / f"{f:06d}.ply").V
        cams = portrait_cameras(Vt, n_views=2, size=(240, 360))
        pics = []
        for sub in ("meshes_stc", "meshes"):
            p = recon / sub / f"{f:06d}.ply"
            if p.is_file():
                Vr, Fr = read_mesh(p)
                se = surface_error(Vr, Fr, Vt, Ft, V_true_nodetail=Vn)
                pics += render_vertex_colors(Vt, Ft, _error_colors(se.to_recon, 0.02), cams)
        if pics:
            rep.image("error_maps", _grid(pics, cols=len(cams)),
                      caption=f"frame {f}: distance of the true surface to the reconstruction, 0 (black) to 20 mm "
                              "(yellow); top row silhouette fit, bottom row after refinement")
        detail = np.linalg.norm(Vt - Vn, axis=1)
        rep.image("true_detail", _grid(render_vertex_colors(Vt, Ft, _error_colors(detail, 0.015), cams), cols=2),
                  caption=f"frame {f}: the true dynamic detail, 0 to 15 mm")
    if ev.frames:
        f = ev.frames[len(ev.frames) // 2]
        pics = consistency_sweep(Path(imported.take), recon, f)
        if pics:
            rep.image("consistency_sweep", _grid(pics, cols=len(pics)),
                      caption=f"frame {f}: colour consistency E_I of the silhouette fit for T_LOD = "
                              f"{', '.join(str(int(t)) for t in T_LOD_SWEEP)} (as the paper's Fig. 5a): "
                              "red consistent, black inconsistent, grey seen by fewer than two cameras")
    _free_viewpoint_section(rep, recon, truth, Path(imported.take), ev)
    _viewer_section(rep, recon, out)
    report_json = out / "demo.json"
    from toolkit.fileio import write_json  # strict JSON: a NaN figure is written as null

    write_json(report_json, {"timings_s": timings_s, "mask_iou": ious, "fit_iou": mean_iou,
                             "evaluation": ev.as_dict(),
                             "calibration": {"rms_px": rig.error_px,
                                             "focal_rel_max": float(errs.focal_rel.max()),
                                             "centre_m_max": float(errs.centre_m.max()),
                                             "rotation_deg_max": float(errs.rotation_deg.max())}}, indent=1)
    return rep.write()


def _free_viewpoint_section(rep: Report, recon: Path, truth: Path, take_dir: Path, ev: Any) -> None:
    """The reconstruction rendered in a hidden camera beside that camera's true image."""
    from studiocap.freeview import evaluate_hidden_views

    if not ev.free_viewpoint or not ev.frames:
        return
    rep.heading("Free viewpoint: a camera the reconstruction never saw")
    rows = []
    for stage, name in (("stc", "silhouette fit"), ("refined", "refined")):
        m = ev.free_viewpoint.get(stage, {}).get("mean")
        if m:
            rows.append((name, m["psnr_box_db"], m["ssim_box"], m["psnr_image_db"], m["ssim_image"], m["mask_iou"]))
    rep.table(rows, header=("meshes", "PSNR in the box [dB]", "SSIM in the box", "PSNR whole image [dB]",
                            "SSIM whole image", "mask IoU"))
    f = ev.frames[len(ev.frames) // 2]
    shots = rep.figures / "hidden_views"
    evaluate_hidden_views(recon, take_dir, truth, frames=(f, f + 1), write_dir=shots)
    hidden = truth / "hidden"
    for cam_dir in sorted(p for p in (hidden / "images").iterdir() if p.is_dir()):
        cam = cam_dir.name
        render_p = shots / cam / f"{f:06d}.png"
        if not render_p.is_file():
            continue
        true_rgb = _read_rgb(cam_dir / f"{f:06d}.png").astype(np.float32)
        mask = _read_rgb(hidden / "masks" / cam / f"{f:06d}.png")[..., 0] > 127
        rgba = cv2.cvtColor(cv2.imread(str(render_p), cv2.IMREAD_UNCHANGED), cv2.COLOR_BGRA2RGBA).astype(np.float32)
        shown = rgba[..., :3] * (rgba[..., 3:] / 255.0)
        truth_shown = true_rgb * mask[..., None]
        err = np.clip(np.abs(shown - truth_shown).mean(axis=2) * 4, 0, 255)
        ys, xs = np.nonzero(mask | (rgba[..., 3] > 0))
        if ys.size == 0:
            continue
        m = 8  # the person's box, a margin around it
        y0, y1 = max(0, ys.min() - m), min(mask.shape[0], ys.max() + 1 + m)
        x0, x1 = max(0, xs.min() - m), min(mask.shape[1], xs.max() + 1 + m)
        panel = np.hstack([a[y0:y1, x0:x1] for a in (truth_shown, shown, np.repeat(err[..., None], 3, axis=2))])
        panel = panel.astype(np.uint8)
        rep.image(f"hidden_{cam}_{f:06d}", panel,
                  caption=f"hidden camera {cam}, frame {f}: true image, the refined reconstruction textured from "
                          "the input cameras and rendered there (studiocap render), and 4x the absolute error")


def _viewer_section(rep: Report, recon: Path, out: Path) -> None:
    """The animated performance in an offline three.js page next to the report."""
    from studiocap.export import read_performance
    from studiocap.export.viewer import write_viewer

    try:
        page = write_viewer(read_performance(recon), out / "viewer", title="studiocap demo performance")
    except OSError as exc:  # three.js missing (no npm at set-up): say so in the report
        rep.paragraph(f"The performance viewer is not available here: {exc}")
        return
    rep.heading("The performance in 3D")
    rep.embed(page.relative_to(out).as_posix(), title="the animated performance")
    rep.link(page.relative_to(out).as_posix(), "Open the animated performance",
             after=" (glTF, orbit with the mouse; works offline from this folder).")


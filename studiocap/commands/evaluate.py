"""``studiocap evaluate``: the figures of a reconstruction against a simulated session's truth.

``studiocap evaluate OUT --truth TRUTH_DIR [--json FILE] [--frames A:B]`` prints the
silhouette IoU in the input and hidden cameras, the surface distance both ways (mean and
95th percentile), and the per-joint errors (:func:`studiocap.evaluate.evaluate_output`);
``--json`` writes them as strict JSON (``studiocap-evaluation/1``, non-finite values as
``null``); ``--picture PNG`` a picture of the surface error on the body.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from ._common import parse_frames

__all__ = ["add_parser", "run", "format_evaluation"]


def add_parser(sub: argparse._SubParsersAction) -> argparse.ArgumentParser:
    p = sub.add_parser(
        "evaluate",
        help="figures of a reconstruction against a simulated session's truth",
        description="Compare a reconstruction output folder (studiocap reconstruct --out OUT) with the truth/ "
        "folder of a simulated session: silhouette IoU in the input cameras and in the hidden cameras of "
        "truth/hidden/, surface distance both ways (mean, 95th percentile), per-joint errors.",
    )
    p.add_argument("out", metavar="OUT", help="reconstruction output folder")
    p.add_argument("--truth", required=True, metavar="TRUTH_DIR", help="the session's truth/ folder")
    p.add_argument("--json", default=None, metavar="FILE", help="also write the figures as JSON to FILE")
    p.add_argument("--frames", type=parse_frames, default=None, metavar="A:B", help="only these frames")
    p.add_argument("--no-silhouettes", action="store_true", help="skip the silhouette IoU (faster)")
    p.add_argument("--take", default=None, metavar="TAKE",
                   help="the take OUT was made from, for renders in the hidden cameras (default: TRUTH_DIR/../take)")
    p.add_argument("--no-renders", action="store_true", help="skip the free-viewpoint renders in the hidden cameras")
    p.add_argument("--picture", default=None, metavar="PNG",
                   help="also write a picture of the surface error on the body (the middle frame's true surface from "
                   "four sides, coloured by its distance to the silhouette fit and, where present, to the refined "
                   "meshes: PNG and PNG's stem + '_refined.png')")
    return p


def format_evaluation(doc: dict, *, refined: bool = True) -> str:
    """Human-readable lines of an ``Evaluation.as_dict()``, millimetres and IoU; with
    ``refined=False`` (``reconstruct --no-refine``) ``meshes/`` is named as the silhouette
    fit it holds."""

    def mm(x) -> str:
        return "-" if x is None else f"{1000 * x:.1f}"

    def iou(x) -> str:
        return "-" if x is None else f"{x:.3f}"

    fr = doc["frames"]
    lines = [f"frames: {len(fr)}" + (f" ({fr[0]}..{fr[-1]})" if fr else "")]
    if doc.get("report_iou_mean") is not None:
        lines.append(f"IoU in the input cameras, report.json (against the take's masks): {iou(doc['report_iou_mean'])}")
    meshes = "refined (meshes)" if refined else "meshes (not refined, --no-refine: the silhouette fit again)"
    for stage, name in (("stc", "silhouette fit (meshes_stc)"), ("refined", meshes)):
        sil, sur = doc["silhouette"].get(stage), doc["surface"].get(stage)
        if not sil and not sur:
            continue
        lines.append(f"{name}:")
        if sil:
            for kind in ("input", "hidden"):
                if kind in sil:
                    cams = " ".join(f"{c} {iou(v)}" for c, v in sil[kind].items())
                    lines.append(f"  IoU {kind:6s} mean {iou(sil[f'{kind}_mean'])}, min {iou(sil[f'{kind}_min'])}: {cams}")
        if sur:
            lines.append(f"  surface both ways: mean {mm(sur['both_mean'])} mm, p95 {mm(sur['both_p95'])} mm "
                         f"(truth->recon mean {mm(sur['mean'])}, p95 {mm(sur['p95'])}; recon->truth mean "
                         f"{mm(sur['recon_to_truth'])}, p95 {mm(sur['recon_to_truth_p95'])})")
    for stage, name in (("stc", "silhouette fit"), ("refined", "refined")):
        fv = doc.get("free_viewpoint", {}).get(stage)
        if fv:
            m = fv["mean"]

            def num(x, fmt):
                return "-" if x is None else format(x, fmt)

            lines.append(f"free viewpoint, {name}, hidden cameras: PSNR {num(m['psnr_box_db'], '.2f')} dB and SSIM "
                         f"{num(m['ssim_box'], '.4f')} in the person's box; whole image PSNR "
                         f"{num(m['psnr_image_db'], '.2f')} dB, SSIM {num(m['ssim_image'], '.4f')}; "
                         f"mask IoU {num(m['mask_iou'], '.4f')}")
    lines.append(f"joints: mean {mm(doc['joint_error_mean_m'])} mm")
    for j, e in doc["joint_error_per_joint_m"].items():
        lines.append(f"  {j:11s} mean {mm(e)} mm, max {mm(doc['joint_error_max_m'].get(j))} mm")
    lines += [f"warning: {w}" for w in doc.get("warnings", [])]
    return "\n".join(lines)


def run(args: argparse.Namespace) -> int:
    from studiocap.evaluate import evaluate_output

    out, truth = Path(args.out), Path(args.truth)
    if not out.is_dir():
        raise OSError(f"{out}: no such reconstruction output folder")
    if not truth.is_dir():
        raise OSError(f"{truth}: no such truth folder")
    from studiocap.run_state import check_beside_output
    from toolkit.fileio import atomic_write

    for target in (args.json, args.picture):
        if target:
            check_beside_output(target, out, truth_folder=truth, take=args.take)
    if args.picture and Path(args.picture).suffix.lower() not in (".png", ".jpg", ".jpeg"):
        raise ValueError(f"--picture {args.picture}: give a .png or .jpg file name")
    frames = None
    if args.frames is not None:
        a, b = args.frames
        if a is not None and b is not None and b <= a:
            raise ValueError(f"--frames {a}:{b} selects no frame")
        frames = range(a or 0, b if b is not None else 10**9)
    ev = evaluate_output(out, truth, frames=frames, silhouettes=not args.no_silhouettes, take=args.take,
                         renders=not args.no_renders)
    doc = ev.as_dict()
    report = out / "report.json"
    try:
        refined = bool(json.loads(report.read_text()).get("refined", True)) if report.is_file() else True
    except (OSError, ValueError, AttributeError):
        refined = True  # the figures do not depend on it: only their label
    print(format_evaluation(doc, refined=refined))
    if args.json:
        atomic_write(args.json, json.dumps(doc, indent=1, allow_nan=False) + "\n")
    if args.picture:
        from studiocap.evaluate import write_surface_error_picture

        pic = Path(args.picture)
        f = write_surface_error_picture(pic, out, truth, stage="stc")
        print(f"surface error picture (silhouette fit, frame {f}): {pic}")
        if (out / "meshes").is_dir() and any((out / "meshes").glob("*.ply")):
            ref = pic.with_name(pic.stem + "_refined.png")
            write_surface_error_picture(ref, out, truth, frame=f, stage="refined")
            print(f"surface error picture (refined, frame {f}): {ref}")
    return 0

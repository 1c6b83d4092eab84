"""Benchmark and accuracy of the dynamic shape refinement (Sect. 7) on the simulated studio.

Refines a silhouette fit (``--stc OUT``: a reconstruction output folder with
``meshes_stc/`` and ``poses.json``) of a simulated session (``--session DIR``: a
``studiocap simulate`` folder with ``take/`` and ``truth/``), writes the refined meshes
to a scratch output folder next to the STC meshes, and measures both with
:func:`studiocap.evaluate.evaluate_output` (exposed outer surface only, detail regions
= true detail > 2 mm). Without ``--stc`` the start is the true surface without its
dynamic detail (``truth/meshes_nodetail``), which isolates Sect. 7 from the fit.

Images: the take's, colour-corrected with the colour transforms of ``truth/rig.toml``
(as a colour-calibrated rig would). Masks: background subtraction against
``take/background/<cam>.png`` (:func:`ingest.background.subtract_background`, what the
pipeline does), or the exact ``truth/masks`` with ``--true-masks``.

Prints seconds per frame (and per stage), the surface errors before and after, the
change against the goals of issue 8 (detail -30 %, elsewhere at most +5 %) and the
silhouette IoU against the exact masks before and after (mean, and the (frame, camera)
pairs where it fell). Frame ``f`` draws its seeds from ``default_rng([0, f])``, as the
pipeline does (``--one-stream``: one generator through all frames, as before #18).
Fields of :class:`toolkit.refine.RefineOptions` (whose defaults are the pipeline's) are
set with ``--option NAME=VALUE`` and the weights of Eq. 3 with ``--weight NAME=VALUE``.
Run::

    .venv/bin/python bench/bench_refine.py --session /tmp/devF/sim512 --stc /tmp/devF/out512c --frames 0:24
    .venv/bin/python bench/bench_refine.py --session DIR --stc OUT --option t_rim_px=inf --weight rim=0
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import cv2
import numpy as np

from studiocap.evaluate import evaluate_output
from toolkit.rig_file import read_rig
from toolkit.mesh import read_mesh, read_vertex_labels, write_mesh
from toolkit.refine import RefineOptions, parse_refine_options, refine_sequence
from toolkit.render import render_silhouette
from toolkit.silhouette import silhouette_iou


def _rgb(path: Path) -> np.ndarray:
    img = cv2.imread(str(path), cv2.IMREAD_COLOR)
    if img is None:
        raise SystemExit(f"{path}: cannot read image")
    return cv2.cvtColor(img, cv2.COLOR_BGR2RGB)


def _mask(path: Path) -> np.ndarray:
    m = cv2.imread(str(path), cv2.IMREAD_GRAYSCALE)
    if m is None:
        raise SystemExit(f"{path}: cannot read mask")
    return m > 127


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--session", type=Path, help="a `studiocap simulate` folder (default: simulate one)")
    ap.add_argument("--stc", type=Path, help="a reconstruction output folder with meshes_stc/ and poses.json "
                    "(default: the true surface without detail)")
    ap.add_argument("--frames", default="8:12", help="A:B, frames to refine (default 8:12)")
    ap.add_argument("--size", default="512x512", help="image size when simulating (default 512x512)")
    ap.add_argument("--true-masks", action="store_true", help="use truth/masks instead of background subtraction")
    ap.add_argument("--t-lod", type=float, default=None, help="T_LOD (default: toolkit.refine.DEFAULT_T_LOD)")
    ap.add_argument("--sigma-frames", type=float, default=1.0)
    ap.add_argument("--option", action="append", default=[], metavar="NAME=VALUE",
                    help="a field of toolkit.refine.RefineOptions, e.g. stencil_radius_m=0.004")
    ap.add_argument("--weight", action="append", default=[], metavar="NAME=VALUE",
                    help="a field of toolkit.refine.DisplacementWeights, e.g. rim=1000")
    ap.add_argument("--one-stream", action="store_true",
                    help="draw every frame's seeds from one generator (before #18) instead of the pipeline's "
                         "default_rng([0, frame]) per frame")
    ap.add_argument("--keep", type=Path, help="write the output folder here instead of a temporary one")
    args = ap.parse_args()
    a, b = (int(x) for x in args.frames.split(":"))
    tmp = tempfile.TemporaryDirectory()
    session = args.session
    if session is None:
        session = Path(tmp.name) / "sim"
        print(f"simulating {b} frames at {args.size} into {session} ...", flush=True)
        exe = Path(sys.executable).with_name("studiocap")
        subprocess.run([str(exe), "simulate", "--actor", "template", "--out", str(session), "--frames", str(b), "--size", args.size,
                        "--calibration-frames", "0", "--quiet"], check=True)
    truth = session / "truth"
    rig = read_rig(truth / "rig.toml")
    cams = list(rig.cameras)
    frames = list(range(a, b))
    out = args.keep if args.keep is not None else Path(tmp.name) / "out"
    (out / "meshes").mkdir(parents=True, exist_ok=True)
    (out / "meshes_stc").mkdir(parents=True, exist_ok=True)
    poses_src = (args.stc if args.stc is not None else truth) / "poses.json"
    shutil.copyfile(poses_src, out / "poses.json")

    stc, images, masks, exact = [], [], [], []
    F = seg = None
    for f in frames:
        name = f"{f:06d}.ply"
        src = (args.stc / "meshes_stc" / name) if args.stc is not None else (truth / "meshes_nodetail" / name)
        m0 = read_mesh(src)
        F = m0.F
        seg = read_vertex_labels(src, name="segment")
        stc.append(m0.V)
        write_mesh(out / "meshes_stc" / name, m0.V, m0.F, labels=seg, label_name="segment")
        raw = [_rgb(session / "take" / "images" / c.name / name.replace(".ply", ".png")) for c in cams]
        images.append([c.apply_color_transform(im) for c, im in zip(cams, raw)])
        exact.append([_mask(truth / "masks" / c.name / name.replace(".ply", ".png")) for c in cams])
        if args.true_masks:
            masks.append(exact[-1])
        else:
            from ingest.background import subtract_background

            masks.append([subtract_background(im, _rgb(session / "take" / "background" / f"{c.name}.png"))
                          for c, im in zip(cams, raw)])
    texts = ([f"t_lod={args.t_lod}"] if args.t_lod is not None else []) + args.option + [f"weights.{w}" for w in args.weight]
    options = parse_refine_options(texts)
    opts = {f.name: getattr(options, f.name) for f in dataclasses.fields(options)
            if getattr(options, f.name) != getattr(RefineOptions(), f.name)}
    t0 = time.perf_counter()
    res = refine_sequence(np.stack(stc), F, images, cams, masks, sigma_frames=args.sigma_frames,
                          vertex_segment=seg, options=options,
                          rng=0 if args.one_stream else [np.random.default_rng([0, f]) for f in frames])
    wall = time.perf_counter() - t0
    for t, f in enumerate(frames):
        write_mesh(out / "meshes" / f"{f:06d}.ply", res.V[t], F, labels=seg, label_name="segment")
    per_frame = [r.stats["timings_s"]["total"] for r in res.frames]
    print(f"{len(stc[0])} vertices, {len(cams)} cameras at {cams[0].width}x{cams[0].height}, frames {a}..{b - 1}, "
          f"start: {'STC ' + str(args.stc) if args.stc else 'true surface without detail'}, "
          f"masks: {'exact' if args.true_masks else 'background subtraction'}")
    print(f"refine_sequence: {wall:.2f} s wall for {len(frames)} frames; per frame median {np.median(per_frame):.2f} s "
          f"(max {max(per_frame):.2f} s)")
    stages = {k: np.median([r.stats["timings_s"][k] for r in res.frames]) for k in res.frames[0].stats["timings_s"]}
    print("  per-frame stage medians [s]: " + ", ".join(f"{k} {v:.3f}" for k, v in stages.items()))
    for t, f in enumerate(frames):
        st = res.frames[t].stats
        print(f"  frame {f}: {st['n_inconsistent']} inconsistent, {st['n_patches']} patches, {st['n_seeds']} seeds "
              f"({st['n_seeds_accepted']} accepted), mean |d| {st['mean_abs_displacement_m'] * 1e3:.2f} mm")
    ev = evaluate_output(out, truth, frames=frames)
    s0, s1 = ev.surface["stc"], ev.surface["refined"]
    for row in ev.per_frame:
        print(f"  frame {row['frame']}: detail {row['stc']['detail'] * 1e3:.2f} -> {row['refined']['detail'] * 1e3:.2f} mm, "
              f"elsewhere {row['stc']['elsewhere'] * 1e3:.3f} -> {row['refined']['elsewhere'] * 1e3:.3f} mm")
    print(f"exposed-surface error, mean: {s0['mean'] * 1e3:.3f} -> {s1['mean'] * 1e3:.3f} mm")
    print(f"  regions with dynamic detail: {s0['detail'] * 1e3:.3f} -> {s1['detail'] * 1e3:.3f} mm "
          f"({100 * (1 - s1['detail'] / s0['detail']):+.1f} % reduction; goal >= 30 %)")
    print(f"  elsewhere: {s0['elsewhere'] * 1e3:.3f} -> {s1['elsewhere'] * 1e3:.3f} mm "
          f"(change {100 * (s1['elsewhere'] / s0['elsewhere'] - 1):+.1f} %; goal <= +5 %)")
    print(f"  reconstructed to truth: {s0['recon_to_truth'] * 1e3:.3f} -> {s1['recon_to_truth'] * 1e3:.3f} mm")
    iou0, iou1 = [], []
    for t in range(len(frames)):
        for c, m in zip(cams, exact[t]):
            iou0.append(silhouette_iou(render_silhouette(stc[t], F, c), m))
            iou1.append(silhouette_iou(render_silhouette(res.V[t], F, c), m))
    print(f"silhouette IoU against the exact masks (mean over cameras and frames): {np.mean(iou0):.4f} -> {np.mean(iou1):.4f}; "
          f"lower after refinement in {int(np.sum(np.array(iou1) < np.array(iou0)))} of {len(iou0)} (frame, camera) pairs, "
          f"worst change {min(np.array(iou1) - np.array(iou0)):+.4f}")
    summary = {"seconds_per_frame_median": float(np.median(per_frame)), "stc": s0, "refined": s1,
               "iou_stc": float(np.mean(iou0)), "iou_refined": float(np.mean(iou1)),
               "options": {k: (v._asdict() if hasattr(v, "_asdict") else v) for k, v in opts.items()}}
    print("json " + json.dumps(summary))
    tmp.cleanup()


if __name__ == "__main__":
    main()

"""Benchmark and accuracy of the dynamic shape refinement (Sect. 7) on the simulated studio.

Until the silhouette fit exists this isolates Sect. 7: the "STC" surface is the true
surface without its dynamic detail (``truth/meshes_nodetail``), the target the true
surface (``truth/meshes``), the images the take's, colour-corrected with the exact rig
(``truth/rig.toml``), the silhouettes the exact ones (``truth/masks``).

Prints, over the frames refined: seconds per frame, the mean surface error to the
truth (point to true mesh) in the regions with dynamic detail (> 2 mm) and elsewhere,
before and after, the same restricted to the outer surface (vertices not inside
another segment's closed shell: the body's segments overlap at the joints, and a
vertex inside another segment is hidden in every image), and the silhouette IoU
before and after. Run::

    .venv/bin/python bench/bench_refine.py                  # simulates a session in a temp dir
    .venv/bin/python bench/bench_refine.py --session DIR    # an existing `studiocap simulate` folder
"""

from __future__ import annotations

import argparse
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import cv2
import numpy as np

from toolkit.camera import read_rig
from toolkit.mesh import read_mesh, read_vertex_labels
from toolkit.refine import refine_sequence
from toolkit.render import render_silhouette
from toolkit.silhouette import silhouette_iou

DETAIL_M = 0.002  # a vertex is in a "region with dynamic detail" where the detail exceeds this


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


def _surface_error(V: np.ndarray, target_V: np.ndarray, target_F: np.ndarray) -> np.ndarray:
    import igl

    d2, _, _ = igl.point_mesh_squared_distance(V, target_V, target_F)
    return np.sqrt(d2)


def _outer_surface(V: np.ndarray, F: np.ndarray, seg: np.ndarray | None) -> np.ndarray:
    """Vertices not inside another body segment (the segments are closed, overlapping shells).

    A vertex inside another segment's volume is hidden in every image, whatever its
    position: no image-based method can recover detail there.
    """
    import igl

    out = np.ones(len(V), bool)
    if seg is None:
        return out
    for s in np.unique(seg):
        faces = F[(seg[F] == s).all(axis=1)]
        others = np.flatnonzero(seg != s)
        if len(faces) and len(others):
            w = igl.winding_number(V, faces, V[others])
            out[others[np.abs(w) > 0.5]] = False
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--session", type=Path, help="a `studiocap simulate` folder (default: simulate one)")
    ap.add_argument("--frames", default="8:12", help="A:B, frames to refine (default 8:12)")
    ap.add_argument("--size", default="512x512", help="image size when simulating (default 512x512)")
    ap.add_argument("--t-lod", type=float, default=None, help="T_LOD (default: toolkit.refine.DEFAULT_T_LOD)")
    ap.add_argument("--sigma-frames", type=float, default=1.0)
    ap.add_argument("--seed-fraction", type=float, default=0.1, help="M / N seeds per patch (default 0.1, the paper's)")
    ap.add_argument("--no-polish", action="store_true")
    ap.add_argument("--option", action="append", default=[], metavar="NAME=VALUE",
                    help="another keyword option of refine_surface (a number), e.g. stencil_radius_m=0.004")
    args = ap.parse_args()
    a, b = (int(x) for x in args.frames.split(":"))
    tmp = None
    session = args.session
    if session is None:
        tmp = tempfile.TemporaryDirectory()
        session = Path(tmp.name) / "sim"
        print(f"simulating {b} frames at {args.size} into {session} ...", flush=True)
        exe = Path(sys.executable).with_name("studiocap")
        subprocess.run([str(exe), "simulate", "--out", str(session), "--frames", str(b), "--size", args.size,
                        "--calibration-frames", "0", "--quiet"], check=True)
    rig = read_rig(session / "truth" / "rig.toml")
    cams = list(rig.cameras)
    frames = list(range(a, b))
    stc, target, images, masks = [], [], [], []
    F = seg = None
    for f in frames:
        name = f"{f:06d}.ply"
        m0 = read_mesh(session / "truth" / "meshes_nodetail" / name)
        m1 = read_mesh(session / "truth" / "meshes" / name)
        F = m0.F
        seg = read_vertex_labels(session / "truth" / "meshes_nodetail" / name, name="segment")
        stc.append(m0.V)
        target.append(m1)
        images.append([c.apply_color_transform(_rgb(session / "take" / "images" / c.name / f"{f:06d}.png")) for c in cams])
        masks.append([_mask(session / "truth" / "masks" / c.name / f"{f:06d}.png") for c in cams])
    opts = {"seed_fraction": args.seed_fraction}
    if args.t_lod is not None:
        opts["t_lod"] = args.t_lod
    for o in args.option:
        k, _, v = o.partition("=")
        opts[k] = float(v) if "." in v or "e" in v else int(v)
    t0 = time.perf_counter()
    res = refine_sequence(np.stack(stc), F, images, cams, masks, sigma_frames=args.sigma_frames,
                          vertex_segment=seg, rng=0, polish=not args.no_polish, **opts)
    wall = time.perf_counter() - t0
    per_frame = [r.stats["timings_s"]["total"] for r in res.frames]
    print(f"{len(stc[0])} vertices, {len(cams)} cameras at {cams[0].width}x{cams[0].height}, frames {a}..{b - 1}")
    print(f"refine_sequence: {wall:.2f} s wall for {len(frames)} frames; per frame median {np.median(per_frame):.2f} s "
          f"(max {max(per_frame):.2f} s)")
    stages = {k: np.median([r.stats["timings_s"][k] for r in res.frames]) for k in res.frames[0].stats["timings_s"]}
    print("  per-frame stage medians [s]: " + ", ".join(f"{k} {v:.3f}" for k, v in stages.items()))
    e_in0, e_in1, e_out0, e_out1, iou0, iou1 = [], [], [], [], [], []
    v_in0, v_in1, v_out0, v_out1 = [], [], [], []
    for t, f in enumerate(frames):
        detail = np.linalg.norm(target[t].V - stc[t], axis=1) > DETAIL_M
        err0 = _surface_error(stc[t], target[t].V, target[t].F)
        err1 = _surface_error(res.V[t], target[t].V, target[t].F)
        e_in0.append(err0[detail].mean()); e_in1.append(err1[detail].mean())
        e_out0.append(err0[~detail].mean()); e_out1.append(err1[~detail].mean())
        outer = _outer_surface(stc[t], F, seg)
        v_in0.append(err0[detail & outer].mean()); v_in1.append(err1[detail & outer].mean())
        v_out0.append(err0[~detail & outer].mean()); v_out1.append(err1[~detail & outer].mean())
        for c, m in zip(cams, masks[t]):
            iou0.append(silhouette_iou(render_silhouette(stc[t], F, c), m))
            iou1.append(silhouette_iou(render_silhouette(res.V[t], F, c), m))
        st = res.frames[t].stats
        print(f"  frame {f}: {st['n_inconsistent']} inconsistent, {st['n_patches']} patches, {st['n_seeds']} seeds, "
              f"detail region {detail.sum()} vertices: {err0[detail].mean() * 1e3:.2f} -> {err1[detail].mean() * 1e3:.2f} mm, "
              f"elsewhere {err0[~detail].mean() * 1e3:.3f} -> {err1[~detail].mean() * 1e3:.3f} mm; "
              f"of them on the outer surface: detail {(detail & outer).sum()}: "
              f"{err0[detail & outer].mean() * 1e3:.2f} -> {err1[detail & outer].mean() * 1e3:.2f} mm")
    ein0, ein1, eout0, eout1 = (float(np.mean(x)) for x in (e_in0, e_in1, e_out0, e_out1))
    print(f"mean surface error, regions with dynamic detail (> {DETAIL_M * 1e3:.0f} mm): {ein0 * 1e3:.2f} -> {ein1 * 1e3:.2f} mm "
          f"({100 * (1 - ein1 / ein0):+.1f} % reduction; goal >= 30 %)")
    print(f"mean surface error elsewhere: {eout0 * 1e3:.3f} -> {eout1 * 1e3:.3f} mm "
          f"(change {100 * (eout1 / max(eout0, 1e-12) - 1):+.1f} %; goal <= +5 %, or in absolute terms "
          f"{(eout1 - eout0) * 1e3:+.3f} mm)")
    a0, a1, b0, b1 = (float(np.mean(x)) for x in (v_in0, v_in1, v_out0, v_out1))
    print(f"  the same on the outer surface only (vertices not inside another segment, the part any camera can see): "
          f"detail {a0 * 1e3:.2f} -> {a1 * 1e3:.2f} mm ({100 * (1 - a1 / a0):+.1f} % reduction), "
          f"elsewhere {b0 * 1e3:.3f} -> {b1 * 1e3:.3f} mm ({100 * (b1 / max(b0, 1e-12) - 1):+.1f} %)")
    print(f"silhouette IoU (mean over cameras and frames): {np.mean(iou0):.4f} -> {np.mean(iou1):.4f}")
    if tmp is not None:
        tmp.cleanup()


if __name__ == "__main__":
    main()

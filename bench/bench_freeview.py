"""Free-viewpoint rendering: time per frame and view, and quality in the hidden cameras.

Usage::

    .venv/bin/python bench/bench_freeview.py --session SIM [--output OUT] [--frames A:B]

``SIM`` is a simulated session (``studiocap simulate``, with ``truth/hidden/``). With
``--output`` the reconstruction in OUT is rendered (its refined meshes and its
silhouette-fit meshes, side by side); without it, the true surfaces of ``truth/meshes``
(the texturing's upper bound: exact geometry). Prints PSNR and SSIM in the person's box
and over the whole image, the hidden mask IoU, and the median render time of one frame
in one view (the per-frame texturing set-up included, as when one view is rendered; and
without it, as when many views share it).
"""

from __future__ import annotations

import argparse
import os
import platform
import shutil
import statistics
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from ingest.take import Take  # noqa: E402
from studiocap.commands._common import parse_frames  # noqa: E402
from studiocap.freeview import evaluate_hidden_views, output_frames  # noqa: E402
from toolkit.camera import Rig, read_rig  # noqa: E402
from toolkit.freeview import ViewTexturer  # noqa: E402
from toolkit.mesh import read_mesh  # noqa: E402


def timing(out: Path, take: Take, hidden_rig, frames: list[int], mesh_dir: str, rig, repeats: int = 3) -> tuple[float, float]:
    setups, renders = [], []
    for f in frames:
        m = read_mesh(out / mesh_dir / f"{f:06d}.ply")
        cams = list(rig)
        images = [take.image(c.name, f) for c in cams]
        masks = [take.mask(c.name, f) for c in cams]
        masks = None if any(x is None for x in masks) else masks
        for _ in range(repeats):
            t0 = time.perf_counter()
            tx = ViewTexturer(m.V, m.F, cams, images, masks=masks)
            t1 = time.perf_counter()
            tx.render(hidden_rig[0])
            t2 = time.perf_counter()
            setups.append(t1 - t0)
            renders.append(t2 - t1)
    return statistics.median(s + r for s, r in zip(setups, renders)), statistics.median(renders)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--session", required=True, type=Path)
    ap.add_argument("--output", type=Path, default=None)
    ap.add_argument("--frames", type=parse_frames, default=None)
    args = ap.parse_args()
    sim = args.session
    take = Take.open(sim / "take")
    hidden = read_rig(sim / "truth" / "hidden" / "rig.toml")
    tmp = None
    if args.output is None:
        tmp = Path(tempfile.mkdtemp(prefix="bench_freeview_"))
        shutil.copytree(sim / "truth" / "meshes", tmp / "meshes")
        out, kinds = tmp, [("true surface", "meshes")]
    else:
        out = args.output
        kinds = [("refined", "meshes"), ("silhouette fit", "meshes_stc")]
        kinds = [k for k in kinds if (out / k[1]).is_dir()]
    cam = hidden[0]
    rig = None
    if all(c.color_transform is None for c in take.rig):
        # a simulated take carries no colour calibration: blend in the reference colours
        # through the true colour transforms (what calib.colour estimates, README: -94 %)
        truth_rig = read_rig(sim / "truth" / "rig.toml")
        rig = Rig(tuple(truth_rig[c.name] for c in take.rig))
        print("input colours: the true colour transforms of truth/rig.toml (the take has none)")
    print(f"machine: {platform.machine()}, {os.cpu_count()} cores, Python {platform.python_version()}")
    print(f"session {sim}: {len(take.rig)} input cameras, hidden {hidden.names} at {cam.width}x{cam.height} px")
    try:
        for label, mesh_dir in kinds:
            frames = output_frames(out, mesh_dir=mesh_dir, frames=args.frames)
            figs = evaluate_hidden_views(out, take, sim / "truth", frames=args.frames, mesh_dir=mesh_dir, rig=rig)
            m = figs.mean
            print(f"{label:15s} ({len(frames)} frames): PSNR box {m['psnr_box_db']:.2f} dB, SSIM box {m['ssim_box']:.4f}; "
                  f"whole image PSNR {m['psnr_image_db']:.2f} dB, SSIM {m['ssim_image']:.4f}; mask IoU {m['mask_iou']:.4f}")
            one, shared = timing(out, take, hidden, frames[:3], mesh_dir, rig or take.rig)
            print(f"{'':15s} time per frame and view: {one:.3f} s with the frame's set-up, "
                  f"{shared:.3f} s when views share it (median of {3 * len(frames[:3])})")
    finally:
        if tmp is not None:
            shutil.rmtree(tmp)
    return 0


if __name__ == "__main__":
    sys.exit(main())

"""Free-viewpoint rendering: time per frame and view, and quality in the hidden cameras.

Usage::

    .venv/bin/python bench/bench_freeview.py --session SIM [--output OUT] [--frames A:B]
        [--timing-frames N] [--no-silhouettes] [--option NAME=VALUE ...]

``SIM`` is a simulated session (``studiocap simulate``, with ``truth/hidden/``). With
``--output`` the reconstruction in OUT is rendered (its refined meshes and its
silhouette-fit meshes, side by side); without it, the true surfaces of ``truth/meshes``
(the texturing's upper bound: exact geometry). Prints PSNR and SSIM in the person's box
and over the whole image, the hidden mask IoU, and the median render time of one frame
in one view (the per-frame texturing set-up included, as when one view is rendered; and
without it, as when many views share it), wall and CPU time (the machine may be loaded
by other jobs: CPU time is then the comparable figure), and the CPU time of the set-up
and of its reading part (decoding the take's images, the kept silhouettes:
:func:`studiocap.freeview.frame_views`), the rest being the input depth and rim maps.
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
from studiocap.freeview import FrameRenderer, evaluate_hidden_views, frame_views, output_frames  # noqa: E402
from toolkit.camera import Rig
from toolkit.rig_file import read_rig
from toolkit.mesh import read_mesh  # noqa: E402


def timing(out: Path, take: Take, hidden_rig, frames: list[int], mesh_dir: str, rig, repeats: int = 2,
           **options) -> dict[str, float]:
    """Median wall and CPU time [s] of one frame in one view, the frame's set-up (silhouettes
    in the mesh's box, input depth maps) included, and of a view that shares the set-up.

    CPU time is the process's (every thread's); on a machine other jobs load, it is the
    figure to compare: wall time then counts the waiting too.
    """
    state = FrameRenderer(take, rig, list(hidden_rig), out_dir=out)
    cam = hidden_rig[0]
    state.render(state.texturer(*_mesh(out, mesh_dir, frames[0]), frames[0], **options), cam)  # view rays, once
    one_w, one_c, view_w, view_c, setup_c, read_c = [], [], [], [], [], []
    plates: dict = {}  # the clean plates frame_views reads once (when no silhouettes were kept)
    for f in frames:
        V, F = _mesh(out, mesh_dir, f)
        for _ in range(repeats):
            w0, c0 = time.perf_counter(), time.process_time()
            tex = state.texturer(V, F, f, **options)
            cs = time.process_time()
            state.render(tex, cam)
            w1, c1 = time.perf_counter(), time.process_time()
            state.render(tex, cam)
            w2, c2 = time.perf_counter(), time.process_time()
            one_w.append(w1 - w0)
            one_c.append(c1 - c0)
            setup_c.append(cs - c0)
            view_w.append(w2 - w1)
            view_c.append(c2 - c1)
            c3 = time.process_time()
            frame_views(take, f, rig, V, plates=plates, out_dir=out)  # the set-up's reading alone
            read_c.append(time.process_time() - c3)
    med = statistics.median
    return {"one_wall": med(one_w), "one_cpu": med(one_c), "view_wall": med(view_w), "view_cpu": med(view_c),
            "setup_cpu": med(setup_c), "read_cpu": med(read_c), "n": len(one_w)}


def _mesh(out: Path, mesh_dir: str, f: int):
    m = read_mesh(out / mesh_dir / f"{f:06d}.ply")
    return m.V, m.F


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--session", required=True, type=Path)
    ap.add_argument("--output", type=Path, default=None)
    ap.add_argument("--frames", type=parse_frames, default=None)
    ap.add_argument("--timing-frames", type=int, default=4, help="frames timed (evenly spread; default 4)")
    ap.add_argument("--no-silhouettes", action="store_true", help="texture without the input silhouettes")
    ap.add_argument("--option", action="append", default=[], metavar="NAME=VALUE",
                    help="a ViewTexturer option (e.g. edge_supersample=1, k=3), repeatable")
    args = ap.parse_args()
    options = {}
    for o in args.option:
        name, _, value = o.partition("=")
        low = value.lower()
        options[name] = low == "true" if low in ("true", "false") else float(value) if "." in value else int(value)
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
        # through the true colour transforms (what calib.color estimates, README: -94 %)
        truth_rig = read_rig(sim / "truth" / "rig.toml")
        rig = Rig(tuple(truth_rig[c.name] for c in take.rig))
        print("input colours: the true colour transforms of truth/rig.toml (the take has none)")
    print(f"machine: {platform.machine()}, {os.cpu_count()} cores, Python {platform.python_version()}, "
          f"load average {os.getloadavg()[0]:.1f} at the start")
    print(f"session {sim}: {len(take.rig)} input cameras, hidden {hidden.names} at {cam.width}x{cam.height} px"
          + (f"; options {options}" if options else ""))
    try:
        for label, mesh_dir in kinds:
            frames = output_frames(out, mesh_dir=mesh_dir, frames=args.frames)
            figs = evaluate_hidden_views(out, take, sim / "truth", frames=args.frames, mesh_dir=mesh_dir, rig=rig,
                                         silhouettes=not args.no_silhouettes, **options)
            m = figs.mean
            print(f"{label:15s} ({len(frames)} frames): PSNR box {m['psnr_box_db']:.2f} dB, SSIM box {m['ssim_box']:.4f}; "
                  f"whole image PSNR {m['psnr_image_db']:.2f} dB, SSIM {m['ssim_image']:.4f}; mask IoU {m['mask_iou']:.4f}")
            step = max(1, len(frames) // max(1, args.timing_frames))
            t = timing(out, take, hidden, frames[::step][: args.timing_frames], mesh_dir, rig or take.rig, **options)
            print(f"{'':15s} one frame in one view, set-up included: median {t['one_wall']:.3f} s wall, "
                  f"{t['one_cpu']:.3f} s CPU; a further view of the frame: {t['view_wall']:.3f} s wall, "
                  f"{t['view_cpu']:.3f} s CPU (medians of {t['n']}; load average now {os.getloadavg()[0]:.1f})")
            print(f"{'':15s} CPU of the first view's set-up: {t['setup_cpu']:.3f} s, of which reading the images "
                  f"and silhouettes {t['read_cpu']:.3f} s (the rest: depth and rim maps)")
    finally:
        if tmp is not None:
            shutil.rmtree(tmp)
    return 0


if __name__ == "__main__":
    sys.exit(main())

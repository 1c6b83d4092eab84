"""Free-viewpoint video: render a performer from cameras no one filmed with.

Usage::

    python examples/free_viewpoint.py --out fvv [--size 256] [--views 8]

Simulates a small studio session (8 cameras, a hidden 9th camera for checking), takes
the session's true surfaces as the "reconstruction" (replace them by a
``studiocap reconstruct`` output in real use), textures them view-dependently from the
8 input images (:class:`toolkit.freeview.ViewTexturer`) and renders a turntable of
``--views`` cameras around the actor, then compares the render in the hidden camera
with its real image (PSNR and SSIM in the person's box, mask IoU). Writes
``turntable.png`` (the views side by side) and ``hidden.png`` (true image, render, error).
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import cv2
import numpy as np

from ingest.take import Take
from studiocap.freeview import orbit_cameras
from studiocap.simulate.session import simulate_session
from toolkit.rig_file import read_rig
from toolkit.fileio import read_image
from toolkit.freeview import ViewTexturer, rgba_image, to_camera_colors
from toolkit.image_quality import compare_views
from toolkit.mesh import read_mesh

__all__ = ["main"]


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", required=True, type=Path)
    ap.add_argument("--size", type=int, default=256)
    ap.add_argument("--views", type=int, default=8)
    args = ap.parse_args(argv)
    if args.size < 64 or args.views < 1:
        print("free_viewpoint: --size must be >= 64 and --views >= 1", file=sys.stderr)
        return 2
    sim = args.out / "session"
    simulate_session(sim, actor="template", n_frames=1, size=(args.size, args.size), init_frames=1, calibration_frames=0,
                     hidden_cameras=1, overwrite=True)
    take = Take.open(sim / "take")
    mesh = read_mesh(sim / "truth" / "meshes" / "000000.ply")
    cams = list(take.rig)
    tex = ViewTexturer(mesh.V, mesh.F, cams, [take.image(c.name, 0) for c in cams],
                       masks=[take.mask(c.name, 0) for c in cams] if take.has_masks() else None)

    centre = (mesh.V.min(axis=0) + mesh.V.max(axis=0)) / 2
    views = [rgba_image(tex.render(c)) for c in orbit_cameras(take.rig, centre, args.views)]
    strip = np.hstack([v[..., :3] * (v[..., 3:] / 255.0) for v in views]).astype(np.uint8)
    cv2.imwrite(str(args.out / "turntable.png"), cv2.cvtColor(strip, cv2.COLOR_RGB2BGR))

    hidden = read_rig(sim / "truth" / "hidden" / "rig.toml")[0]
    truth = read_image(sim / "truth" / "hidden" / "images" / hidden.name / "000000.png")
    mask = read_image(sim / "truth" / "hidden" / "masks" / hidden.name / "000000.png", grey=True) > 127
    r = tex.render(hidden)
    rgb = np.clip(to_camera_colors(r.rgb, hidden), 0, 255)
    q = compare_views(rgb, r.alpha, truth, mask)
    iou = ((r.alpha >= 0.5) & mask).sum() / max(((r.alpha >= 0.5) | mask).sum(), 1)
    shown = rgb * r.alpha[..., None]
    err = np.abs(shown - truth * mask[..., None]).mean(axis=2, keepdims=True).repeat(3, axis=2) * 4
    panel = np.hstack([truth * mask[..., None], shown, np.clip(err, 0, 255)]).astype(np.uint8)
    cv2.imwrite(str(args.out / "hidden.png"), cv2.cvtColor(panel, cv2.COLOR_RGB2BGR))
    print(f"hidden camera {hidden.name}: PSNR {q.psnr_box_db:.1f} dB and SSIM {q.ssim_box:.3f} in the "
          f"person's box, mask IoU {iou:.3f}; wrote {args.out / 'turntable.png'} and {args.out / 'hidden.png'}")
    return 0


if __name__ == "__main__":
    sys.exit(main())

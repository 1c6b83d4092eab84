"""Compose toolkit functions: render a sphere, compare it with a shifted one, distance fields.

Run:  python examples/compose_toolkit.py OUT_DIR [--size 256] [--cameras 4] [--subdivisions 4]

Builds an icosphere, renders its silhouette in a ring of cameras (ray cast and
rasterized), scores it against a shifted sphere with the silhouette-XOR energy of
Sect. 6, computes the inner and outer distance fields of Eq. 4 and looks them up at
the projected vertices, and saves PNGs of it all in OUT_DIR.
"""

from __future__ import annotations

import argparse
import math
import sys
from pathlib import Path

import cv2
import numpy as np

from toolkit.camera import look_at
from toolkit.mesh import icosphere, per_vertex_normals
from toolkit.render import SilhouetteRenderer, vertex_visibility
from toolkit.silhouette import distance_fields, sample_image, silhouette_iou, xor_energy


def _field_png(field: np.ndarray) -> np.ndarray:
    """A distance field [px] as an 8-bit grey image (brighter = farther)."""
    f = np.where(np.isfinite(field), field, 0.0)
    top = f.max() if f.max() > 0 else 1.0
    return np.round(255 * f / top).astype(np.uint8)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("out", type=Path, help="folder for the PNGs (created)")
    ap.add_argument("--size", type=int, default=256, help="image width and height [px]")
    ap.add_argument("--cameras", type=int, default=4, help="number of cameras on the ring")
    ap.add_argument("--subdivisions", type=int, default=4, help="icosphere subdivisions")
    ap.add_argument("--shift", type=float, default=0.08, help="shift of the 'image' sphere along x [m]")
    args = ap.parse_args(argv)
    if args.size < 8 or args.cameras < 1:
        ap.error("--size must be >= 8 and --cameras >= 1")
    args.out.mkdir(parents=True, exist_ok=True)

    # the model: a 0.5 m sphere at 1 m height; the "image": the same sphere shifted
    V, F = icosphere(args.subdivisions, 0.5, centre=(0.0, 0.0, 1.0))
    V_image = V + [args.shift, 0.0, 0.0]
    cams = [
        look_at(
            f"c{k}",
            [3.0 * math.cos(a), 3.0 * math.sin(a), 1.5],
            [0.0, 0.0, 1.0],
            size=(args.size, args.size),
            focal_px=1.2 * args.size,
            dist=(-0.1, 0.02, 0.0, 0.0, 0.0),
        )
        for k, a in enumerate(np.linspace(0.0, 2 * math.pi, args.cameras, endpoint=False))
    ]

    renderer = SilhouetteRenderer(cams)
    model = renderer.render(V, F)
    raster = renderer.rasterize(V, F)
    image = renderer.render(V_image, F)
    energy = xor_energy(model, image)
    vis = vertex_visibility(V, F, cams, normals=per_vertex_normals(V, F))

    print(f"{len(V)} vertices, {len(F)} triangles, {len(cams)} cameras of {args.size}x{args.size} px")
    print(f"silhouette XOR energy E_F = {energy.total} px; per camera {energy.per_camera.tolist()}")
    for k, cam in enumerate(cams):
        fields = distance_fields(image[k])
        uv = cam.project(V[vis[k]])
        e_in = sample_image(fields.inner, uv)
        e_out = sample_image(fields.outer, uv)
        print(
            f"  {cam.name}: IoU ray/raster {silhouette_iou(model[k], raster[k]):.4f}, "
            f"{int(vis[k].sum())} visible vertices, mean inner {e_in.mean():.2f} px, mean outer {e_out.mean():.2f} px"
        )
        xor_rgb = np.zeros((cam.height, cam.width, 3), np.uint8)
        xor_rgb[model[k] & image[k]] = (128, 128, 128)
        xor_rgb[model[k] & ~image[k]] = (255, 0, 0)
        xor_rgb[~model[k] & image[k]] = (0, 0, 255)
        for name, img in (
            ("silhouette", model[k].astype(np.uint8) * 255),
            ("xor", cv2.cvtColor(xor_rgb, cv2.COLOR_RGB2BGR)),
            ("inner", _field_png(fields.inner)),
            ("outer", _field_png(fields.outer)),
        ):
            path = args.out / f"{cam.name}_{name}.png"
            if not cv2.imwrite(str(path), img):
                print(f"error: cannot write {path}", file=sys.stderr)
                return 2
    print(f"wrote {4 * len(cams)} PNGs to {args.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())

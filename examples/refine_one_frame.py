"""Refine one frame (Sect. 7) with one options object: the pipeline's defaults and the paper's.

Run:  python examples/refine_one_frame.py [--size 128] [--subdivisions 4] [--option NAME=VALUE ...]

A textured 0.4 m sphere with a 2 cm bump is rendered by the studio renderer from a ring
of 8 cameras; the bare sphere is the "silhouette fit". The surface is refined twice
with :func:`toolkit.refine.refine_surface`: with :class:`toolkit.refine.RefineOptions`
as they are (the pipeline's defaults) and with the paper's Sect. 7 as written
(colour only, a tenth of the vertices as seeds). Prints the mean error on the bump
before and after each.
"""

from __future__ import annotations

import argparse
import math
import sys

import numpy as np

from toolkit.camera import look_at
from toolkit.mesh import icosphere, per_vertex_normals
from toolkit.refine import DisplacementWeights, RefineOptions, parse_refine_options, refine_surface
from toolkit.scene import StudioRenderer

CENTRE = np.array([0.0, 0.0, 1.0])
#: The paper's Sect. 7: colour classification only, no rim term, M = 0.1 N seeds, E_I per pixel.
PAPER = RefineOptions(t_rim_px=math.inf, accept_rim=False, seed_fraction=0.1, stencil_radius_m=0.0,
                      weights=DisplacementWeights(rim=0.0), t_lod=15.0)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--size", type=int, default=128, help="image width and height [px]")
    ap.add_argument("--subdivisions", type=int, default=4, help="icosphere subdivisions")
    ap.add_argument("--option", action="append", default=[], metavar="NAME=VALUE",
                    help="a field of RefineOptions for the default run, e.g. n_scan=31")
    args = ap.parse_args(argv)
    if args.size < 32:
        ap.error("--size must be >= 32")
    try:
        options = parse_refine_options(args.option)
    except (TypeError, ValueError) as exc:
        ap.error(str(exc))

    V0, F = icosphere(args.subdivisions, radius=0.4, centre=tuple(CENTRE))
    N0 = per_vertex_normals(V0, F)
    axis = np.array([1.0, 0.3, 0.2]) / np.linalg.norm([1.0, 0.3, 0.2])
    arc = 0.4 * np.arccos(np.clip((V0 - CENTRE) @ axis / 0.4, -1, 1))
    bump = 0.02 * np.exp(-(arc**2) / (2 * 0.06**2))
    cams = [look_at(f"c{i}", [2.2 * math.cos(a), 2.2 * math.sin(a), 1.0 + 0.7 * (-1) ** i], CENTRE,
                    size=(args.size, args.size), focal_px=1.5 * args.size)
            for i, a in enumerate(np.linspace(0, 2 * math.pi, 8, endpoint=False))]

    def albedo(p: np.ndarray, f: np.ndarray) -> np.ndarray:
        s = 0.5 + 0.45 * np.sin(40 * p[:, 0] + 3 * np.sin(25 * p[:, 2])) * np.cos(35 * p[:, 1] + 30 * p[:, 2])
        return np.stack([s, 0.3 + 0.4 * (1 - s), 0.5 + 0 * s], axis=1)

    views = StudioRenderer(cams).render(V0 + bump[:, None] * N0, F, albedo=albedo, attributes=V0)
    images = [np.clip(v.radiance + 0.5, 0, 255).astype(np.uint8) for v in views]
    masks = [v.mask for v in views]
    on_bump = bump > 0.005
    print(f"{len(V0)} vertices, 8 cameras at {args.size}x{args.size}; bump error before: "
          f"{1e3 * np.abs(bump[on_bump]).mean():.2f} mm")
    for name, opt in (("defaults", options), ("paper", PAPER)):
        res = refine_surface(V0, F, images, cams, masks, options=opt, rng=0)
        err = np.abs(bump - res.displacement)[on_bump].mean()
        print(f"{name}: {res.stats['n_seeds']} seeds, bump error after {1e3 * err:.2f} mm")
    return 0


if __name__ == "__main__":
    sys.exit(main())

"""Texture atlas for export: one frame's mesh laid out in UV space and baked from the cameras.

Usage::

    python examples/texture_atlas.py --out atlas [--size 256] [--atlas 512]

Simulates a small studio session (8 cameras), takes its true surface of frame 0 as the
"reconstruction" (in real use: ``studiocap render OUT --take TAKE --out DIR --atlas``
on a ``studiocap reconstruct`` output), lays the mesh out with xatlas, bakes every
texel's colour from the input images (:func:`studiocap.export.atlas.bake_atlas`) and
writes ``frame.obj`` + ``frame.mtl`` + ``frame.png`` and ``frame.glb``.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from ingest.take import Take
from studiocap.export.atlas import bake_atlas, layout_atlas, write_atlas_glb, write_atlas_obj
from studiocap.simulate.session import simulate_session
from toolkit.freeview import ViewTexturer
from toolkit.mesh import read_mesh

__all__ = ["main"]


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", required=True, type=Path)
    ap.add_argument("--size", type=int, default=256, help="camera image size [px]")
    ap.add_argument("--atlas", type=int, default=512, help="atlas resolution [texels]")
    args = ap.parse_args(argv)
    if args.size < 64 or not 64 <= args.atlas <= 8192:
        print("texture_atlas: --size must be >= 64 and --atlas between 64 and 8192", file=sys.stderr)
        return 2
    sim = args.out / "session"
    simulate_session(sim, actor="template", n_frames=1, size=(args.size, args.size), init_frames=1,
                     calibration_frames=0, hidden_cameras=0, overwrite=True)
    take = Take.open(sim / "take")
    mesh = read_mesh(sim / "truth" / "meshes" / "000000.ply")
    cams = list(take.rig)
    tex = ViewTexturer(mesh.V, mesh.F, cams, [take.image(c.name, 0) for c in cams],
                       masks=[take.mask(c.name, 0) for c in cams] if take.has_masks() else None)
    atlas = bake_atlas(layout_atlas(mesh.V, mesh.F, size=args.atlas), tex)
    obj = write_atlas_obj(atlas, args.out / "frame.obj")
    glb = write_atlas_glb(atlas, args.out / "frame.glb")
    h, w = atlas.image.shape[:2]
    print(f"atlas {w}x{h} texels, {len(atlas.V)} vertices ({len(mesh.V)} in the mesh), "
          f"{atlas.coverage.mean():.0%} of the texels seen by a camera; wrote {obj.name}, {glb.name}")
    return 0


if __name__ == "__main__":
    sys.exit(main())

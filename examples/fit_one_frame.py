"""Fit the body model's pose to one frame of silhouettes (Sect. 6), from a rough start.

Usage::

    python examples/fit_one_frame.py --out fit_pictures [--size 256] [--resolution 24] [--seed 0]

A synthetic frame: the template in a known pose (arm raised, knee bent, turned) seen by
the eight cameras of the default studio rig, its exact silhouettes as the image
silhouettes. The fit starts from a perturbed pose (joints off by 10-20 degrees, the
actor 5 cm away) and minimizes EF, the silhouette-XOR pixel count summed over the
cameras, coarse to fine, block by block down the skeleton
(:func:`toolkit.fit.pose.fit_pose`). Prints EF, IoU and joint error before and after,
and writes ``overlay_<cam>.png`` per camera (fitted silhouette over the image
silhouette, model-only pixels red, image-only blue) and ``fitted.ply``.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

from studiocap.overlays import silhouette_overlay, write_overlay
from studiocap.simulate.rig import studio_rig
from toolkit.body.model import BodyModel, BodyShape, write_posed_ply
from toolkit.body.skeleton import PARAM_NAMES
from toolkit.fit.energy import SilhouetteEnergy
from toolkit.fit.pose import fit_pose
from toolkit.render import rasterize_silhouette

__all__ = ["fit_one_frame", "main", "true_and_start_pose"]


def true_and_start_pose(model: BodyModel, shape: BodyShape, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    """A known pose, and a start displaced from it by a few degrees per joint and cm."""
    d = np.deg2rad
    true = model.rest_pose(shape)
    true[PARAM_NAMES.index("root_tx")] = 0.3
    true[PARAM_NAMES.index("root_ty")] = -0.2
    true[PARAM_NAMES.index("root_rz")] = d(35)
    for name, deg in (("shoulder_l_rx", 40), ("elbow_l_rx", 30), ("elbow_r_rx", 50), ("hip_r_rx", 25),
                      ("knee_r_rx", -40), ("spine_rx", -10)):
        true[PARAM_NAMES.index(name)] = d(deg)
    start = true.copy()
    start[:2] += rng.uniform(-0.05, 0.05, 2)
    start[5] += d(rng.uniform(-8, 8))
    for name in ("shoulder_l_rx", "shoulder_l_ry", "elbow_l_rx", "elbow_r_rx", "hip_r_rx", "knee_r_rx"):
        start[PARAM_NAMES.index(name)] += d(rng.uniform(-20, 20))
    return true, start


def fit_one_frame(*, size: int = 256, resolution: int = 24, seed: int = 0, out: Path | None = None) -> dict[str, float]:
    """Run the example; returns the figures it prints."""
    rng = np.random.default_rng(seed)
    cams = list(studio_rig(size=(size, size)))
    model = BodyModel(resolution=resolution)
    shape = BodyShape.identity(model)
    true, start = true_and_start_pose(model, shape, rng)
    target = model.evaluate(shape, true)
    masks = [rasterize_silhouette(target.V, target.F, c) for c in cams]
    energy = SilhouetteEnergy(masks, cams, levels=3, closed=True)  # the body model's segments are closed meshes
    before = model.evaluate(shape, start)
    fit = fit_pose(model, shape, start, energy, levels=list(range(energy.n_levels - 1, -1, -1)), rng=seed)
    after = model.evaluate(shape, fit.pose)
    figures = {
        "ef_before_px": float(energy.xor(before.V, before.F).total),
        "ef_after_px": float(energy.xor(after.V, after.F).total),
        "iou_before": float(energy.iou(before.V, before.F).mean()),
        "iou_after": float(energy.iou(after.V, after.F).mean()),
        "joint_error_before_m": float(np.linalg.norm(before.joints - target.joints, axis=1).mean()),
        "joint_error_after_m": float(np.linalg.norm(after.joints - target.joints, axis=1).mean()),
        "n_evals": float(fit.n_evals),
    }
    if out is not None:
        out.mkdir(parents=True, exist_ok=True)
        for c, m in zip(cams, masks):
            write_overlay(out / f"overlay_{c.name}.png", silhouette_overlay(None, rasterize_silhouette(after.V, after.F, c), m))
        write_posed_ply(out / "fitted.ply", after, model)
    return figures


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", type=Path, default=None, help="folder for the overlays and the fitted mesh")
    ap.add_argument("--size", type=int, default=256, help="image width = height [px]")
    ap.add_argument("--resolution", type=int, default=24, help="body model resolution")
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args(argv)
    f = fit_one_frame(size=args.size, resolution=args.resolution, seed=args.seed, out=args.out)
    print(f"EF (XOR pixels over 8 cameras): {f['ef_before_px']:.0f} -> {f['ef_after_px']:.0f}")
    print(f"mean silhouette IoU:            {f['iou_before']:.3f} -> {f['iou_after']:.3f}")
    print(f"mean joint error [mm]:          {1000 * f['joint_error_before_m']:.1f} -> {1000 * f['joint_error_after_m']:.1f}")
    print(f"energy evaluations:             {f['n_evals']:.0f}")
    if args.out is not None:
        print(f"wrote overlays and fitted.ply to {args.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())

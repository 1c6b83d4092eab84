"""Render the template body model in its rest pose and a few other poses from four views.

Usage::

    python examples/render_body_model.py --out body_pictures [--resolution 64] [--size 480]

Writes one PNG per pose (``rest.png``, ``walk.png``, ...) holding four views side by
side (front, right side, back, three-quarter), shaded from the ray-cast depth maps of
:func:`toolkit.render.render_depth`, plus ``rest.ply`` (the posed mesh with its segment
labels).
"""

from __future__ import annotations

import argparse
import os
import sys
from pathlib import Path

import cv2
import numpy as np

from toolkit.body import BodyModel, BodyShape, pose_from_dict, pose_to_dict, write_posed_ply
from toolkit.camera import Camera, look_at
from toolkit.render import render_depth

__all__ = ["example_poses", "four_views", "shade_depth", "render_views", "main"]


def example_poses(model: BodyModel, shape: BodyShape) -> dict[str, np.ndarray]:
    """A few named poses (35,) of ``model`` standing on the floor at the origin."""
    rest = model.rest_pose(shape)
    d = np.deg2rad
    variants = {
        "rest": {},
        "walk": {
            "hip_l_rx": d(25), "knee_l_rx": d(-20), "hip_r_rx": d(-15), "knee_r_rx": d(-35), "ankle_r_rx": d(-15),
            "shoulder_l_ry": d(-35), "shoulder_l_rx": d(-20), "shoulder_r_ry": d(35), "shoulder_r_rx": d(25),
            "elbow_l_rx": d(20), "elbow_r_rx": d(40), "root_rz": d(10),
        },
        "wave": {
            "shoulder_r_ry": d(-75), "elbow_r_rx": d(100), "shoulder_r_rz": d(-80), "shoulder_l_ry": d(-40),
            "neck_rz": d(25), "neck_ry": d(-10), "spine_ry": d(-8),
        },
        "crouch": {
            "hip_l_rx": d(80), "hip_r_rx": d(80), "knee_l_rx": d(-110), "knee_r_rx": d(-110),
            "ankle_l_rx": d(20), "ankle_r_rx": d(20), "spine_rx": d(-30), "chest_rx": d(-10),
            "shoulder_l_rx": d(60), "shoulder_r_rx": d(60), "elbow_l_rx": d(60), "elbow_r_rx": d(60),
            "root_tz": rest[2] - 0.38,
        },
    }  # fmt: skip
    return {name: pose_from_dict(v, default=rest) for name, v in variants.items()}


def four_views(*, size: int, target: tuple[float, float, float] = (0.0, 0.0, 0.95)) -> list[Camera]:
    """Four cameras 4.5 m from ``target``: front, right side, back, three-quarter (front left)."""
    focal = size * 1.9
    eyes = {"front": (0.0, 4.5, 1.2), "right": (4.5, 0.0, 1.2), "back": (0.0, -4.5, 1.2), "three_quarter": (-3.2, 3.2, 1.6)}
    return [look_at(n, e, target, size=(size, size), focal_px=focal) for n, e in eyes.items()]


def shade_depth(depth: np.ndarray, camera: Camera) -> np.ndarray:
    """Lambert shading (light at the camera) from a z-depth map, (h, w, 3) uint8.

    Surface normals come from the back-projected depth map's image gradients.
    """
    h, w = depth.shape
    hit = np.isfinite(depth)
    z = np.where(hit, depth, 0.0)
    uv = np.stack(np.meshgrid(np.arange(w, dtype=float), np.arange(h, dtype=float)), axis=-1).reshape(-1, 2)
    rays = camera.normalized_rays(uv).reshape(h, w, 3)
    X = rays * z[..., None]
    n = np.cross(np.gradient(X, axis=1), np.gradient(X, axis=0))
    n /= np.maximum(np.linalg.norm(n, axis=-1, keepdims=True), 1e-12)
    view = rays / np.linalg.norm(rays, axis=-1, keepdims=True)
    lambert = np.abs(np.sum(n * view, axis=-1))
    # Depth discontinuities give meaningless gradients: keep them dark like an outline.
    zz = np.where(hit, depth, np.nan)
    jump = np.nan_to_num(np.maximum(np.abs(np.gradient(zz, axis=0)), np.abs(np.gradient(zz, axis=1))), nan=1.0) > 0.05
    img = np.full((h, w, 3), 235, dtype=np.uint8)
    skin = np.array([225.0, 180.0, 150.0])
    shade = (0.15 + 0.85 * lambert)[..., None] * skin
    shade[jump] *= 0.35
    img[hit] = np.clip(shade[hit], 0, 255).astype(np.uint8)
    return img


def render_views(V: np.ndarray, F: np.ndarray, cameras: list[Camera]) -> np.ndarray:
    """The shaded views side by side, (size, 4 size, 3) uint8 RGB."""
    return np.concatenate([shade_depth(render_depth(V, F, c), c) for c in cameras], axis=1)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--out", required=True, type=Path, help="output folder for the PNGs")
    parser.add_argument("--resolution", type=int, default=64, help="template resolution (default 64)")
    parser.add_argument("--size", type=int, default=480, help="view size in pixels (default 480)")
    args = parser.parse_args(argv)
    try:
        model = BodyModel(args.resolution)
        if args.size < 16:
            raise ValueError(f"--size must be >= 16, got {args.size}")
    except (ValueError, TypeError) as exc:
        print(f"render_body_model: error: {exc}", file=sys.stderr)
        return 2
    os.makedirs(args.out, exist_ok=True)
    shape = BodyShape.identity(model)
    cameras = four_views(size=args.size)
    for name, pose in example_poses(model, shape).items():
        posed = model.evaluate(shape, pose)
        img = render_views(posed.V, posed.F, cameras)
        path = args.out / f"{name}.png"
        if not cv2.imwrite(str(path), cv2.cvtColor(img, cv2.COLOR_RGB2BGR)):
            print(f"render_body_model: error: {path}: could not write the image", file=sys.stderr)
            return 2
        if name == "rest":
            write_posed_ply(args.out / "rest.ply", posed, model)
        moved = {k: round(float(np.rad2deg(v)), 1) for k, v in pose_to_dict(pose).items() if v and not k.startswith("root_t")}
        print(f"{path}: {model.n_vertices} vertices, angles [deg] {moved}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

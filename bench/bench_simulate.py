"""Benchmark: rendering the simulated studio, 8 cameras (issue 4).

Run:  .venv/bin/python bench/bench_simulate.py [--size 1004] [--frames 6] [--resolution 32]
                                              [--session-size 384] [--session-frames 25]
                                              [--actor template|base-mesh]

1. The renderer alone at ``--size`` (default 1004 x 1004, the paper's cameras): the
   one-off set-up (rays and the backdrop cast per camera), then per frame: posing the
   actor with its dynamic detail, ray casting + shading all 8 views, and the camera
   model (noise, colour response, 8-bit); PNG encoding is timed apart. Prints the median
   over ``--frames`` frames of the default motion (walking frames).
2. A whole session as the demo runs it (``simulate_session`` at ``--session-size``,
   ``--session-frames`` frames, calibration footage excluded, ``--actor``): wall-clock
   time. With ``--actor base-mesh`` part 1 times the independent actor (its set-up, then
   per frame its skinning with detail and the 8 views).
"""

from __future__ import annotations

import argparse
import os
import statistics
import tempfile
import time

import cv2
import numpy as np

from studiocap.simulate.actor import actor_albedo, dynamic_detail, true_shape
from studiocap.simulate.actors import make_actor
from studiocap.simulate.motion import actor_motion
from studiocap.simulate.rig import color_responses, studio_rig
from studiocap.simulate.session import simulate_session
from toolkit.body.model import BodyModel, BodyShape
from toolkit.scene import StudioRenderer, sensor_image


def bench_renderer(size: int, frames: int, resolution: int) -> None:
    rig = studio_rig(size=(size, size))
    A = color_responses(len(rig))
    model = BodyModel(resolution)
    shape = true_shape(model, rng=0)
    motion = actor_motion(8 + 30 + frames, model.rest_pose(shape), rng=0)
    albedo = actor_albedo(model)
    t = time.perf_counter()
    r = StudioRenderer(rig)
    setup = time.perf_counter() - t
    gen = np.random.default_rng(0)
    pose_t, render_t, sensor_t, png_t, px = [], [], [], [], []
    for f in range(8 + 30, 8 + 30 + frames):
        t0 = time.perf_counter()
        p = motion.poses[f]
        d = dynamic_detail(model, p, time_s=f / 25)
        posed = model.evaluate(BodyShape(shape.bone_scales, shape.ffd, d), p)
        t1 = time.perf_counter()
        views = r.render(posed.V, posed.F, albedo=albedo, attributes=model.rest_vertices)
        t2 = time.perf_counter()
        imgs = [sensor_image(v.radiance, response=A[i], noise_sigma=2.0, rng=gen) for i, v in enumerate(views)]
        t3 = time.perf_counter()
        for im in imgs:
            cv2.imencode(".png", im, [cv2.IMWRITE_PNG_COMPRESSION, 1])
        t4 = time.perf_counter()
        pose_t.append(t1 - t0)
        render_t.append(t2 - t1)
        sensor_t.append(t3 - t2)
        png_t.append(t4 - t3)
        px.append(int(sum(v.mask.sum() for v in views)))
    med = statistics.median
    print(f"renderer, 8 cameras at {size}x{size}, body of {model.n_vertices} vertices / {len(model.faces)} faces:")
    print(f"  set-up (rays + backdrop cast, once): {setup:.2f} s")
    print(f"  per frame (median of {frames}): pose {1000 * med(pose_t):.0f} ms, ray cast + shade "
          f"{1000 * med(render_t):.0f} ms, camera model {1000 * med(sensor_t):.0f} ms, "
          f"PNG encode {1000 * med(png_t):.0f} ms")
    total = med(pose_t) + med(render_t) + med(sensor_t)
    print(f"  => {1000 * total:.0f} ms per frame for 8 views without encoding "
          f"({1000 * (total + med(png_t)):.0f} ms with), person pixels per frame: {med(px):.0f}")


def bench_base_mesh(size: int, frames: int) -> None:
    t = time.perf_counter()
    actor = make_actor("base-mesh", rng=0)
    setup_actor = time.perf_counter() - t
    rig = studio_rig(size=(size, size))
    renderer = StudioRenderer(rig)
    motion = actor_motion(8 + 30 + frames, actor.rest_pose(), leg_lengths_m=actor.leg_lengths_m, rng=0)
    pose_t, render_t = [], []
    for f in range(8 + 30, 8 + 30 + frames):
        t0 = time.perf_counter()
        fr = actor.frame(motion.poses[f], time_s=f / 25.0)
        t1 = time.perf_counter()
        renderer.render(fr.V, actor.F, albedo=actor.albedo, attributes=actor.rest_points)
        pose_t.append(t1 - t0)
        render_t.append(time.perf_counter() - t1)
    med = statistics.median
    print(f"base-mesh actor ({actor.n_vertices} vertices / {len(actor.F)} faces): set-up {setup_actor:.2f} s; "
          f"per frame (median of {frames}) skinning + detail {1000 * med(pose_t):.0f} ms, 8 views at {size}x{size} "
          f"{1000 * med(render_t):.0f} ms")


def bench_session(size: int, frames: int, resolution: int, actor: str = "template") -> None:
    with tempfile.TemporaryDirectory() as d:
        t = time.perf_counter()
        s = simulate_session(os.path.join(d, "s"), n_frames=frames, size=(size, size), calibration_frames=0,
                             resolution=resolution, actor=actor)
        wall = time.perf_counter() - t
    tim = ", ".join(f"{k} {v:.1f} s" for k, v in s.timings_s.items() if k != "calibration")
    print(f"session (take + truth, {actor} actor), 8 cameras at {size}x{size}, {frames} frames: {wall:.1f} s wall ({tim})")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--size", type=int, default=1004)
    ap.add_argument("--frames", type=int, default=6)
    ap.add_argument("--resolution", type=int, default=32)
    ap.add_argument("--session-size", type=int, default=384)
    ap.add_argument("--session-frames", type=int, default=25)
    ap.add_argument("--actor", choices=("template", "base-mesh"), default="template")
    a = ap.parse_args()
    print(f"machine: {os.cpu_count()} cores, load average {os.getloadavg()[0]:.1f}")
    if a.actor == "template":
        bench_renderer(a.size, a.frames, a.resolution)
    else:
        bench_base_mesh(a.size, a.frames)
    if a.session_frames:
        bench_session(a.session_size, a.session_frames, a.resolution, a.actor)


if __name__ == "__main__":
    main()

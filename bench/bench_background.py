"""Benchmark: background subtraction on the simulated studio (Sect. 4, issue 4).

Run:  .venv/bin/python bench/bench_background.py [--size 1004] [--frames 12] [--seed 0] [--motion both]

Simulates a session (``simulate_session``, default settings: 8 cameras, noise 2 levels,
per-camera colour responses, cast shadows) at ``--size``, then runs
``ingest.background.subtract_background`` at its default settings on every image and
prints, per camera, the worst and mean IoU against the exact silhouettes of
``truth/masks`` (goal: IoU >= 0.97 in every camera), and the time per image.
"""

from __future__ import annotations

import argparse
import os
import statistics
import tempfile
import time

import cv2
import numpy as np

from ingest.background import subtract_background
from ingest.take import Take
from studiocap.simulate.session import simulate_session


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--size", type=int, default=1004)
    ap.add_argument("--frames", type=int, default=12)
    ap.add_argument("--init-frames", type=int, default=2)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--motion", default="both")
    a = ap.parse_args()
    print(f"machine: {os.cpu_count()} cores, load average {os.getloadavg()[0]:.1f}")
    with tempfile.TemporaryDirectory() as d:
        t = time.perf_counter()
        s = simulate_session(os.path.join(d, "s"), n_frames=a.frames, size=(a.size, a.size), seed=a.seed,
                             motion=a.motion, init_frames=a.init_frames, calibration_frames=0)
        print(f"simulated 8 cameras at {a.size}x{a.size}, {a.frames} frames in {time.perf_counter() - t:.1f} s")
        take = Take.open(s.take)
        times, worst_all = [], 1.0
        for cam in take.cameras:
            plate = take.background(cam)
            ious = []
            for f in range(take.frames):
                img = take.image(cam, f)
                t0 = time.perf_counter()
                m = subtract_background(img, plate)
                times.append(time.perf_counter() - t0)
                truth = cv2.imread(os.path.join(s.truth, "masks", cam, f"{f:06d}.png"), cv2.IMREAD_GRAYSCALE) > 127
                ious.append((m & truth).sum() / max((m | truth).sum(), 1))
            worst = float(np.min(ious))
            worst_all = min(worst_all, worst)
            print(f"  {cam}: IoU worst {worst:.4f} (frame {int(np.argmin(ious))}), mean {np.mean(ious):.4f}, "
                  f"person {int(truth.sum())} px in the last frame")
        print(f"worst IoU over all cameras and frames: {worst_all:.4f} (goal >= 0.97: "
              f"{'met' if worst_all >= 0.97 else 'NOT met'})")
        print(f"subtract_background: {1000 * statistics.median(times):.0f} ms per {a.size}x{a.size} image (median)")


if __name__ == "__main__":
    main()

"""Benchmark: silhouettes of the simulated studio from lossless and compressed footage (Sect. 4, issues 4, 15).

Run:  .venv/bin/python bench/bench_background.py [--size 512] [--frames 12] [--codec png,mjpg,h264]
      [--session DIR] [--person auto] [--work DIR] [--option key=value ...]

Simulates a session (``simulate_session``, default settings: 8 cameras, noise 2 levels,
per-camera colour responses, cast shadows), or reuses ``--session DIR`` (written by
``studiocap simulate``), then per codec:

- ``png``: the take's images as they are (lossless);
- ``mjpg``: every camera's frames encoded to ``<cam>.avi`` (Motion-JPEG, OpenCV's
  writer at its default quality), the clean plate to ``background/<cam>.avi`` (8 frames
  of the plate with fresh sensor noise, as a camera would film the empty studio);
- ``h264``: the same as ``<cam>.mp4`` (H.264, libx264 through PyAV, CRF 23, yuv420p:
  what a consumer camera or ffmpeg's default writes).

Each is imported with ``ingest.importer.import_footage`` (its defaults, or the given
``--person`` and ``--option`` background options) and every mask is compared with the
exact silhouettes of ``truth/masks``: per camera the worst and mean IoU (goal: IoU >= 0.97
in every camera and frame) and the import time.
"""

from __future__ import annotations

import argparse
import os
import shutil
import tempfile
import time
from pathlib import Path

import cv2
import numpy as np

from ingest.importer import import_footage
from ingest.take import Take


def _noisy(plate: np.ndarray, rng: np.random.Generator, sigma: float) -> np.ndarray:
    return np.clip(np.rint(plate + rng.normal(0, sigma, plate.shape)), 0, 255).astype(np.uint8)


def write_mjpg(path: Path, images: list[np.ndarray], fps: float) -> None:
    h, w = images[0].shape[:2]
    vw = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*"MJPG"), fps, (w, h))
    for im in images:
        vw.write(cv2.cvtColor(im, cv2.COLOR_RGB2BGR))
    vw.release()


def write_h264(path: Path, images: list[np.ndarray], fps: float, crf: int = 23) -> None:
    import av

    h, w = images[0].shape[:2]
    with av.open(str(path), "w") as c:
        s = c.add_stream("libx264", rate=int(round(fps)))
        s.width, s.height, s.pix_fmt = w, h, "yuv420p"
        s.options = {"crf": str(crf), "preset": "medium"}
        for im in images:
            for pkt in s.encode(av.VideoFrame.from_ndarray(im, format="rgb24")):
                c.mux(pkt)
        for pkt in s.encode():
            c.mux(pkt)


def make_source(take: Take, out: Path, codec: str, *, plate_frames: int = 8, noise: float = 2.0) -> None:
    """The take's footage as ``codec`` files in ``out`` (a footage folder for the importer)."""
    (out / "background").mkdir(parents=True, exist_ok=True)
    rng = np.random.default_rng(0)
    for cam in take.cameras:
        imgs = [take.image(cam, f) for f in range(take.frames)]
        plate = take.background(cam)
        if codec == "png":
            (out / cam).mkdir(exist_ok=True)
            for f, im in enumerate(imgs):
                cv2.imwrite(str(out / cam / f"{f:06d}.png"), cv2.cvtColor(im, cv2.COLOR_RGB2BGR))
            cv2.imwrite(str(out / "background" / f"{cam}.png"), cv2.cvtColor(plate, cv2.COLOR_RGB2BGR))
            continue
        plates = [_noisy(plate.astype(float), rng, noise) for _ in range(plate_frames)]
        if codec == "mjpg":
            write_mjpg(out / f"{cam}.avi", imgs, take.fps)
            write_mjpg(out / "background" / f"{cam}.avi", plates, take.fps)
        elif codec == "h264":
            write_h264(out / f"{cam}.mp4", imgs, take.fps)
            write_h264(out / "background" / f"{cam}.mp4", plates, take.fps)
        else:
            raise ValueError(f"codec must be png, mjpg or h264, got {codec!r}")


def mask_iou(take_dir: Path, truth: Path) -> dict[str, list[float]]:
    t = Take.open(take_dir)
    out = {}
    for cam in t.cameras:
        vals = []
        for f in range(t.frames):
            m = t.mask(cam, f)
            tr = cv2.imread(str(truth / "masks" / cam / f"{f:06d}.png"), cv2.IMREAD_GRAYSCALE) > 127
            m = np.zeros_like(tr) if m is None else m
            vals.append(float((m & tr).sum() / max((m | tr).sum(), 1)))
        out[cam] = vals
    return out


def _value(text: str):
    for kind in (int, float):
        try:
            return kind(text)
        except ValueError:
            pass
    return text


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--session", type=Path, default=None, help="reuse a simulated session (studiocap simulate)")
    ap.add_argument("--size", type=int, default=512)
    ap.add_argument("--frames", type=int, default=12)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--codec", default="png,mjpg,h264")
    ap.add_argument("--person", default="auto")
    ap.add_argument("--option", action="append", default=[], metavar="KEY=VALUE",
                    help="a background option of subtract_background (repeatable)")
    ap.add_argument("--work", type=Path, default=None, help="keep the footage and takes here")
    a = ap.parse_args()
    print(f"machine: {os.cpu_count()} cores, load average {os.getloadavg()[0]:.1f}")
    opts = dict((k, _value(v)) for k, v in (o.split("=", 1) for o in a.option))
    tmp = tempfile.mkdtemp() if a.work is None else str(a.work)
    try:
        session = a.session
        if session is None:
            from studiocap.simulate.session import simulate_session

            t0 = time.perf_counter()
            session = Path(tmp) / "session"
            simulate_session(session, n_frames=a.frames, size=(a.size, a.size), seed=a.seed, init_frames=2,
                             calibration_frames=0, overwrite=True)
            print(f"simulated 8 cameras at {a.size}x{a.size}, {a.frames} frames in {time.perf_counter() - t0:.1f} s")
        take = Take.open(session / "take")
        for codec in a.codec.split(","):
            src = Path(tmp) / f"footage_{codec}"
            if not src.exists():
                make_source(take, src, codec)
            out = Path(tmp) / f"take_{codec}"
            t0 = time.perf_counter()
            import_footage(src, take.rig, out, overwrite=True, person=a.person, background_options=opts)
            dt = time.perf_counter() - t0
            ious = mask_iou(out, session / "truth")
            worst = min(min(v) for v in ious.values())
            print(f"{codec}: import {dt:.1f} s ({take.frames} frames x {len(take.cameras)} cameras), "
                  f"worst IoU {worst:.4f} ({'met' if worst >= 0.97 else 'NOT met'}, goal >= 0.97), "
                  f"mean {np.mean([np.mean(v) for v in ious.values()]):.4f}")
            print("   " + "  ".join(f"{c} {min(v):.3f}/{np.mean(v):.3f}" for c, v in ious.items()))
    finally:
        if a.work is None:
            shutil.rmtree(tmp, ignore_errors=True)


if __name__ == "__main__":
    main()

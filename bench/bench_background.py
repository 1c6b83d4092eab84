"""Benchmark: silhouettes of the simulated studio from lossless and compressed footage (Sect. 4, issues 4, 15).

Run:  .venv/bin/python bench/bench_background.py [--size 512] [--frames 12] [--codec png,mjpg,h264]
      [--session DIR] [--person auto] [--work DIR] [--option key=value ...]

Simulates a session (``simulate_session``, default settings: 8 cameras, noise 2 levels,
per-camera colour responses, cast shadows; ``--actor``, default the independent base-mesh
actor), or reuses ``--session DIR`` (written by ``studiocap simulate``), then per codec:

- ``png``: the take's images as they are (lossless);
- ``mjpg``: every camera's frames encoded to ``<cam>.avi`` (Motion-JPEG, OpenCV's
  writer at its default quality), the clean plate to ``background/<cam>.avi`` (8 frames
  of the plate with fresh sensor noise, as a camera would film the empty studio);
- ``h264``: the same as ``<cam>.mp4`` (H.264, libx264 through PyAV, CRF 23, yuv420p:
  what a consumer camera or ffmpeg's default writes; ``--crf 18`` for a better one).

Each is imported with ``ingest.importer.import_footage`` (its defaults, or the given
``--person`` and ``--option`` background options) and every mask is compared with the
exact silhouettes of ``truth/masks``: per camera the worst and mean IoU (goal: IoU >= 0.97
in every camera and frame) and the import time, and where the wrong pixels lie
(:func:`error_budget`: next to the true outline, false positives, false negatives that
look like shadow). Video footage gets
``ingest.background.LOSSY_OPTIONS``; ``--option edge_radius_px=0`` measures them without the
edge refinement (docs/EXPERIMENTS.md, issue 15, session 4).

``--pose2sim DIR`` (``../shared/data/pose2sim-demo``) runs the real footage instead: 4
cameras, no clean plate. The Qualisys rig is read with ``calib.formats`` (its
``fov_video`` window is 1088 px wide, the videos of cam01 and cam02 are 1080: their size
is set to the videos', the principal point unchanged), frames ``--range`` are imported
with ``--background segment`` (or ``take``) and, without ground-truth masks, the masks
are judged by their agreement across cameras through the rig: for each camera, a visual
hull is carved from the other three cameras' masks (2 cm voxels) and projected into it;
printed are the fraction of the camera's mask the projection covers (1 = every person
pixel is consistent with the other views) and the IoU of the two (below 1 even for
perfect masks: three views carve a loose hull). A picture of frame ``B/2`` (each camera's
image with its mask, and the mask) is written to ``--picture``.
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
    from studiocap.freeview import write_video

    write_video(images, path, fps=fps, crf=crf)


def make_source(take: Take, out: Path, codec: str, *, plate_frames: int = 8, noise: float = 2.0, crf: int = 23) -> None:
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
            write_h264(out / f"{cam}.mp4", imgs, take.fps, crf)
            write_h264(out / "background" / f"{cam}.mp4", plates, take.fps, crf)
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


def error_budget(take_dir: Path, truth: Path) -> dict[str, float]:
    """Where the wrong pixels of a take's masks lie, over all cameras and frames.

    ``outline``: the share of the wrong pixels (false positives and negatives) within
    1 px of the true outline (8-neighbours of the other side); ``fp``: the share that are
    false positives; ``fn_shadow``: the share of the false negatives that the colour test
    (``classify_pixels`` at its defaults, against the take's plate) calls shadow.
    """
    from ingest.background import PixelClass, classify_pixels

    t = Take.open(take_dir)
    k = np.ones((3, 3), np.uint8)
    wrong = near = fp = fn = fn_shadow = 0
    for cam in t.cameras:
        plate = t.background(cam)
        for f in range(t.frames):
            m = t.mask(cam, f)
            tr = cv2.imread(str(truth / "masks" / cam / f"{f:06d}.png"), cv2.IMREAD_GRAYSCALE) > 127
            m = np.zeros_like(tr) if m is None else m
            edge = (cv2.dilate(tr.astype(np.uint8), k) > 0) & (cv2.erode(tr.astype(np.uint8), k) == 0)
            bad_fp, bad_fn = m & ~tr, tr & ~m
            wrong += int(bad_fp.sum() + bad_fn.sum())
            near += int(((bad_fp | bad_fn) & edge).sum())
            fp += int(bad_fp.sum())
            fn += int(bad_fn.sum())
            if plate is not None and bad_fn.any():
                fn_shadow += int((classify_pixels(t.image(cam, f), plate)[bad_fn] == PixelClass.SHADOW).sum())
    return {"outline": near / max(wrong, 1), "fp": fp / max(wrong, 1), "fn_shadow": fn_shadow / max(fn, 1)}


def pose2sim_rig(data: Path):
    """The demo's Qualisys rig with each camera's size set to its video's."""
    from dataclasses import replace

    from calib.formats import read_rig_any
    from toolkit.camera import Rig
    from toolkit.fileio import VideoReader

    rig = read_rig_any(data / "calibration" / "Calib.qca.txt", "qualisys")
    cams = [replace(c, size=tuple(VideoReader(data / "videos" / f"{c.name}.mp4", reader="opencv").size)) for c in rig]
    return Rig(tuple(cams), metadata=dict(rig.metadata))


def agreement(take_dir: Path, *, every: int = 3) -> dict[str, tuple[float, float]]:
    """Per camera, median (coverage, IoU) of its mask against the hull of the other cameras' masks."""
    from ingest.mask_cleanup import _meeting_point
    from toolkit.fit.placement import visual_hull

    t = Take.open(take_dir)
    cams = [t.rig[c] for c in t.cameras]
    cov: dict[str, list[float]] = {c: [] for c in t.cameras}
    iou: dict[str, list[float]] = {c: [] for c in t.cameras}
    for f in range(0, t.frames, every):
        ms = [t.mask(c, f) for c in t.cameras]
        if any(m is None or not m.any() for m in ms):
            continue
        X0 = _meeting_point(cams, [np.array(np.nonzero(m)[::-1]).mean(axis=1) for m in ms])
        if X0 is None:
            continue
        for k, c in enumerate(t.cameras):
            others = [i for i in range(len(cams)) if i != k]
            hull = visual_hull([ms[i] for i in others], [cams[i] for i in others], volume=(X0 - 1.3, X0 + 1.3),
                               voxel_size=0.02, min_views=len(others))
            cam = cams[k]
            uv = np.rint(cam.project(hull.points)).astype(int)
            ok = (uv[:, 0] >= 0) & (uv[:, 0] < cam.width) & (uv[:, 1] >= 0) & (uv[:, 1] < cam.height)
            proj = np.zeros((cam.height, cam.width), np.uint8)
            proj[uv[ok, 1], uv[ok, 0]] = 1
            r = max(1, int(np.ceil(0.02 * cam.K[0, 0] / float(cam.depth(X0[None])[0]))))
            proj = cv2.dilate(proj, cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (2 * r + 1, 2 * r + 1))).astype(bool)
            m = ms[k]
            cov[c].append(float((m & proj).sum() / max(m.sum(), 1)))
            iou[c].append(float((m & proj).sum() / max((m | proj).sum(), 1)))
    return {c: (float(np.median(cov[c])), float(np.median(iou[c]))) for c in t.cameras if cov[c]}


def picture(take_dir: Path, frame: int, out: Path, height: int = 480) -> None:
    """Each camera's image with its mask tinted and outlined, and the mask, side by side."""
    t = Take.open(take_dir)
    tiles = []
    for c in t.cameras:
        img, m = t.image(c, frame), t.mask(c, frame)
        ov = img.copy()
        ov[m] = (0.45 * ov[m] + 0.55 * np.array([255, 0, 255])).astype(np.uint8)
        cnt, _ = cv2.findContours(m.astype(np.uint8), cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_NONE)
        cv2.drawContours(ov, cnt, -1, (255, 255, 0), 3)
        size = (round(img.shape[1] * height / img.shape[0]), height)
        tiles += [cv2.resize(ov, size, interpolation=cv2.INTER_AREA),
                  cv2.resize(np.dstack([m * 255] * 3).astype(np.uint8), size, interpolation=cv2.INTER_AREA)]
    cv2.imwrite(str(out), cv2.cvtColor(np.hstack(tiles), cv2.COLOR_RGB2BGR))


def bench_pose2sim(data: Path, work: Path, *, frames: str, background: str, picture_path: Path | None) -> None:
    from toolkit.rig_file import write_rig

    if not data.is_dir():
        print(f"pose2sim: {data} absent, skipped")
        return
    work.mkdir(parents=True, exist_ok=True)
    write_rig(pose2sim_rig(data), work / "rig.toml")
    t0 = time.perf_counter()
    s = import_footage(data / "videos", work / "rig.toml", work / f"take_{background}", frames=frames,
                       background=background, overwrite=True)
    dt = time.perf_counter() - t0
    print(f"pose2sim-demo frames {frames}, --background {background}: {s.frames} frames x 4 cameras in {dt:.0f} s, "
          f"{s.masks} masks, {len(s.warnings)} warning(s)")
    for w in s.warnings:
        print(f"   warning: {w}")
    for c, (cv, io) in agreement(work / f"take_{background}").items():
        print(f"   {c}: mask covered by the other cameras' hull {cv:.3f}, IoU with its projection {io:.3f} (median)")
    if picture_path is not None:
        picture(work / f"take_{background}", s.frames // 2, picture_path)
        print(f"   picture of frame {s.frames // 2}: {picture_path}")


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
    ap.add_argument("--actor", default="base-mesh", choices=("base-mesh", "template"),
                    help="who the simulated session films (default base-mesh, as studiocap simulate)")
    ap.add_argument("--person", default="auto")
    ap.add_argument("--crf", type=int, default=23, help="H.264 constant rate factor (lower: better; default 23)")
    ap.add_argument("--option", action="append", default=[], metavar="KEY=VALUE",
                    help="a background option of subtract_background (repeatable)")
    ap.add_argument("--work", type=Path, default=None, help="keep the footage and takes here")
    ap.add_argument("--no-fusion", action="store_true", help="each frame's mask on its own (import_footage(fuse_masks=False))")
    ap.add_argument("--pose2sim", type=Path, default=None, metavar="DIR", help="the Pose2Sim demo instead")
    ap.add_argument("--range", default="0:30", help="frames of the Pose2Sim demo to import (default 0:30)")
    ap.add_argument("--background", default="segment", choices=("segment", "take"),
                    help="silhouettes of the Pose2Sim demo (default segment)")
    ap.add_argument("--picture", type=Path, default=None, help="PNG of the Pose2Sim masks")
    a = ap.parse_args()
    print(f"machine: {os.cpu_count()} cores, load average {os.getloadavg()[0]:.1f}")
    if a.pose2sim is not None:
        bench_pose2sim(a.pose2sim, a.work or Path(tempfile.mkdtemp()), frames=a.range, background=a.background,
                       picture_path=a.picture)
        return
    opts = dict((k, _value(v)) for k, v in (o.split("=", 1) for o in a.option))
    tmp = tempfile.mkdtemp() if a.work is None else str(a.work)
    try:
        session = a.session
        if session is None:
            from studiocap.simulate.session import simulate_session

            t0 = time.perf_counter()
            session = Path(tmp) / "session"
            simulate_session(session, actor=a.actor, n_frames=a.frames, size=(a.size, a.size), seed=a.seed, init_frames=2,
                             calibration_frames=0, overwrite=True)
            print(f"simulated 8 cameras at {a.size}x{a.size}, {a.frames} frames in {time.perf_counter() - t0:.1f} s")
        take = Take.open(session / "take")
        for codec in a.codec.split(","):
            tag = f"{codec}_crf{a.crf}" if codec == "h264" and a.crf != 23 else codec
            src = Path(tmp) / f"footage_{tag}"
            if not src.exists():
                make_source(take, src, codec, crf=a.crf)
            out = Path(tmp) / f"take_{tag}"
            t0 = time.perf_counter()
            import_footage(src, take.rig, out, overwrite=True, person=a.person, background_options=opts,
                           fuse_masks=not a.no_fusion)
            dt = time.perf_counter() - t0
            ious = mask_iou(out, session / "truth")
            worst = min(min(v) for v in ious.values())
            print(f"{tag}: import {dt:.1f} s ({take.frames} frames x {len(take.cameras)} cameras), "
                  f"worst IoU {worst:.4f} ({'met' if worst >= 0.97 else 'NOT met'}, goal >= 0.97), "
                  f"mean {np.mean([np.mean(v) for v in ious.values()]):.4f}")
            print("   " + "  ".join(f"{c} {min(v):.3f}/{np.mean(v):.3f}" for c, v in ious.items()))
            b = error_budget(out, session / "truth")
            print(f"   wrong pixels: {100 * b['outline']:.0f}% within 1 px of the true outline, "
                  f"{100 * b['fp']:.0f}% false positives; {100 * b['fn_shadow']:.0f}% of the false negatives "
                  "look like shadow to the colour test")
    finally:
        if a.work is None:
            shutil.rmtree(tmp, ignore_errors=True)


if __name__ == "__main__":
    main()

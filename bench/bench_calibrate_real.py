"""Benchmark of ``studiocap calibrate`` on real footage (issue 15 figures).

Two data sets from ``../shared/data`` (each skipped when absent):

- ``caliscope-4cam-charuco``: 4 unsynchronized webcams, an inverted ChArUco board,
  ``timestamps.csv``. Calibrated as ``studiocap calibrate`` does (intrinsics from this
  footage alone), then compared with caliscope's ``camera_array.toml``: the median and
  maximum over camera pairs of the angle between our relative rotation ``R_j R_i^T`` and
  caliscope's; the RMS reprojection of board corners triangulated (linear, undistorted)
  from every camera that saw them; the wall time (the figure: <= 10 s on 2 cores).
- ``pose2sim-demo``: intrinsics only from its checkerboard photos (``--intrinsics-only``
  route: :func:`calib.pipeline.calibrate_intrinsics_images`), focal lengths against the
  Qualisys reference (``Calib.qca.txt``: stored focal / 64) and against plain
  ``cv2.calibrateCamera`` on the same detections.

Run: ``.venv/bin/python bench/bench_calibrate_real.py [--data ../shared/data] [--only caliscope|pose2sim]``.
"""

from __future__ import annotations

import argparse
import os
import sys
import tempfile
import time
import tomllib
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]


def rot_angle_deg(R: np.ndarray) -> float:
    return float(np.degrees(np.arccos(np.clip((np.trace(R) - 1) / 2, -1, 1))))


def read_caliscope_rotations(path: Path) -> dict[str, tuple[np.ndarray, np.ndarray]]:
    """``cam_<id>`` -> (K, R world->camera) from caliscope's camera_array.toml."""
    doc = tomllib.loads(path.read_text())
    out = {}
    for sec in doc["cameras"].values():
        out[f"cam_{sec['cam_id']}"] = (np.array(sec["matrix"], float), np.array(sec["rotation"], float))
    return out


def triangulated_rms(rig, obs) -> tuple[float, int]:  # noqa: ANN001
    """RMS reprojection [px] of corners triangulated from all cameras that saw them."""
    from collections import defaultdict

    seen: dict[tuple[int, int], list[tuple[int, np.ndarray]]] = defaultdict(list)
    keys = np.round(obs.points * 1e5).astype(np.int64)  # the corner, by its board position
    for c, f, k, uv in zip(obs.camera, obs.frame, keys, obs.uv):
        seen[(int(f), int(k[0]), int(k[1]))].append((int(c), uv))
    cams = list(rig)
    sq, n = [], 0
    for obs_list in seen.values():
        if len(obs_list) < 2:
            continue
        A = []
        for c, uv in obs_list:
            x = cams[c].normalized_rays(uv[None])[0]
            P = np.hstack([cams[c].R, cams[c].t[:, None]])
            A.append(x[0] * P[2] - P[0])
            A.append(x[1] * P[2] - P[1])
        _, _, Vt = np.linalg.svd(np.array(A))
        X = Vt[-1, :3] / Vt[-1, 3]
        for c, uv in obs_list:
            sq.append(float(np.sum((cams[c].project(X[None])[0] - uv) ** 2)))
        n += 1
    return float(np.sqrt(np.mean(sq))) if sq else float("nan"), n


def bench_caliscope(data: Path) -> None:
    from calib.boards import read_board
    from calib.pipeline import calibrate_images

    src = data / "caliscope-4cam-charuco"
    if not src.is_dir():
        print(f"caliscope: {src} absent, skipped")
        return
    board = read_board(src / "charuco.toml")  # caliscope's own board file
    ref = read_caliscope_rotations(src / "camera_array.toml")
    lines: list[str] = []
    t, cpu = time.perf_counter(), time.process_time()
    res = calibrate_images(src, board, color=False, progress=lines.append)
    wall, cpu = time.perf_counter() - t, time.process_time() - cpu
    print("\n".join("  | " + ln for ln in lines))
    rig = res.rig
    names = [n for n in rig.names if n in ref]
    errs = []
    for a in range(len(names)):
        for b in range(a + 1, len(names)):
            Ri, Rj = rig[names[a]].R, rig[names[b]].R
            Qi, Qj = ref[names[a]][1], ref[names[b]][1]
            errs.append(rot_angle_deg((Rj @ Ri.T).T @ (Qj @ Qi.T)))
    rms, n_pts = triangulated_rms(rig, res.calibration.observations)
    print(f"caliscope-4cam-charuco: wall {wall:.1f} s (detect {res.timings_s['detect']:.1f} s, solve {res.timings_s['solve']:.1f} s), "
          f"CPU {cpu:.1f} s (all threads), load average {os.getloadavg()[0]:.1f}")
    print(f"  pairwise relative rotation vs caliscope: median {np.median(errs):.2f} deg, max {np.max(errs):.2f} deg "
          f"({len(errs)} pairs: {np.round(errs, 2).tolist()})")
    print(f"  triangulated-corner reprojection RMS {rms:.3f} px over {n_pts} corners; bundle RMS {rig.error_px:.3f} px")
    for nm in names:
        K, Kr = rig[nm].K, ref[nm][0]
        print(f"  {nm}: fx {K[0, 0]:.1f} (caliscope {Kr[0, 0]:.1f}, {100 * (K[0, 0] / Kr[0, 0] - 1):+.1f} %), "
              f"centre ({K[0, 2]:.1f}, {K[1, 2]:.1f}) vs ({Kr[0, 2]:.1f}, {Kr[1, 2]:.1f}): "
              f"{np.hypot(K[0, 2] - Kr[0, 2], K[1, 2] - Kr[1, 2]):.1f} px")


def read_qca_focals(path: Path) -> dict[str, tuple[float, float, float, float]]:
    """Per camera (in file order, named cam01..) fx, fy, cx, cy [px] of a Qualisys .qca.txt."""
    import xml.etree.ElementTree as ET

    root = ET.parse(path).getroot()
    out = {}
    for i, cam in enumerate(root.iter("camera")):
        intr = cam.find("intrinsic")
        win = cam.find("fov_video")
        left = float(win.get("left")) if win is not None else 0.0
        top = float(win.get("top")) if win is not None else 0.0
        fx = float(intr.get("focalLengthU")) / 64
        fy = float(intr.get("focalLengthV")) / 64
        cx = float(intr.get("centerPointU")) / 64 - left
        cy = float(intr.get("centerPointV")) / 64 - top
        out[f"cam{i + 1:02d}"] = (fx, fy, cx, cy)
    return out


def bench_pose2sim(data: Path) -> None:
    import cv2

    from calib.boards import Board
    from calib.pipeline import calibrate_intrinsics_images

    src = data / "pose2sim-demo"
    if not src.is_dir():
        print(f"pose2sim: {src} absent, skipped")
        return
    board = Board(type="chessboard", squares_x=5, squares_y=8, square_length_m=0.06)
    ref = read_qca_focals(src / "calibration" / "Calib.qca.txt")
    lines: list[str] = []
    with tempfile.TemporaryDirectory() as tmp:
        img_root = Path(tmp)
        for d in sorted((src / "calibration" / "intrinsics").iterdir()):
            os.symlink(d, img_root / d.name.split("_")[1])
        t = time.perf_counter()
        res = calibrate_intrinsics_images(img_root, board, progress=lines.append)
        wall = time.perf_counter() - t
    print("\n".join("  | " + ln for ln in lines))
    print(f"pose2sim-demo intrinsics: wall {wall:.1f} s")
    for cam in res.rig:
        fx, fy, cx, cy = ref[cam.name]
        det = next(d for d in res.detections if d.name == cam.name)
        views = [v for v in det.frames if v is not None]
        obj = [board.corner_points()[v.ids].astype(np.float32) for v in views]
        img = [v.corners.astype(np.float32).reshape(-1, 1, 2) for v in views]
        _, Kp, _, _, _ = cv2.calibrateCamera(obj, img, cam.size, None, None)
        print(f"  {cam.name}: {len(views)} views, fx {cam.K[0, 0]:.1f} fy {cam.K[1, 1]:.1f} vs Qualisys {fx:.1f} {fy:.1f}: "
              f"{100 * abs(cam.K[0, 0] / fx - 1):.2f} % / {100 * abs(cam.K[1, 1] / fy - 1):.2f} %; plain calibrateCamera "
              f"{100 * abs(Kp[0, 0] / fx - 1):.2f} % / {100 * abs(Kp[1, 1] / fy - 1):.2f} %; centre ({cam.K[0, 2]:.0f}, {cam.K[1, 2]:.0f}) "
              f"vs ({cx:.0f}, {cy:.0f})")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--data", default=str(REPO.parent / "shared" / "data"))
    ap.add_argument("--only", choices=("caliscope", "pose2sim"))
    args = ap.parse_args()
    sys.path.insert(0, str(REPO))
    print(f"machine: {os.cpu_count()} cores, load average {os.getloadavg()[0]:.1f} at start")
    if args.only in (None, "caliscope"):
        bench_caliscope(Path(args.data))
    if args.only in (None, "pose2sim"):
        bench_pose2sim(Path(args.data))


if __name__ == "__main__":
    main()

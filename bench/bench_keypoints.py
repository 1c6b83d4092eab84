"""Benchmark of the keypoint branch (issue 14): MediaPipe cost, triangulation, pose from keypoints.

Three parts (``--part``, default all):

- ``timing``: MediaPipe Pose per image and camera at 1004 x 1004 (``--session-1004``
  from ``studiocap simulate --size 1004x1004``, or the 512 px session upscaled),
  per-image detection (``static``) and tracking (``tracking``, one camera's frames in
  order); median over ``--runs`` runs of the mean wall and CPU time per image, with
  the machine's load average (wall time means little on a busy machine). Target:
  <= 0.2 s per frame and camera on 2 cores.
- ``sim``: a simulated session (``--session DIR`` or one made at 512 px, 8 frames):
  MediaPipe in every camera and frame, triangulation through the take's rig, the 13
  joints from the landmarks (:func:`toolkit.fit.landmarks.joints_from_landmarks`)
  against ``truth/poses.json``; then the pose from keypoints (bone scales from the
  lengths, :func:`~toolkit.fit.keypoint_start.pose_from_keypoints`) against the truth.
  Also the hip correction that would fit the truth best (inset, drop), for the record.
- ``real``: the Pose2Sim demo (``../shared/data/pose2sim-demo``): its Qualisys
  calibration imported by :func:`calib.formats.read_rig_any`, MediaPipe on the videos,
  triangulation; the RMS reprojection error per camera over the 13 joints' landmarks.
  Target: <= 10 px in every camera. ``--frame-offsets cam03=3`` shifts a camera's
  frames as ``studiocap ingest --frame-offsets`` does. Block ``joints13``: the 13 joints
  as ``studiocap keypoints`` triangulates them
  (:func:`studiocap.take_keypoints.triangulate_take_keypoints`), per camera the RMS over
  the inliers, over every detection (the rejected ones included) and the share rejected;
  the mean residual of the inliers (a constant image offset) and the RMS about it; each
  camera held out (scored against the joints triangulated from the other cameras alone,
  which it cannot pull); per joint the worst camera's figures; and the inlier RMS
  against the RANSAC threshold (``--thresholds``), which shows how much of the inlier
  figure the threshold sets. ``--variant two-pass|flip``: the detector inputs of session 8
  (EXPERIMENTS), kept to reproduce its table; neither is MediaPipePose's behaviour.

- ``fit``: the figures of a reconstruction with keypoints against a simulated session's
  truth (``--out OUT --session DIR``; OUT from ``studiocap reconstruct``): mean joint
  error over the 13 joints, the facing error per frame (angle between the fitted and the
  true hip lines in the floor plane; target <= 30 deg in every frame), the drift (mean
  joint error of the last 5 frames over that of the first 5 after the init frames;
  target <= 1.2) and the input-view IoU (``report.json``; target >= 0.96). Also, per
  joint, where the fitted joints and the triangulated keypoints (``keypoints3d.json``)
  lie from the true joints in the true body frame (medians over frames [mm], right /
  forward / up of the actor, from the true hip line and trunk), and the virtual-marker
  offsets of the fit when it estimated them (``report.json``
  ``keypoint_marker_offsets_mm``, ``reconstruct --keypoint-markers``).

Run: ``.venv/bin/python bench/bench_keypoints.py [--part timing|sim|real|fit] [--session DIR] [--out OUT]``.
Times are wall-clock on whatever machine runs it; say which when quoting them.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from ingest.keypoints import MEDIAPIPE_NAMES, MediaPipePose
from ingest.take import Take
from toolkit.body.skeleton import JOINT_NAMES, Skeleton
from toolkit.fit.keypoint_start import bone_scales_from_keypoints, pose_from_keypoints
from toolkit.fit.landmarks import KEYPOINT_JOINTS, joints_from_landmarks, mirror_pairs
from studiocap.take_keypoints import triangulate_take_keypoints
from toolkit.fit.triangulate import (
    estimate_frame_offsets,
    estimate_image_offsets,
    reprojection_rms,
    triangulate_keypoints,
)

DEMO = ROOT.parent / "shared" / "data" / "pose2sim-demo"
# The landmarks behind the 13 joints (for the reprojection figure of the real footage).
_BODY_LANDMARKS = [MEDIAPIPE_NAMES.index(n) for n in (
    "left_ear", "right_ear", "left_shoulder", "right_shoulder", "left_elbow", "right_elbow", "left_wrist",
    "right_wrist", "left_hip", "right_hip", "left_knee", "right_knee", "left_ankle", "right_ankle")]


def _simulate(out: Path, size: int, frames: int) -> Path:
    cmd = [sys.executable, "-m", "studiocap", "simulate", "--actor", "template", "--out", str(out), "--frames", str(frames), "--size", f"{size}x{size}"]
    subprocess.run(cmd, check=True, stdout=subprocess.DEVNULL)
    return out


def part_timing(args: argparse.Namespace, tmp: Path) -> dict:
    import cv2

    if args.session_1004:
        take = Take.open(Path(args.session_1004) / "take")
        images = [take.image(c, f) for c in take.cameras[:4] for f in range(min(take.frames, 4))]
        source = "simulated at 1004 px"
    else:
        # The 512 px session's images upscaled to 1004 px (simulating at 1004 px takes
        # minutes; the detector's cost depends on the image size, not on its sharpness).
        session = Path(args.session) if args.session else _simulate(tmp / "sim512", 512, 8)
        take = Take.open(session / "take")
        images = [cv2.resize(take.image(c, f), (1004, 1004), interpolation=cv2.INTER_CUBIC)
                  for c in take.cameras[:4] for f in range(min(take.frames, 4))]
        source = "simulated at 512 px, upscaled to 1004 px"
    per_cam = len(images) // 4
    out = {"image_px": list(images[0].shape[:2]), "images": len(images), "source": source,
           "max_side_px": args.max_side, "load_average_1min": round(os.getloadavg()[0], 1)}
    for mode in ("static", "tracking"):
        wall, cpu = [], []
        for _ in range(args.runs):
            with MediaPipePose(tracking=mode == "tracking", max_side_px=args.max_side) as det:
                det.detect(images[0])  # graph warm-up outside the clock
                t0, c0 = time.perf_counter(), time.process_time()
                for i, img in enumerate(images):
                    if mode == "tracking" and i % per_cam == 0:
                        det.reset()
                    det.detect(img)
                wall.append((time.perf_counter() - t0) / len(images))
                cpu.append((time.process_time() - c0) / len(images))
        out[f"{mode}_s_per_image_median"] = round(float(np.median(wall)), 4)
        out[f"{mode}_cpu_s_per_image_median"] = round(float(np.median(cpu)), 4)
        out[f"{mode}_s_per_image_runs"] = [round(x, 4) for x in wall]
    return out


def _detect_all(images_by_cam: list[list[np.ndarray]], max_side: int) -> tuple[np.ndarray, np.ndarray]:
    c, f = len(images_by_cam), len(images_by_cam[0])
    uv = np.full((f, c, len(MEDIAPIPE_NAMES), 2), np.nan)
    conf = np.zeros((f, c, len(MEDIAPIPE_NAMES)))
    with MediaPipePose(max_side_px=max_side) as det:
        for j, imgs in enumerate(images_by_cam):
            for i, img in enumerate(imgs):
                kp = det.detect(img)
                uv[i, j], conf[i, j] = kp.uv, kp.confidence
    return uv, conf


_MIRROR33 = np.array([MEDIAPIPE_NAMES.index(n.replace("left", "right")) if "left" in n else
                      MEDIAPIPE_NAMES.index(n.replace("right", "left")) if "right" in n else i
                      for i, n in enumerate(MEDIAPIPE_NAMES)])


class _Variant:
    """A detector input tried in session 8 (EXPERIMENTS), around a MediaPipePose ``det``:
    ``two-pass`` detects, then detects again in the full-resolution crop around the person
    (the landmarks' box plus 25 % each side); ``flip`` averages the detections of the image
    and of its mirror image (left and right exchanged back), confidence the smaller."""

    def __init__(self, det: MediaPipePose, kind: str) -> None:
        self.det, self.kind = det, kind

    def detect(self, img: np.ndarray):
        from ingest.keypoints import Keypoints2D

        a = self.det.detect(img)
        if self.kind == "flip":
            b = self.det.detect(np.ascontiguousarray(img[:, ::-1]))
            buv, bc = b.uv[_MIRROR33].copy(), b.confidence[_MIRROR33]
            buv[:, 0] = (img.shape[1] - 1) - buv[:, 0]
            if not np.any(a.confidence > 0) or not np.any(bc > 0):
                return a if np.any(a.confidence > 0) else Keypoints2D(buv, bc)
            return Keypoints2D(0.5 * (a.uv + buv), np.minimum(a.confidence, bc))
        ok = a.confidence > 0.3
        if ok.sum() < 5:
            return a
        lo, hi = a.uv[ok].min(axis=0), a.uv[ok].max(axis=0)
        c, side = (lo + hi) / 2, (hi - lo).max() * 1.5
        h, w = img.shape[:2]
        x0, y0 = int(max(0, c[0] - side / 2)), int(max(0, c[1] - side / 2))
        x1, y1 = int(min(w, c[0] + side / 2)), int(min(h, c[1] + side / 2))
        b = self.det.detect(np.ascontiguousarray(img[y0:y1, x0:x1]))
        return Keypoints2D(b.uv + [x0, y0], b.confidence) if np.any(b.confidence > 0) else a


def _parse_offsets(text: str | None) -> dict[str, int]:
    from ingest.importer import parse_frame_offsets

    return parse_frame_offsets(text) if text else {}


def _rms(e: np.ndarray, axis=None) -> np.ndarray:
    """RMS over the finite entries of ``e`` [px] (NaN where none)."""
    use = np.isfinite(e)
    with np.errstate(invalid="ignore", divide="ignore"):
        return np.sqrt((np.where(use, e, 0.0) ** 2).sum(axis=axis) / use.sum(axis=axis))


def _joints13(cams, uv33: np.ndarray, conf33: np.ndarray, threshold_px: float, thresholds: list[float]) -> dict:
    """The 13 joints' figures per camera (the ``joints13`` block of the module docstring)."""
    names = [c.name for c in cams]
    J2, C2 = joints_from_landmarks(uv33, conf33, MEDIAPIPE_NAMES)
    fr = range(len(J2))
    kps = triangulate_take_keypoints(cams, fr, J2, C2, threshold_px=threshold_px)
    P = kps.points
    f = len(P)
    proj = np.stack([c.project(np.nan_to_num(P.reshape(-1, 3))).reshape(f, -1, 2) for c in cams], axis=1)
    proj[np.broadcast_to(~np.isfinite(P[:, None, :, :1]), proj.shape)] = np.nan
    res = np.where((kps.conf > 0)[..., None], proj - kps.uv, np.nan)  # inliers, exchanged order
    mean = np.nanmean(res, axis=(0, 2))  # (c, 2)
    about = np.linalg.norm(res - mean[None, :, None], axis=-1)
    out: dict = {
        "rms_px_inliers": dict(zip(names, np.round(kps.camera_rms(), 2).tolist())),
        "rms_px_all_detections": dict(zip(names, np.round(kps.camera_rms(inliers_only=False), 2).tolist())),
        "rejected_fraction": dict(zip(names, np.round(kps.outlier_fraction, 3).tolist())),
        "rms_px_inliers_over_all_cameras": round(kps.rms(), 2),
        "rms_px_all_detections_over_all_cameras": round(kps.rms(inliers_only=False), 2),
        "detections_inliers_all": [kps.detections(), kps.detections(inliers_only=False)],
        "inlier_mean_residual_px": {n: np.round(m, 2).tolist() for n, m in zip(names, mean)},
        "inlier_rms_px_about_the_mean": dict(zip(names, np.round(_rms(about, axis=(0, 2)), 2).tolist())),
    }
    held = {}
    for j, n in enumerate(names):
        C = C2.copy()
        C[:, j] = 0.0
        X = triangulate_take_keypoints(cams, fr, J2, C, threshold_px=threshold_px).points
        pj = cams[j].project(np.nan_to_num(X.reshape(-1, 3))).reshape(f, -1, 2)
        r = pj - J2[:, j]
        ok = (C2[:, j] >= 0.3) & np.isfinite(X[..., 0]) & np.isfinite(r).all(axis=-1)
        d = np.linalg.norm(r[ok], axis=1)
        held[n] = {"rms_px": round(float(_rms(d)), 2), "median_px": round(float(np.median(d)), 2),
                   "mean_residual_px": np.round(r[ok].mean(axis=0), 2).tolist(), "detections": int(ok.sum())}
    out["held_out"] = held
    worst = int(np.nanargmax(kps.camera_rms()))
    e, inl = kps.detection_px[:, worst], kps.conf[:, worst] > 0
    out["per_joint_worst_camera"] = {
        "camera": names[worst],
        **{jn: {"rms_px_inliers": round(float(_rms(np.where(inl[:, k], e[:, k], np.nan))), 2),
                "rms_px_all": round(float(_rms(e[:, k])), 2),
                "rejected_fraction": round(float(1 - inl[:, k].sum() / max(np.isfinite(e[:, k]).sum(), 1)), 3),
                "mean_residual_px": np.round(np.nanmean(res[:, worst, k], axis=0), 2).tolist()}
           for k, jn in enumerate(KEYPOINT_JOINTS)}}
    sweep = {}
    for thr in thresholds:
        kt = triangulate_take_keypoints(cams, fr, J2, C2, threshold_px=thr)
        sweep[f"{thr:g}"] = {"rms_px_inliers": np.round(kt.camera_rms(), 2).tolist(),
                             "rms_px_all_detections": np.round(kt.camera_rms(inliers_only=False), 2).tolist(),
                             "rejected_fraction": np.round(kt.outlier_fraction, 3).tolist()}
    out["threshold_sweep"] = sweep
    return out


def _triangulate(cams, uv, conf, threshold_px, names=MEDIAPIPE_NAMES):
    pairs = mirror_pairs(names)
    return [triangulate_keypoints(cams, uv[i], conf[i], threshold_px=threshold_px, mirror=pairs) for i in range(len(uv))]


def part_sim(args: argparse.Namespace, tmp: Path) -> dict:
    session = Path(args.session) if args.session else _simulate(tmp / "sim512", 512, 8)
    take = Take.open(session / "take")
    cams = list(take.rig)
    truth = json.loads((session / "truth" / "poses.json").read_text())
    ti = [truth["joints"].index(j) for j in KEYPOINT_JOINTS]
    frames = list(range(take.frames))
    T = np.array([np.asarray(fr["positions"])[ti] for fr in truth["frames"]])[frames]
    uv, conf = _detect_all([[take.image(c.name, f) for f in frames] for c in cams], args.max_side)
    tris = _triangulate(cams, uv, conf, args.threshold_px)
    L = np.array([t.points for t in tris])
    Lc = np.array([t.confidence for t in tris])
    rms = np.nanmax(np.array([reprojection_rms(t) for t in tris]), axis=0)
    J, Jc = joints_from_landmarks(L, Lc, MEDIAPIPE_NAMES)
    err = np.linalg.norm(J - T, axis=2)
    J0, _ = joints_from_landmarks(L, Lc, MEDIAPIPE_NAMES, hip_inset=0.0, hip_drop=0.0)
    err_raw_hip = np.linalg.norm(J0 - T, axis=2)[:, [KEYPOINT_JOINTS.index("hip_l"), KEYPOINT_JOINTS.index("hip_r")]]
    # The hip correction that fits this truth best (least squares over frames and sides).
    li, ri = MEDIAPIPE_NAMES.index("left_hip"), MEDIAPIPE_NAMES.index("right_hip")
    ls, rs = MEDIAPIPE_NAMES.index("left_shoulder"), MEDIAPIPE_NAMES.index("right_shoulder")
    A, b = [], []
    for this, other, jt in ((li, ri, "hip_l"), (ri, li, "hip_r")):
        base = L[:, this]
        d_in = L[:, other] - base
        d_dn = 0.5 * (L[:, li] + L[:, ri]) - 0.5 * (L[:, ls] + L[:, rs])
        A.append(np.stack([d_in, d_dn], axis=-1).reshape(-1, 2))
        b.append((T[:, KEYPOINT_JOINTS.index(jt)] - base).reshape(-1))
    A, b = np.concatenate(A), np.concatenate(b)
    good = np.all(np.isfinite(A), axis=1) & np.isfinite(b)
    best_hip = np.linalg.lstsq(A[good], b[good], rcond=None)[0]
    sk = Skeleton.default()
    scales = bone_scales_from_keypoints(sk, J, Jc)  # one set of bone scales for the take
    pose_err, facing_err = [], []
    for i in frames:
        kp = pose_from_keypoints(sk, J[i], Jc[i], bone_scales=scales)
        fitted = kp.positions[[JOINT_NAMES.index(n) for n in KEYPOINT_JOINTS]]
        pose_err.append(np.linalg.norm(fitted - T[i], axis=1))
        # Facing: the angle between the fitted and the true hip lines, in the floor plane.
        hl, hr = KEYPOINT_JOINTS.index("hip_l"), KEYPOINT_JOINTS.index("hip_r")
        a, b = (fitted[hr] - fitted[hl])[:2], (T[i, hr] - T[i, hl])[:2]
        facing_err.append(abs(np.degrees(np.arctan2(a[0] * b[1] - a[1] * b[0], a @ b))))
    pose_err = np.array(pose_err)
    return {
        "session": str(session), "frames": len(frames), "cameras": len(cams),
        "detected_fraction": float(np.mean(conf[:, :, _BODY_LANDMARKS] > 0.3)),
        "reprojection_rms_px_worst_frame_per_camera": dict(zip([c.name for c in cams], np.round(rms, 2).tolist())),
        "triangulated_joint_error_mean_mm": round(float(np.nanmean(err)) * 1000, 1),
        "triangulated_joint_error_per_joint_mm": {n: round(float(np.nanmean(err[:, k])) * 1000, 1)
                                                  for k, n in enumerate(KEYPOINT_JOINTS)},
        "hip_error_uncorrected_mm": round(float(np.nanmean(err_raw_hip)) * 1000, 1),
        "best_hip_inset_drop": np.round(best_hip, 3).tolist(),
        "pose_from_keypoints_joint_error_mean_mm": round(float(np.nanmean(pose_err)) * 1000, 1),
        "facing_error_deg_max": round(float(np.max(facing_err)), 1),
        "pose_from_keypoints_per_joint_mm": {n: round(float(np.nanmean(pose_err[:, k])) * 1000, 1)
                                             for k, n in enumerate(KEYPOINT_JOINTS)},
    }


def part_real(args: argparse.Namespace, tmp: Path) -> dict:
    if not DEMO.is_dir():
        return {"skipped": f"{DEMO} is absent"}
    from calib.formats import read_rig_any
    from toolkit.fileio import iter_video_frames

    rig = read_rig_any(DEMO / "calibration" / "Calib.qca.txt")
    cams = list(rig)
    offsets = _parse_offsets(args.frame_offsets)
    unknown = set(offsets) - {c.name for c in cams}
    if unknown:
        raise SystemExit(f"--frame-offsets: no camera {sorted(unknown)} in the rig")
    import cv2

    # take frame t of a camera with offset d is its video frame t + d (studiocap ingest --frame-offsets)
    ds = [offsets.get(cam.name, 0) for cam in cams]
    lengths = [int(cv2.VideoCapture(str(DEMO / "videos" / f"{cam.name}.mp4")).get(cv2.CAP_PROP_FRAME_COUNT)) for cam in cams]
    t0, t1 = max(0, -min(ds)), min(m - d for m, d in zip(lengths, ds))
    takes = list(range(t0, t1, args.real_step))
    n = len(takes)
    uv = np.full((n, len(cams), len(MEDIAPIPE_NAMES), 2), np.nan)
    conf = np.zeros((n, len(cams), len(MEDIAPIPE_NAMES)))
    sizes, cpu = {}, 0.0
    with MediaPipePose(max_side_px=args.max_side, tracking=args.tracking) as mp:
        det = mp if args.variant == "plain" else _Variant(mp, args.variant)
        for j, (cam, d) in enumerate(zip(cams, ds)):  # one camera's frames in order, streamed
            mp.reset()
            want = {t + d: i for i, t in enumerate(takes)}
            for k, img in enumerate(iter_video_frames(DEMO / "videos" / f"{cam.name}.mp4")):
                if k in want:
                    sizes[cam.name] = list(img.shape[1::-1])
                    c0 = time.process_time()
                    kp = det.detect(img)
                    cpu += time.process_time() - c0
                    uv[want[k], j], conf[want[k], j] = kp.uv, kp.confidence
    cpu_per_image = cpu / (n * len(cams))
    joints13 = _joints13(cams, uv, conf, args.threshold_px, [float(x) for x in args.thresholds.split(",")])
    uvb, confb = uv[:, :, _BODY_LANDMARKS], conf[:, :, _BODY_LANDMARKS]
    tris = _triangulate(cams, uvb, confb, args.threshold_px, [MEDIAPIPE_NAMES[i] for i in _BODY_LANDMARKS])
    per_frame = np.array([reprojection_rms(t) for t in tris])  # (f, c)
    sq = np.nansum(np.array([np.where(t.inliers, np.nan_to_num(t.reprojection_px) ** 2, 0) for t in tris]), axis=(0, 2))
    cnt = np.array([t.inliers.sum(axis=1) for t in tris]).sum(axis=0)
    sq_all = np.nansum(np.array([np.where(np.isfinite(t.reprojection_px), t.reprojection_px ** 2, 0) for t in tris]), axis=(0, 2))
    cnt_all = np.array([np.isfinite(t.reprojection_px).sum(axis=1) for t in tris]).sum(axis=0)
    names = [c.name for c in cams]
    # The fixes tried for the camera that misses: per-camera sync offsets from keypoint
    # motion (on every frame, not every n-th), then a constant image offset per camera
    # (principal point) from the other cameras' points; the RMS after each.
    fixes = {}
    if args.real_step == 1:
        offs, cost = estimate_frame_offsets(cams, uvb, confb, max_offset=4)
        fixes["sync_offsets_frames"] = dict(zip(names, offs.tolist()))
        fixes["sync_cost_px"] = {nm: np.round(row, 2).tolist() for nm, row in zip(names, cost)}
        m = int(np.max(np.abs(offs)))
        idx = [np.arange(m, n - m) + o for o in offs]
        uvs = np.stack([uvb[idx[j], j] for j in range(len(cams))], axis=1)
        cfs = np.stack([confb[idx[j], j] for j in range(len(cams))], axis=1)
        fixes["rms_px_inliers_synced"] = _rms_inliers(cams, uvs, cfs, args.threshold_px, names)
    else:
        uvs, cfs = uvb, confb
    img_off = estimate_image_offsets(cams, uvs, cfs)
    fixes["image_offsets_px"] = {nm: np.round(o, 2).tolist() for nm, o in zip(names, img_off)}
    shifted = []
    for cam, o in zip(cams, img_off):
        K = cam.K.copy()
        if np.all(np.isfinite(o)):
            K[0, 2] += o[0]
            K[1, 2] += o[1]
        shifted.append(dataclasses.replace(cam, K=K))
    fixes["rms_px_inliers_synced_and_offset"] = _rms_inliers(shifted, uvs, cfs, args.threshold_px, names)
    return {
        "joints13": joints13,
        **fixes,
        "frames": n, "frame_step": args.real_step, "frame_offsets": offsets, "max_side_px": args.max_side,
        "tracking": args.tracking, "variant": args.variant, "cpu_s_per_image_with_decoding_excluded": round(cpu_per_image, 4),
        "load_average_1min": round(os.getloadavg()[0], 1),
        "video_sizes": sizes, "rig_sizes": {c.name: list(c.size) for c in cams},
        "rms_px_inliers": dict(zip(names, np.round(np.sqrt(sq / np.maximum(cnt, 1)), 2).tolist())),
        "rms_px_all_detections": dict(zip(names, np.round(np.sqrt(sq_all / np.maximum(cnt_all, 1)), 2).tolist())),
        "worst_frame_rms_px": dict(zip(names, np.round(np.nanmax(per_frame, axis=0), 2).tolist())),
        "inlier_fraction": dict(zip(names, np.round(cnt / np.maximum(cnt_all, 1), 3).tolist())),
        "points_triangulated_fraction": float(np.mean([np.isfinite(t.points[:, 0]).mean() for t in tris])),
        "frames_mirrored_per_camera": dict(zip(names, np.sum([t.swapped for t in tris], axis=0).tolist())),
    }


def part_fit(args: argparse.Namespace, tmp: Path) -> dict:
    out, session = Path(args.out), Path(args.session)
    truth = json.loads((session / "truth" / "poses.json").read_text())
    fit = json.loads((out / "poses.json").read_text())
    rep = json.loads((out / "report.json").read_text())
    ti = [truth["joints"].index(j) for j in KEYPOINT_JOINTS]
    fi = [fit["joints"].index(j) for j in KEYPOINT_JOINTS]
    T = {fr["frame"]: np.asarray(fr["positions"])[ti] for fr in truth["frames"]}
    frames = [fr["frame"] for fr in fit["frames"]]
    F = np.array([np.asarray(fr["positions"])[fi] for fr in fit["frames"]])
    Tm = np.array([T[f] for f in frames])
    err = np.linalg.norm(F - Tm, axis=2).mean(axis=1)
    hl, hr = KEYPOINT_JOINTS.index("hip_l"), KEYPOINT_JOINTS.index("hip_r")
    a, b = (F[:, hr] - F[:, hl])[:, :2], (Tm[:, hr] - Tm[:, hl])[:, :2]
    facing = np.abs(np.degrees(np.arctan2(a[:, 0] * b[:, 1] - a[:, 1] * b[:, 0], np.sum(a * b, axis=1))))
    init = set(Take.open(session / "take").init_frames)
    after = [i for i, f in enumerate(frames) if f not in init]
    # (with fewer than 10 frames after the init frames the two windows overlap)
    drift = (float(np.mean(err[after[-5:]]) / np.mean(err[after[:5]])) if len(after) >= 6 else None)
    iou = [min(r["silhouette_iou"].values()) for r in rep["frames"]]
    iou_mean = [float(np.mean(list(r["silhouette_iou"].values()))) for r in rep["frames"]]
    return {
        "out": str(out), "frames": len(frames), "fit_to": rep.get("fit_to"),
        "joint_error_mean_mm": round(float(err.mean()) * 1000, 1),
        "joint_error_per_frame_mm": np.round(err * 1000, 1).tolist(),
        "facing_error_deg_max": round(float(facing.max()), 1),
        "facing_error_deg_per_frame": np.round(facing, 1).tolist(),
        "drift_last5_over_first5": None if drift is None else round(drift, 3),
        "iou_mean": round(float(np.mean(iou_mean)), 4), "iou_lowest_camera_mean": round(float(np.mean(iou)), 4),
        "warnings": rep.get("warnings", []),
        "reinitialized_frames": rep.get("tracking_reinitialized_frames"),
        "start_frame": rep.get("tracking_start_frame"), "init_pose_detected": rep.get("init_pose_detected"),
        "timings_cpu_s": rep.get("timings_cpu_s"),
        "joint_error_per_joint_mm": dict(zip(KEYPOINT_JOINTS, np.round(np.linalg.norm(F - Tm, axis=2).mean(axis=0)
                                                                      * 1000, 1).tolist())),
        "body_frame_bias_mm": _body_frame_bias(out, F, Tm, frames),
        "keypoint_marker_offsets_mm": rep.get("keypoint_marker_offsets_mm"),
    }


def _body_frame_bias(out: Path, F: np.ndarray, Tm: np.ndarray, frames: list[int]) -> dict:
    """Per joint the median of (fitted - true) and (keypoint - true) in the true body
    frame [mm]: [right, forward, up] of the actor (right from the true hip line, up the
    true trunk orthogonalized to it)."""
    from toolkit.fit.keypoints3d_file import read_keypoints3d

    K = {fr.frame: fr.points for fr in read_keypoints3d(out / "keypoints3d.json").frames}
    hl, hr = KEYPOINT_JOINTS.index("hip_l"), KEYPOINT_JOINTS.index("hip_r")
    sl, sr = KEYPOINT_JOINTS.index("shoulder_l"), KEYPOINT_JOINTS.index("shoulder_r")
    fit_d, kp_d = [], []
    for f, Fj, Tj in zip(frames, F, Tm):
        x = Tj[hr] - Tj[hl]
        x /= np.linalg.norm(x)
        up = (Tj[sl] + Tj[sr] - Tj[hl] - Tj[hr]) / 2
        up -= (up @ x) * x
        up /= np.linalg.norm(up)
        R = np.array([x, np.cross(up, x), up])
        fit_d.append((Fj - Tj) @ R.T)
        kp_d.append((K[f] - Tj) @ R.T if f in K else np.full_like(Tj, np.nan))
    a = np.round(1000 * np.median(np.array(fit_d), axis=0)).astype(int)
    with np.errstate(invalid="ignore"):
        b = 1000 * np.nanmedian(np.array(kp_d), axis=0)
    return {n: {"fit": a[i].tolist(), "keypoints": None if np.isnan(b[i]).any() else np.round(b[i]).astype(int).tolist()}
            for i, n in enumerate(KEYPOINT_JOINTS)}


def _rms_inliers(cams, uv, conf, threshold_px, names) -> dict:
    tris = _triangulate(cams, uv, conf, threshold_px, [MEDIAPIPE_NAMES[i] for i in _BODY_LANDMARKS])
    sq = np.nansum(np.array([np.where(t.inliers, np.nan_to_num(t.reprojection_px) ** 2, 0) for t in tris]), axis=(0, 2))
    cnt = np.array([t.inliers.sum(axis=1) for t in tris]).sum(axis=0)
    return dict(zip(names, np.round(np.sqrt(sq / np.maximum(cnt, 1)), 2).tolist()))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--part", choices=("all", "timing", "sim", "real", "fit"), default="all")
    ap.add_argument("--out", help="a reconstruction output folder for the fit part (with --session)")
    ap.add_argument("--session", help="a simulated session (studiocap simulate --out DIR) for the sim part")
    ap.add_argument("--session-1004", help="a simulated session at 1004 px for the timing part")
    ap.add_argument("--runs", type=int, default=3)
    ap.add_argument("--max-side", type=int, default=512, help="downscale images to this longer side before MediaPipe")
    ap.add_argument("--threshold-px", type=float, default=20.0)
    ap.add_argument("--real-step", type=int, default=2, help="every n-th frame of the real videos")
    ap.add_argument("--frame-offsets", default=None, metavar="CAM=N,...",
                    help="real part: a camera's frame t is its video frame t + N (as studiocap ingest --frame-offsets)")
    ap.add_argument("--tracking", action="store_true", help="real part: MediaPipe in tracking mode (one camera's frames in order)")
    ap.add_argument("--variant", choices=("plain", "two-pass", "flip"), default="plain",
                    help="real part: the detector's input (see _Variant; session 8 of EXPERIMENTS)")
    ap.add_argument("--thresholds", default="10,15,20,30", help="real part: RANSAC thresholds [px] of the threshold sweep")
    args = ap.parse_args()
    res = {}
    with tempfile.TemporaryDirectory() as d:
        for part, fn in (("timing", part_timing), ("sim", part_sim), ("real", part_real), ("fit", part_fit)):
            if args.part == part or (args.part == "all" and part != "fit"):
                res[part] = fn(args, Path(d))
                print(json.dumps({part: res[part]}, indent=1), flush=True)


if __name__ == "__main__":
    main()

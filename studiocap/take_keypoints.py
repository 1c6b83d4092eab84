"""The keypoint branch of ``reconstruct`` (issue 14): a take's 2D keypoints in, 3D keypoints out.

``reconstruct`` fits the body model to silhouettes (Sect. 6). With 2D body keypoints it
also starts from any frame and keeps the facing right; this module gathers them:

- :func:`open_keypoint_source`: where the 2D keypoints come from: an OpenPose-style
  folder given by the user (``--keypoints DIR``), MediaPipe Pose run over the take when
  the ``keypoints`` extra is installed (written to ``OUT/keypoints2d/``, the same
  layout), or none (silhouettes alone), with the sentence ``reconstruct`` prints;
- :func:`gather_keypoints`: the 13 joints of FORMATS.md per camera and frame
  (:func:`toolkit.fit.landmarks.joints_from_landmarks`), triangulated with the rig
  (:func:`toolkit.fit.triangulate.triangulate_keypoints`: confidence weights, RANSAC
  over cameras, left/right repair); the 2D joints the pose fit compares with are the
  inlier detections, exchanged where the triangulation found a camera's left and right
  exchanged;
- :func:`keypoint_warnings`: what a user can act on: frames with too few keypoints, a
  camera whose keypoints disagree with the others (its calibration or sync);
- :func:`estimate_take_sync`: per-camera frame offsets from the person's motion (for
  unsynchronized cameras; ``studiocap ingest --frame-offsets`` applies them);
- :func:`write_take_keypoints3d`: ``OUT/keypoints3d.json`` (FORMATS.md).
"""

from __future__ import annotations

import os
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any, NamedTuple

import numpy as np

from toolkit.checks import frames_text
from toolkit.fit.keypoint_term import KeypointTerm
from toolkit.fit.keypoints3d_file import Keypoints3DFrame, write_keypoints3d
from toolkit.fit.landmarks import KEYPOINT_JOINTS, joints_from_landmarks
from toolkit.fit.triangulate import (
    camera_outlier_fraction,
    estimate_frame_offsets,
    reprojection_rms,
    triangulate_keypoints,
)

__all__ = [
    "KeypointSource",
    "SyncEstimate",
    "TakeKeypoints",
    "estimate_take_sync",
    "gather_keypoints",
    "keypoint_warnings",
    "open_keypoint_source",
    "triangulate_take_keypoints",
    "write_take_keypoints3d",
    "MIN_JOINTS",
]

#: A frame with fewer triangulated joints (of the 13) is reported: the fit there rests on
#: the silhouettes.
MIN_JOINTS = 9

_K = {n: i for i, n in enumerate(KEYPOINT_JOINTS)}
#: Left/right pairs among the 13 joints (the triangulation's mirror repair).
MIRROR_PAIRS = np.array([(_K[f"{n}_l"], _K[f"{n}_r"]) for n in
                         ("shoulder", "elbow", "wrist", "hip", "knee", "ankle")], dtype=np.int64)


class KeypointSource(NamedTuple):
    """Where a reconstruction's 2D keypoints come from (:func:`open_keypoint_source`).

    Attributes
    ----------
    source : ingest.keypoints.KeypointSource or None
        None: silhouettes alone.
    description : str
        One sentence for the user (which mode, and why).
    """

    source: Any
    description: str


def open_keypoint_source(take: Any, keypoints: str | os.PathLike | bool | None, out: Path, *,
                         frames: Sequence[int], progress: Callable[[str], None] | None = None,
                         runner: Any = None) -> KeypointSource:
    """The 2D keypoints of a reconstruction.

    Parameters
    ----------
    take : ingest.take.Take
    keypoints : path, 'auto', True, False or None
        A folder of OpenPose-style JSON (``DIR/<cam>/<frame>.json``, FORMATS.md) to read;
        ``'auto'`` / True: MediaPipe Pose over the take's images if the ``keypoints``
        extra is installed (written to ``out/keypoints2d/``, reused when complete),
        silhouettes alone otherwise; False / None: silhouettes alone.
    out : Path
        The reconstruction's output folder.
    frames : sequence of int
        The frames to detect in.
    progress : callable, optional
    runner : studiocap.scaleout.Runner, optional
        Where MediaPipe runs: one task per frame on a Dask runner
        (:func:`studiocap.scaleout.keypoint_frames`, every worker with its own detector);
        default one detector in this process. Both detect in single-image mode, so the
        keypoints are the same.

    Raises
    ------
    ValueError
        The folder does not exist, or holds none of the take's cameras.
    """
    from ingest.keypoints import OpenPoseFolder, mediapipe_available

    if keypoints is None or keypoints is False:
        return KeypointSource(None, "silhouettes alone (keypoints switched off)")
    if keypoints is True or keypoints == "auto":
        if not mediapipe_available():
            return KeypointSource(None, "silhouettes alone: the keypoints extra (MediaPipe) is not installed and no "
                                        "keypoint folder was given (--keypoints DIR)")
        from ingest.keypoints import MediaPipePose, detect_take
        from ingest.keypoints.openpose import frame_path

        folder = out / "keypoints2d"
        todo = [f for f in frames for c in take.cameras
                if take.has_image(c, f) and not frame_path(folder, c, f).is_file()]
        from .scaleout import SerialRunner, keypoint_frames

        if not todo and (folder / "names.json").is_file():
            how = "detected with MediaPipe Pose earlier"
        elif runner is not None and not isinstance(runner, SerialRunner):
            keypoint_frames(take, folder, sorted(set(todo)) or list(frames), runner=runner, progress=progress)
            how = f"detected with MediaPipe Pose, one task per frame on {runner.workers} worker(s)"
        else:
            with MediaPipePose() as det:
                s = detect_take(take, det, folder, frames=list(frames), progress=progress)
            how = f"detected with MediaPipe Pose ({s.seconds_per_image:.2f} s per image)"
        return KeypointSource(OpenPoseFolder(folder), f"silhouettes and 2D keypoints {how}, written to {folder}")
    folder = Path(keypoints)
    src = OpenPoseFolder(folder)
    have = set(getattr(src, "cameras", take.cameras))
    if not have & set(take.cameras):
        raise ValueError(f"{folder}: holds keypoints of none of the take's cameras {list(take.cameras)}")
    return KeypointSource(src, f"silhouettes and 2D keypoints read from {folder}")


@dataclass(frozen=True)
class TakeKeypoints:
    """A take's keypoints, 2D per camera and triangulated, for the frames gathered.

    Attributes
    ----------
    camera_names : tuple of str, length c
        The rig's cameras, in the rig's order (the rows of the per-camera arrays).
    frames : (f,) int64
    detected_uv, detected_conf : (f, c, 13, 2), (f, c, 13) float64
        The 13 joints as detected [px] (NaN / 0 where missing).
    uv, conf : (f, c, 13, 2), (f, c, 13) float64
        The detections the pose fit uses: exchanged where a camera's left and right were
        exchanged, confidence 0 where the camera was an outlier of the triangulation.
    points, point_conf : (f, 13, 3), (f, 13) float64
        Triangulated joints [m] (NaN where not triangulated) and their confidence.
    reprojection_px : (f, c) float64
        RMS reprojection error of each camera's inlier detections [px] (NaN: none).
    swapped : (f, c) bool
        Cameras whose left and right were exchanged.
    outlier_fraction : (c,) float64
        Per camera, the share of its detections the triangulation rejected.
    detection_px : (f, c, 13) float64 or None
        Distance between every detection (at least ``min_confidence``, inlier or not, in
        the exchanged order where ``swapped``) and its reprojected triangulated joint [px];
        NaN where either is missing. The RMS over it (``inliers_only=False``) cannot be
        lowered by rejecting more detections. None when not computed.
    """

    camera_names: tuple[str, ...]
    frames: np.ndarray
    detected_uv: np.ndarray
    detected_conf: np.ndarray
    uv: np.ndarray
    conf: np.ndarray
    points: np.ndarray
    point_conf: np.ndarray
    reprojection_px: np.ndarray
    swapped: np.ndarray
    outlier_fraction: np.ndarray
    detection_px: np.ndarray | None = None

    def _squared_errors(self, inliers_only: bool = True) -> tuple[np.ndarray, np.ndarray]:
        """Per camera, the sum of squared reprojection errors [px^2] and the number of detections
        (the inliers, or with ``inliers_only=False`` every detection of a triangulated joint)."""
        if not inliers_only:
            if self.detection_px is None:
                raise ValueError("these keypoints hold no per-detection errors (detection_px); "
                                 "triangulate them with triangulate_take_keypoints")
            use = np.isfinite(self.detection_px)
            sq = np.where(use, self.detection_px, 0.0) ** 2
            return sq.sum(axis=(0, 2)), use.sum(axis=(0, 2))
        n = (self.conf > 0).sum(axis=2)
        r = np.where(np.isfinite(self.reprojection_px), self.reprojection_px, 0.0)
        return (r ** 2 * n).sum(axis=0), n.sum(axis=0)

    def camera_rms(self, *, inliers_only: bool = True) -> np.ndarray:
        """(c,) float64: per camera, RMS reprojection error over all its inlier detections [px] (NaN: none).

        With ``inliers_only=False``, over every detection of a triangulated joint, the
        rejected ones included (:attr:`detection_px`)."""
        sq, tot = self._squared_errors(inliers_only)
        with np.errstate(invalid="ignore", divide="ignore"):
            return np.where(tot > 0, np.sqrt(sq / np.maximum(tot, 1)), np.nan)

    def rms(self, *, inliers_only: bool = True) -> float:
        """RMS reprojection error over every inlier detection of every camera [px] (NaN: none).

        The single figure a triangulation reports (Pose2Sim's "reprojection error for all
        points on all frames"); :meth:`camera_rms` gives it per camera. With
        ``inliers_only=False``, over every detection of a triangulated joint."""
        sq, tot = self._squared_errors(inliers_only)
        return float(np.sqrt(sq.sum() / tot.sum())) if tot.sum() else float("nan")

    def detections(self, *, inliers_only: bool = True) -> int:
        """The number of inlier detections (joint, camera, frame) the triangulation kept (with
        ``inliers_only=False``: every detection of a triangulated joint)."""
        return int(self._squared_errors(inliers_only)[1].sum())

    def row(self, frame: int) -> int | None:
        """The row of ``frame`` (None if not gathered)."""
        hit = np.flatnonzero(self.frames == int(frame))
        return int(hit[0]) if len(hit) else None

    def n_joints(self, frame: int) -> int:
        """Triangulated joints in ``frame`` (0 if not gathered)."""
        i = self.row(frame)
        return 0 if i is None else int(np.isfinite(self.points[i, :, 0]).sum())

    def term(self, frame: int, cameras: Sequence[Any], **options: Any) -> KeypointTerm | None:
        """The keypoint term of ``frame`` for ``cameras`` (:class:`toolkit.camera.Camera`,
        any subset of the rig, in the energy's order); None if the frame has none.
        ``options`` go to :class:`~toolkit.fit.keypoint_term.KeypointTerm`."""
        i = self.row(frame)
        if i is None:
            return None
        idx = [self.camera_names.index(c.name) for c in cameras]
        t = KeypointTerm(cameras, self.uv[i, idx], self.conf[i, idx], **options)
        return t if t.n_observed else None


def gather_keypoints(take: Any, source: Any, frames: Sequence[int], *, threshold_px: float = 20.0,
                     min_confidence: float = 0.3) -> TakeKeypoints:
    """The 13 joints of every camera and frame, triangulated with the take's rig.

    Parameters
    ----------
    take : ingest.take.Take
    source : ingest.keypoints.KeypointSource
    frames : sequence of int
    threshold_px : float, default 20
        Inlier threshold of the RANSAC over cameras [px] at the cameras' resolution.
    min_confidence : float, default 0.3

    Returns
    -------
    TakeKeypoints
    """
    from ingest.keypoints import keypoint_arrays

    cams = list(take.rig)
    frs = [int(f) for f in frames]
    uvL, confL = keypoint_arrays(source, [c.name for c in cams], frs)
    J2, C2 = joints_from_landmarks(uvL, confL, source.names)
    return triangulate_take_keypoints(cams, frs, J2, C2, threshold_px=threshold_px, min_confidence=min_confidence)


def triangulate_take_keypoints(cameras: Sequence[Any], frames: Sequence[int], uv: np.ndarray, confidence: np.ndarray, *,
                               threshold_px: float = 20.0, min_confidence: float = 0.3) -> TakeKeypoints:
    """The 13 detected joints of every camera and frame triangulated with ``cameras``.

    Parameters
    ----------
    cameras : sequence of toolkit.camera.Camera, length c
    frames : sequence of int, length f
    uv, confidence : (f, c, 13, 2), (f, c, 13) float
        The detected joints [px] (NaN / 0 where missing), e.g. a :class:`TakeKeypoints`'
        ``detected_uv`` and ``detected_conf``.
    threshold_px, min_confidence : float
        As :func:`gather_keypoints`.

    Returns
    -------
    TakeKeypoints
    """
    cams = list(cameras)
    names = tuple(c.name for c in cams)
    frs = np.asarray([int(f) for f in frames], dtype=np.int64)
    J2, C2 = np.asarray(uv, dtype=np.float64), np.asarray(confidence, dtype=np.float64)
    f, c, k = C2.shape
    uv, conf = J2.copy(), C2.copy()
    P = np.full((f, k, 3), np.nan)
    Pc = np.zeros((f, k))
    rms = np.full((f, c), np.nan)
    every = np.full((f, c, k), np.nan)
    swapped = np.zeros((f, c), dtype=bool)
    tris = []
    a, b = MIRROR_PAIRS[:, 0], MIRROR_PAIRS[:, 1]
    for i in range(f):
        tri = triangulate_keypoints(cams, J2[i], C2[i], min_confidence=min_confidence, threshold_px=threshold_px,
                                    mirror=MIRROR_PAIRS)
        tris.append(tri)
        for j in np.flatnonzero(tri.swapped):
            uv[i, j, np.r_[a, b]] = J2[i, j, np.r_[b, a]]
            conf[i, j, np.r_[a, b]] = C2[i, j, np.r_[b, a]]
        conf[i] = np.where(tri.inliers, conf[i], 0.0)
        P[i], Pc[i] = tri.points, tri.confidence
        rms[i] = reprojection_rms(tri)
        every[i] = tri.reprojection_px
        swapped[i] = tri.swapped
    frac = camera_outlier_fraction(tris)[0] if tris else np.full(c, np.nan)
    return TakeKeypoints(names, frs, J2, C2, uv, conf, P, Pc, rms, swapped, frac, every)


class SyncEstimate(NamedTuple):
    """Per-camera frame offsets of a take from the person's motion (:func:`estimate_take_sync`).

    Attributes
    ----------
    offsets : dict of str to int
        Every camera: by how many frames its images are late (its frame ``t + d`` shows
        the instant the others show at ``t``), relative to the median camera; 0 where the
        motion does not show an offset clearly.
    cost_px : (c, 2 * max_offset + 1) float64
        Median distance [px] of each camera's detections to the other cameras' points for
        each candidate offset ``-max_offset .. max_offset``, the offsets applied.
    gain : dict of str to float
        Per camera, the median distance at the take's own alignment over the one at the
        offset found (1: no better).
    unconfirmed : dict of str to (int, int, int)
        Cameras whose offset over the whole take (first) the two halves of the take did
        not both find (their own offsets second and third): no offset proposed. A camera that
        slips during the take (a frame dropped half-way) looks like this, and so does a
        detector's bias in a slow motion.
    """

    offsets: dict[str, int]
    cost_px: np.ndarray
    gain: dict[str, float]
    unconfirmed: dict[str, tuple[int, int, int]] = {}

    def late(self) -> dict[str, int]:
        """The cameras with an offset (name -> frames)."""
        return {c: d for c, d in self.offsets.items() if d}

    def sentence(self) -> str | None:
        """What a user should do about it, or None when the cameras look synchronized."""
        late = self.late()
        said = []
        if late:
            parts = ", ".join(f"{c} {d:+d} ({self.gain[c]:.2f}x closer)" for c, d in late.items())
            arg = ",".join(f"{c}={d}" for c, d in late.items())
            said.append(f"the person's motion says the cameras are not synchronized: frames late {parts}; "
                        f"import the footage again with 'studiocap ingest ... --frame-offsets {arg}'")
        if self.unconfirmed:
            parts = ", ".join(f"{c} {d:+d} over the whole take ({self.gain[c]:.2f}x closer) but {a:+d} / {b:+d} "
                              f"in its two halves" for c, (d, a, b) in self.unconfirmed.items())
            said.append(f"the cameras' sync is not clear from the person's motion: {parts}; no offset proposed (a camera "
                        f"that drops a frame during the take, or too slow a motion, looks like this)")
        return "; ".join(said) if said else None


def estimate_take_sync(kps: TakeKeypoints, cameras: Sequence[Any], *, max_offset: int = 5,
                       min_gain: float = 1.15) -> SyncEstimate | None:
    """Frame offsets between the cameras of a take from its 2D keypoints.

    :func:`toolkit.fit.triangulate.estimate_frame_offsets` on the detected joints; an
    offset is kept only where it brings the camera's detections ``min_gain`` times closer
    to the other cameras' points than the take's own alignment (a person standing still
    gives every offset the same cost), and where each half of the take, estimated on its
    own (offsets up to the one found), finds it too. The halves guard against a
    detector's pose-dependent bias: in a slow motion it can make a one-frame shift look
    a few tenths of a pixel closer over the whole take (a simulated squat of 24 frames,
    perfectly synchronized, gave one camera -1 at 1.16x), but not in both halves alike.
    A half too short to hold the offset (``2 |d| + 1`` frames) leaves the whole take's
    estimate to stand.

    Parameters
    ----------
    kps : TakeKeypoints
        Gathered over consecutive frames.
    cameras : sequence of toolkit.camera.Camera
        The take's rig, in ``kps.camera_names`` order.
    max_offset : int, default 5
        Largest offset tried [frames].
    min_gain : float, default 1.15

    Returns
    -------
    SyncEstimate or None
        None where it cannot be told: fewer than 3 cameras, frames not consecutive, or
        fewer than ``4 * max_offset + 1`` of them.
    """
    fr = np.asarray(kps.frames)
    if len(kps.camera_names) < 3 or len(fr) < 4 * max_offset + 1 or np.any(np.diff(fr) != 1):
        return None
    offs, cost = estimate_frame_offsets(cameras, kps.detected_uv, kps.detected_conf, max_offset=max_offset)
    m = max_offset
    out, gain = {}, {}
    half = len(fr) // 2
    halves: dict[int, list[np.ndarray]] = {}  # |d| -> the halves' offsets estimated up to |d|
    unconfirmed: dict[str, tuple[int, int, int]] = {}
    for j, name in enumerate(kps.camera_names):
        d = int(offs[j])
        here, there = cost[j, m], (cost[j, m - d] if abs(d) <= m else np.nan)
        g = float(there / here) if np.isfinite(here) and np.isfinite(there) and here > 0 else 1.0
        gain[name] = round(g, 3)
        keep = bool(d) and g >= min_gain
        if keep and half > 2 * abs(d):
            if abs(d) not in halves:
                halves[abs(d)] = [estimate_frame_offsets(cameras, kps.detected_uv[sl], kps.detected_conf[sl],
                                                         max_offset=abs(d))[0]
                                  for sl in (slice(0, half), slice(half, None))]
            a, b = (int(o[j]) for o in halves[abs(d)])
            keep = a == b == d
            if not keep:
                unconfirmed[name] = (d, a, b)
        out[name] = d if keep else 0
    return SyncEstimate(out, cost, gain, unconfirmed)


def keypoint_warnings(kps: TakeKeypoints, *, min_joints: int = MIN_JOINTS, outlier_fraction: float = 0.25,
                      reprojection_ratio: float = 2.0, sync: SyncEstimate | None = None,
                      sizes: dict[str, tuple[int, int]] | None = None) -> list[str]:
    """Warnings a user can act on, one sentence each.

    - frames where fewer than ``min_joints`` of the 13 joints could be triangulated (the
      person hidden, out of the picture, or too few cameras agree);
    - a camera whose median reprojection error is ``reprojection_ratio`` times the
      others' (its calibration, its sync, or its image size), or, said apart, whose
      detections the triangulation rejected more often than ``outlier_fraction`` and
      twice as often as the median camera while those kept agree (more often the
      detector losing the person in that view);
    - cameras whose frames are late or early (``sync``, from :func:`estimate_take_sync`);
    - with ``sizes`` (camera -> image ``(width, height)``), a camera a tenth or more of
      whose detections lie outside its image (keypoints of another take or image size).
    """
    out = []
    for j, cam in enumerate(kps.camera_names):
        if sizes is None or cam not in sizes:
            continue
        uv = kps.detected_uv[:, j].reshape(-1, 2)
        uv = uv[np.isfinite(uv).all(axis=1)]
        w, h = sizes[cam]
        off = (uv[:, 0] < -0.05 * w) | (uv[:, 0] > 1.05 * w) | (uv[:, 1] < -0.05 * h) | (uv[:, 1] > 1.05 * h)
        if len(uv) and off.mean() >= 0.1:
            out.append(f"camera {cam}: {100 * off.mean():.0f} % of its keypoints lie outside its {w}x{h} image: "
                       "keypoints of another take or another image size?")
    few = [int(fr) for fr in kps.frames if kps.n_joints(int(fr)) < min_joints]
    if few:
        shown = frames_text(few, 10)
        out.append(f"{len(few)} frame(s) with fewer than {min_joints} of 13 keypoints triangulated ({shown}): "
                   f"the fit there rests on the silhouettes")
    frac = kps.outlier_fraction
    med_rms = np.array([np.nanmedian(col) if np.isfinite(col).any() else np.nan for col in kps.reprojection_px.T])
    for j, cam in enumerate(kps.camera_names):
        others = np.delete(np.arange(len(kps.camera_names)), j)
        f_o = np.nanmedian(frac[others]) if len(others) and np.isfinite(frac[others]).any() else np.nan
        r_o = np.nanmedian(med_rms[others]) if len(others) and np.isfinite(med_rms[others]).any() else np.nan
        bad_frac = frac[j] > outlier_fraction and (not np.isfinite(f_o) or frac[j] > 2 * f_o)
        bad_rms = np.isfinite(r_o) and med_rms[j] > reprojection_ratio * max(r_o, 3.0)
        if bad_rms:
            out.append(f"camera {cam}: its keypoints disagree with the other cameras ({100 * frac[j]:.0f} % of its "
                       f"detections rejected, median reprojection {med_rms[j]:.1f} px against {r_o:.1f} px): check "
                       f"its sync (studiocap keypoints), its calibration (studiocap rig refine) and its image size")
        elif bad_frac:  # its kept detections agree: more often a detector missing the person than a bad camera
            others_pct = "" if not np.isfinite(f_o) else f" against {100 * f_o:.0f} % of the other cameras'"
            out.append(f"camera {cam}: {100 * frac[j]:.0f} % of its keypoint detections were rejected by the "
                       f"triangulation{others_pct}, though those kept reproject as well as the others' ({med_rms[j]:.1f} "
                       f"px against {r_o:.1f} px): the detector may lose the person in this view (small, cut off "
                       f"or turned away); if not, check its sync (studiocap keypoints) and calibration (studiocap rig refine)")
    said = None if sync is None else sync.sentence()
    if said:
        out.append(said)
    return out


def write_take_keypoints3d(path: Path, kps: TakeKeypoints, frames: Sequence[int] | None = None) -> Path:
    """``keypoints3d.json`` of the frames (default all gathered): the 13 joints, world [m],
    with the per-camera RMS reprojection error."""
    rows = []
    for fr in (kps.frames if frames is None else frames):
        i = kps.row(int(fr))
        if i is None:
            continue
        rep = {c: float(v) for c, v in zip(kps.camera_names, kps.reprojection_px[i]) if np.isfinite(v)}
        rows.append(Keypoints3DFrame(int(fr), kps.points[i], kps.point_conf[i], rep))
    return write_keypoints3d(path, KEYPOINT_JOINTS, rows)

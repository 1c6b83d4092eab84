"""A whole simulated studio session: the take, the calibration footage and the truth.

The virtual counterpart of a recording day in the paper's studio (Sect. 4): eight
convergent cameras (:func:`.rig.studio_rig`), each with its own colour response
(:func:`.rig.color_responses`), film

- ``DIR/take/``: the actor (:mod:`.actor`) striking the initialization pose and then
  moving (:mod:`.motion`), rendered in the studio (:class:`toolkit.scene.StudioRenderer`:
  textured backdrop, directional light with cast shadows), through the camera's colour
  response, with sensor noise and 8-bit quantization; plus a clean plate per camera (the
  empty studio, with its own noise). The take's ``rig.toml`` holds the exact geometry
  but no colour transforms, and the take has no masks: silhouettes come from background
  subtraction and colours from calibration, as with real footage;
- ``DIR/calibration/``: a board moved through the volume (:mod:`.boards`), the layout
  ``studiocap calibrate`` reads, with its ``board.toml`` (ChArUco by default); with
  ``board="both"`` also ``DIR/calibration_chessboard/``, a chessboard seen by the same
  cameras;
- ``DIR/truth/`` (FORMATS.md): ``rig.toml`` with each camera's colour transform = the
  inverse of its response, ``body.json`` (true shape), ``poses.json`` (35 parameters
  and 17 joint positions per frame), ``meshes/`` (true surface with the dynamic detail),
  ``meshes_nodetail/`` (same topology, without it) and ``masks/`` (exact silhouettes).

All randomness derives from one seed, split into independent streams (rig, colour
responses, body shape, motion, sensor noise, calibration footage), so changing one
option does not reshuffle the others.
"""

from __future__ import annotations

import os
import time
from collections.abc import Callable
from dataclasses import replace
from pathlib import Path
from typing import Any, NamedTuple

import cv2
import numpy as np

from ingest.take import TakeWriter
from toolkit.body.model import BodyModel, BodyShape, save_body_json, save_poses_json, write_posed_ply
from toolkit.body.skeleton import JOINT_NAMES
from toolkit.camera import Rig, write_rig
from toolkit.checks import check_choice, check_int, check_nonnegative, check_positive, check_progress
from toolkit.scene import StudioRenderer, sensor_image

from .actor import actor_albedo, dynamic_detail, true_shape
from .boards import write_calibration_footage
from .motion import MOTIONS, actor_motion
from .rig import color_responses, invert_color_response, studio_rig

__all__ = ["SessionSummary", "simulate_session"]



class SessionSummary(NamedTuple):
    """What :func:`simulate_session` wrote.

    Attributes
    ----------
    out, take, calibration, truth : pathlib.Path
        The session folder and its three parts.
    frames : int
    cameras : list of str
    init_frames : list of int
    timings_s : dict of str to float
        Wall-clock time per stage [s] (``setup``, ``render``, ``write``, ``calibration``).
    """

    out: Path
    take: Path
    calibration: Path
    truth: Path
    frames: int
    cameras: list[str]
    init_frames: list[int]
    timings_s: dict[str, float]




def _write_mask(path: Path, mask: np.ndarray) -> None:
    if not cv2.imwrite(str(path), mask.astype(np.uint8) * 255, [cv2.IMWRITE_PNG_COMPRESSION, 3]):
        raise OSError(f"{path}: cannot write the mask")


def simulate_session(
    out_dir: str | os.PathLike,
    *,
    n_frames: int = 30,
    size: tuple[int, int] = (512, 512),
    seed: int = 0,
    n_cameras: int = 8,
    fov_deg: float = 52.0,
    distortion: Any = None,
    motion: str = "both",
    fps: float = 25.0,
    init_frames: int = 8,
    resolution: int = 32,
    noise_sigma: float = 2.0,
    color_strength: float = 1.0,
    detail: bool = True,
    calibration_frames: int = 30,
    board: str = "charuco",
    overwrite: bool = False,
    progress: bool | Callable[[str], None] = False,
) -> SessionSummary:
    """Simulate a studio session into ``out_dir`` (``take/``, ``calibration/``, ``truth/``).

    Parameters
    ----------
    out_dir : path
        Created if missing.
    n_frames : int
        Frames of the take, >= 1.
    size : (width, height)
        Image size of every camera [px].
    seed : int
        Seed of every random choice (rig jitter, colour responses, actor, motion, noise,
        board poses).
    n_cameras : int
    fov_deg : float
        Horizontal field of view of the cameras [deg] (sets the focal length).
    distortion : (5,) float, optional
        OpenCV ``k1 k2 p1 p2 k3`` of the cameras (k1 jittered per camera); default that
        of :func:`.rig.studio_rig`.
    motion : {'both', 'walk', 'taichi', 'still'}
        See :func:`.motion.actor_motion`.
    fps : float
        Frame rate [1/s].
    init_frames : int
        Frames of the initialization pose at the start.
    resolution : int
        Body template resolution (see ``toolkit.body.model.BodyModel``).
    noise_sigma : float
        Sensor noise [levels of 0..255].
    color_strength : float
        Scale of the per-camera colour responses (0: all cameras alike, identity).
    detail : bool
        Add the dynamic surface detail (muscle bulge, cloth ripples).
    calibration_frames : int
        Board poses in the calibration footage; 0 writes none.
    board : {'charuco', 'chessboard', 'both'}
        The board of ``calibration/``; 'both' is ChArUco there and a chessboard in
        ``calibration_chessboard/``.
    overwrite : bool
        Replace an existing take in ``out_dir/take``.
    progress : bool or callable
        True prints progress lines to stderr; a callable receives them.

    Returns
    -------
    SessionSummary
    """
    n = check_int(n_frames, name="n_frames", minimum=1)
    seed = check_int(seed, name="seed", minimum=0)
    n_cam = check_int(n_cameras, name="n_cameras", minimum=1)
    w_px, h_px = (int(s) for s in size)
    if w_px < 16 or h_px < 16:
        raise ValueError(f"size must be at least 16x16 px, got {w_px}x{h_px}")
    if motion not in MOTIONS:
        raise ValueError(f"motion must be one of {{{', '.join(map(repr, MOTIONS))}}}, got {motion!r}")
    rate = check_positive(fps, name="fps")
    sigma = check_nonnegative(noise_sigma, name="noise_sigma")
    strength = check_nonnegative(color_strength, name="color_strength")
    n_calib = check_int(calibration_frames, name="calibration_frames", minimum=0)
    check_choice(board, ("charuco", "chessboard", "both"), name="board")
    say = check_progress(progress)
    t0 = time.perf_counter()
    timings = {"setup": 0.0, "render": 0.0, "write": 0.0, "calibration": 0.0}

    streams = np.random.SeedSequence(seed).spawn(6)
    g_rig, g_col, g_shape, g_motion, g_noise, g_calib = (np.random.default_rng(s) for s in streams)
    rig_kw: dict[str, Any] = {} if distortion is None else {"distortion": tuple(float(k) for k in distortion)}
    if "distortion" in rig_kw and len(rig_kw["distortion"]) != 5:
        raise ValueError(f"distortion must have 5 values k1 k2 p1 p2 k3, got {len(rig_kw['distortion'])}")
    rig = studio_rig(n_cameras=n_cam, size=(w_px, h_px), fov_deg=fov_deg, rng=g_rig, **rig_kw)
    A = color_responses(n_cam, strength=strength, rng=g_col)
    model = BodyModel(resolution)
    shape = true_shape(model, rng=g_shape)
    rest = model.rest_pose(shape)
    mo = actor_motion(n, rest, motion=motion, fps=rate, init_frames=init_frames, rng=g_motion)

    out = Path(os.fspath(out_dir))
    take_dir, calib_dir, truth_dir = out / "take", out / "calibration", out / "truth"
    out.mkdir(parents=True, exist_ok=True)
    truth_dir.mkdir(exist_ok=True)
    for sub in ("meshes", "meshes_nodetail"):
        (truth_dir / sub).mkdir(exist_ok=True)
    for c in rig:
        (truth_dir / "masks" / c.name).mkdir(parents=True, exist_ok=True)
    true_rig = Rig(tuple(replace(c, color_transform=invert_color_response(A[i])) for i, c in enumerate(rig)))
    write_rig(true_rig, truth_dir / "rig.toml")
    save_body_json(truth_dir / "body.json", model, shape)

    renderer = StudioRenderer(rig)
    albedo = actor_albedo(model)
    timings["setup"] = time.perf_counter() - t0
    say(f"simulate: {n_cam} cameras {w_px}x{h_px}, {n} frames ({motion}), body of {model.n_vertices} vertices -> {out}")
    joints = np.empty((n, len(JOINT_NAMES), 3))
    with TakeWriter(take_dir, rig, fps=rate, init_frames=mo.init_frames, overwrite=overwrite,
                    metadata={"simulated": True, "seed": seed, "motion": motion}) as writer:
        for i, c in enumerate(rig):
            writer.write_background(c.name, sensor_image(renderer.clean_plate(i), response=A[i], noise_sigma=sigma,
                                                         rng=g_noise))
        for f in range(n):
            pose = mo.poses[f]
            disp = dynamic_detail(model, pose, time_s=f / rate) if detail else np.zeros(model.n_vertices)
            posed = model.evaluate(BodyShape(shape.bone_scales, shape.ffd, disp), pose)
            plain = model.evaluate(shape, pose)
            joints[f] = posed.joints
            t1 = time.perf_counter()
            views = renderer.render(posed.V, posed.F, albedo=albedo, attributes=model.rest_vertices)
            t2 = time.perf_counter()
            for i, (c, v) in enumerate(zip(rig, views)):
                writer.write_image(c.name, f, sensor_image(v.radiance, response=A[i], noise_sigma=sigma, rng=g_noise))
                _write_mask(truth_dir / "masks" / c.name / f"{f:06d}.png", v.mask)
            write_posed_ply(truth_dir / "meshes" / f"{f:06d}.ply", posed, model)
            write_posed_ply(truth_dir / "meshes_nodetail" / f"{f:06d}.ply", plain, model)
            t3 = time.perf_counter()
            timings["render"] += t2 - t1
            timings["write"] += t3 - t2
            if f == n - 1 or (f + 1) % max(1, n // 10) == 0:
                say(f"  frame {f + 1}/{n}: {1000 * (t2 - t1):.0f} ms render, {1000 * (t3 - t2):.0f} ms write")
    save_poses_json(truth_dir / "poses.json", mo.poses, joints)
    if n_calib:
        t4 = time.perf_counter()
        boards = {"charuco": [("charuco", calib_dir)], "chessboard": [("chessboard", calib_dir)],
                  "both": [("charuco", calib_dir), ("chessboard", out / "calibration_chessboard")]}[board]
        for kind, folder in boards:
            say(f"simulate: calibration footage, {n_calib} poses of a {kind} board -> {folder}")
            write_calibration_footage(folder, rig, n_frames=n_calib, board=kind, color_responses=A,
                                      origin_board=True, rng=g_calib)
        timings["calibration"] = time.perf_counter() - t4
    say(f"simulate: done in {time.perf_counter() - t0:.1f} s")
    return SessionSummary(out=out, take=take_dir, calibration=calib_dir, truth=truth_dir, frames=n,
                          cameras=rig.names, init_frames=list(mo.init_frames), timings_s=timings)

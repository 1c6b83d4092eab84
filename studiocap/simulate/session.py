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
from toolkit.body.model import write_poses_json
from toolkit.body.skeleton import JOINT_NAMES
from toolkit.camera import Camera, Rig, look_at
from toolkit.fileio import png_params
from toolkit.rig_file import write_rig
from toolkit.checks import check_choice, check_fps, check_int, check_nonnegative, check_positive, check_progress
from toolkit.scene import StudioRenderer, sensor_image

from .actors import ACTORS, make_actor
from .boards import write_calibration_footage
from .motion import MOTIONS, actor_motion
from .rig import color_responses, invert_color_response, studio_rig

__all__ = ["SessionSummary", "simulate_session", "hidden_rig"]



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




def _write_json(path: Path, doc: dict) -> None:
    import json

    path.write_text(json.dumps(doc, indent=1, allow_nan=False) + "\n")


def _write_image(path: Path, rgb: np.ndarray) -> None:
    if not cv2.imwrite(str(path), np.ascontiguousarray(rgb[:, :, ::-1]), png_params()):
        raise OSError(f"{path}: cannot write the image")


def _write_mask(path: Path, mask: np.ndarray) -> None:
    if not cv2.imwrite(str(path), mask.astype(np.uint8) * 255, [cv2.IMWRITE_PNG_COMPRESSION, 3]):
        raise OSError(f"{path}: cannot write the mask")


def hidden_rig(rig: Rig, n_hidden: int = 1, *, height_m: float = 1.75, target: Any = (0.0, 0.0, 0.95)) -> Rig:
    """Cameras that no take contains, for evaluation in views the fit never saw.

    Hidden camera ``h{k}`` stands half-way (in angle and distance from the vertical axis)
    between input cameras ``2k`` and ``2k + 1`` of ``rig``, ``height_m`` above the floor,
    looking at ``target``, with the size, focal length and distortion of camera ``2k``.

    Parameters
    ----------
    rig : Rig
        The input cameras (at least 2).
    n_hidden : int
        Number of hidden cameras, 1 to ``len(rig) // 2``.
    height_m : float
        [m].
    target : (3,) float
        [m].

    Returns
    -------
    Rig
    """
    if not isinstance(rig, Rig):
        raise TypeError(f"rig must be a Rig, got {type(rig).__name__}")
    k_max = len(rig) // 2
    n = check_int(n_hidden, name="n_hidden", minimum=1, maximum=max(k_max, 1))
    if n > k_max:
        raise ValueError(f"n_hidden must be at most len(rig) // 2 = {k_max}, got {n}")
    cams: list[Camera] = []
    for k in range(n):
        a, b = rig[2 * k].centre, rig[2 * k + 1].centre
        ang = 0.5 * (np.arctan2(a[1], a[0]) + np.arctan2(b[1], b[0]))
        if abs(np.arctan2(a[1], a[0]) - np.arctan2(b[1], b[0])) > np.pi:
            ang += np.pi
        r = 0.5 * (np.hypot(a[0], a[1]) + np.hypot(b[0], b[1]))
        eye = np.array([r * np.cos(ang), r * np.sin(ang), check_positive(height_m, name="height_m")])
        ref = rig[2 * k]
        cams.append(look_at(f"h{k}", eye, np.asarray(target, dtype=float), size=ref.size,
                            focal_px=float(ref.K[0, 0]), dist=np.asarray(ref.dist, dtype=float)))
    return Rig(cameras=tuple(cams))


def simulate_session(out_dir: str | os.PathLike, *, overwrite: bool = False, **options: Any) -> SessionSummary:
    """Simulate a studio session into ``out_dir``: see :func:`_simulate_session` for the options.

    An existing session in ``out_dir`` is refused before anything is written, unless
    ``overwrite``: then the new session is written into a hidden sibling folder and
    swapped in whole (:class:`toolkit.fileio.replace_folder`), so no file of the old
    session (e.g. of a camera it had more) survives, and a failure leaves the old one as
    it was. A folder holding anything but a session is never replaced. The session is
    locked while it is written (:class:`toolkit.fileio.OutputLock`).
    """
    from toolkit.fileio import OutputLock, replace_folder

    out = Path(os.fspath(out_dir))
    with OutputLock(out, what="session"):
        entries = [p.name for p in out.iterdir()] if out.is_dir() else []
        session = [n for n in entries if n in _SESSION_PARTS]
        if session and not overwrite:
            raise ValueError(f"{out}: a simulated session already exists there (replace it with --overwrite)")
        if entries and not session:
            raise ValueError(f"{out}: the folder is not empty and holds no simulated session; not writing into it")
        if not entries:
            return _simulate_session(out, **options)
        swap = replace_folder(out)
        try:
            s = _simulate_session(swap.staging, **options)
        except BaseException:
            swap.abort()
            raise
        swap.commit()
        return s._replace(out=out, take=out / s.take.name, calibration=out / s.calibration.name, truth=out / s.truth.name)


#: What a folder holding a simulated session has (one of them is enough).
_SESSION_PARTS = ("take", "truth", "calibration", "calibration_chessboard")
#: Frames in which every camera sees the board in the calibration footage, where the frames
#: allow (:func:`studiocap.simulate.boards.board_poses`): ``calibrate`` needs 3 per camera.
CALIBRATION_MIN_VIEWS = 4


def _simulate_session(
    out_dir: str | os.PathLike,
    *,
    n_frames: int = 30,
    size: tuple[int, int] = (512, 512),
    seed: int = 0,
    n_cameras: int = 8,
    fov_deg: float = 52.0,
    distortion: Any = None,
    motion: str = "both",
    actor: str = "base-mesh",
    hidden_cameras: int = 1,
    fps: float = 25.0,
    init_frames: int = 8,
    resolution: int = 32,
    noise_sigma: float = 2.0,
    color_strength: float = 1.0,
    detail: bool = True,
    calibration_frames: int = 30,
    board: str = "charuco",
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
    motion : {'both', 'walk', 'taichi', 'squat', 'still'}
        See :func:`.motion.actor_motion`.
    actor : {'base-mesh', 'template'}, default 'base-mesh'
        Who is filmed (:mod:`.actors`): the independent rigged mesh of
        ``../shared/data/actors`` (or ``$STUDIOCAP_ACTORS_DIR``; an ``OSError`` naming
        the file where it is absent; ``truth/body.json`` is then absent and
        ``truth/actor.json`` describes it), or the body model's own template (an
        identity test: the fit can represent it exactly; needs no data).
    hidden_cameras : int
        Cameras of ``truth/hidden/`` (:func:`hidden_rig`): images (true colours, no
        noise) and exact masks in views that the take does not contain; at most half
        the input cameras (fewer where the rig has fewer).
    fps : float
        Frame rate [1/s].
    init_frames : int
        Frames of the initialization pose at the start.
    resolution : int
        Body template resolution of the ``template`` actor (``toolkit.body.model.BodyModel``).
    noise_sigma : float
        Sensor noise [levels of 0..255].
    color_strength : float
        Scale of the per-camera colour responses (0: all cameras alike, identity).
    detail : bool
        Add the dynamic surface detail (muscle bulge, cloth ripples).
    calibration_frames : int
        Board poses in the calibration footage; 0 writes none. Frames are re-aimed at a
        camera that would see the board in fewer than :data:`CALIBRATION_MIN_VIEWS` of them.
    board : {'charuco', 'chessboard', 'both'}
        The board of ``calibration/``; 'both' is ChArUco there and a chessboard in
        ``calibration_chessboard/``.
    progress : bool or callable
        True prints progress lines to stderr; a callable receives them.

    Returns
    -------
    SessionSummary
    """
    n = check_int(n_frames, name="n_frames", minimum=1)
    seed = check_int(seed, name="seed", minimum=0)
    n_cam = check_int(n_cameras, name="n_cameras", minimum=1)
    from ingest.sources import check_image_size

    w_px, h_px = check_image_size(size)  # bounded before anything is allocated
    if w_px < 16 or h_px < 16:
        raise ValueError(f"size must be at least 16x16 px, got {w_px}x{h_px}")
    if not 1.0 <= float(fov_deg) <= 150.0:
        raise ValueError(f"fov_deg must lie in [1, 150] degrees (a pinhole camera sees less than 180), got {fov_deg!r}")
    if motion not in MOTIONS:
        raise ValueError(f"motion must be one of {{{', '.join(map(repr, MOTIONS))}}}, got {motion!r}")
    rate = check_fps(fps, name="fps")
    sigma = check_nonnegative(noise_sigma, name="noise_sigma")
    strength = check_nonnegative(color_strength, name="color_strength")
    n_calib = check_int(calibration_frames, name="calibration_frames", minimum=0)
    check_choice(board, ("charuco", "chessboard", "both"), name="board")
    check_choice(actor, ACTORS, name="actor")
    from toolkit.body.template import MAX_RESOLUTION, MIN_RESOLUTION

    # checked for every actor (the base-mesh actor has no template): refused, never ignored
    check_int(resolution, name="resolution", minimum=MIN_RESOLUTION, maximum=MAX_RESOLUTION)
    n_hidden = min(check_int(hidden_cameras, name="hidden_cameras", minimum=0), n_cam // 2)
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
    who = make_actor(actor, resolution=resolution, rng=g_shape)
    rest = who.rest_pose()
    mo = actor_motion(n, rest, motion=motion, fps=rate, init_frames=init_frames, leg_lengths_m=who.leg_lengths_m,
                      rng=g_motion)
    hidden = hidden_rig(rig, n_hidden) if n_hidden else ()

    out = Path(os.fspath(out_dir))
    take_dir, calib_dir, truth_dir = out / "take", out / "calibration", out / "truth"
    out.mkdir(parents=True, exist_ok=True)
    truth_dir.mkdir(exist_ok=True)
    for sub in ("meshes", "meshes_nodetail"):
        (truth_dir / sub).mkdir(exist_ok=True)
    for c in rig:
        (truth_dir / "masks" / c.name).mkdir(parents=True, exist_ok=True)
    for c in hidden:
        for sub in ("images", "masks"):
            (truth_dir / "hidden" / sub / c.name).mkdir(parents=True, exist_ok=True)
    true_rig = Rig(tuple(replace(c, color_transform=invert_color_response(A[i])) for i, c in enumerate(rig)))
    write_rig(true_rig, truth_dir / "rig.toml")
    if n_hidden:
        write_rig(hidden, truth_dir / "hidden" / "rig.toml")
    stale = truth_dir / "body.json"
    if actor != "template" and stale.is_file():
        stale.unlink()  # an earlier session of the template actor in the same folder
    who.write_truth(truth_dir)
    _write_json(truth_dir / "actor.json", {"format": "studiocap-actor/1", **who.description(), "seed": seed,
                                           "motion": motion})

    renderer = StudioRenderer(rig)
    hidden_renderer = StudioRenderer(hidden) if n_hidden else None
    timings["setup"] = time.perf_counter() - t0
    say(f"simulate: {n_cam} cameras {w_px}x{h_px} (+{len(hidden)} hidden), {n} frames ({motion}), "
        f"{actor} actor of {who.n_vertices} vertices -> {out}")
    joints = np.empty((n, len(JOINT_NAMES), 3))
    with TakeWriter(take_dir, rig, fps=rate, init_frames=mo.init_frames,
                    metadata={"simulated": True, "seed": seed, "motion": motion, "actor": actor}) as writer:
        for i, c in enumerate(rig):
            writer.write_background(c.name, sensor_image(renderer.clean_plate(i), response=A[i], noise_sigma=sigma,
                                                         rng=g_noise))
        for f in range(n):
            fr = who.frame(mo.poses[f], time_s=f / rate, detail=detail)
            joints[f] = fr.joints
            t1 = time.perf_counter()
            views = renderer.render(fr.V, who.F, albedo=who.albedo, attributes=who.rest_points)
            hidden_views = [] if hidden_renderer is None else \
                hidden_renderer.render(fr.V, who.F, albedo=who.albedo, attributes=who.rest_points)
            t2 = time.perf_counter()
            for i, (c, v) in enumerate(zip(rig, views)):
                writer.write_image(c.name, f, sensor_image(v.radiance, response=A[i], noise_sigma=sigma, rng=g_noise))
                _write_mask(truth_dir / "masks" / c.name / f"{f:06d}.png", v.mask)
            for c, v in zip(hidden, hidden_views):
                _write_image(truth_dir / "hidden" / "images" / c.name / f"{f:06d}.png",
                             sensor_image(v.radiance, noise_sigma=0.0))
                _write_mask(truth_dir / "hidden" / "masks" / c.name / f"{f:06d}.png", v.mask)
            who.write_mesh(truth_dir / "meshes" / f"{f:06d}.ply", fr.V)
            who.write_mesh(truth_dir / "meshes_nodetail" / f"{f:06d}.ply", fr.V_nodetail)
            t3 = time.perf_counter()
            timings["render"] += t2 - t1
            timings["write"] += t3 - t2
            if f == n - 1 or (f + 1) % max(1, n // 10) == 0:
                say(f"  frame {f + 1}/{n}: {1000 * (t2 - t1):.0f} ms render, {1000 * (t3 - t2):.0f} ms write")
    write_poses_json(truth_dir / "poses.json", mo.poses, joints)
    if n_calib:
        t4 = time.perf_counter()
        boards = {"charuco": [("charuco", calib_dir)], "chessboard": [("chessboard", calib_dir)],
                  "both": [("charuco", calib_dir), ("chessboard", out / "calibration_chessboard")]}[board]
        for kind, folder in boards:
            say(f"simulate: calibration footage, {n_calib} poses of a {kind} board -> {folder}")
            write_calibration_footage(folder, rig, n_frames=n_calib, board=kind, color_responses=A,
                                      origin_board=True, min_views=CALIBRATION_MIN_VIEWS, rng=g_calib)
        timings["calibration"] = time.perf_counter() - t4
    say(f"simulate: done in {time.perf_counter() - t0:.1f} s")
    return SessionSummary(out=out, take=take_dir, calibration=calib_dir, truth=truth_dir, frames=n,
                          cameras=rig.names, init_frames=list(mo.init_frames), timings_s=timings)

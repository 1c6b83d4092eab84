"""Simulated calibration footage: a printed board moved through the studio, seen by a rig.

Rendered exactly by ray casting: for each pixel the undistorted ray
(``Camera.rays(Camera.pixel_grid())``) is intersected with the board plane, the
printed card (``calib.boards.board_texture``: OpenCV's ChArUco image or a drawn
chessboard, with a colour chart) is looked up with bilinear sampling from a
pre-filtered pyramid level matched to the pixel footprint (anti-aliasing), over a
lightly textured studio background; then the camera's colour response
(``toolkit.camera.apply_affine_color``), a slight blur, sensor noise and 8-bit
quantization. Cameras are rendered in parallel threads, each with its own random
stream spawned from ``rng``, so the footage does not depend on the number of workers.
"""

from __future__ import annotations

import os
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path
from typing import Any, NamedTuple

import cv2
import numpy as np

from calib.boards import Board, ColorChart, board_texture, write_board
from toolkit.camera import Camera, Rig, apply_affine_color
from toolkit.fileio import png_params
from toolkit.checks import (
    check_array,
    check_choice,
    check_int,
    check_nonnegative,
    check_rng,
)

__all__ = ["CalibrationFootage", "MIN_SQUARE_PX", "board_poses", "board_views", "default_board", "render_board_view",
           "write_calibration_footage"]


class CalibrationFootage(NamedTuple):
    """What :func:`write_calibration_footage` rendered.

    Attributes
    ----------
    board : Board
        The board (also written to ``out_dir/board.toml``).
    poses : (n_frames, 4, 4) float64
        Board -> world transforms: ``X_world = T[:3, :3] @ X_board + T[:3, 3]`` [m].
    on_floor : (n_frames,) bool
        Frames where the board lies flat on the floor (printed side up).
    cameras : list of str
        Camera folder names, in rig order.
    visible : (n_cameras, n_frames) bool
        Whether some of the printed side is in view of the camera.
    """

    board: Board
    poses: np.ndarray
    on_floor: np.ndarray
    cameras: list[str]
    visible: np.ndarray


def default_board(kind: str = "charuco", *, image_width: int = 1004) -> Board:
    """The studio's board: 7 x 5 squares (ChArUco) or 8 x 5 (chessboard) with a 12 x 2
    colour chart below the pattern.

    The chessboard has an even number of squares along x so that it is not symmetric
    under a half turn: corner 0 is then the same physical corner in every camera.

    Square size 0.11 m at 1004 px wide images (about 28 px at 4 m), scaled up for
    smaller images so a square keeps about the same size in pixels.
    """
    check_choice(kind, ("charuco", "chessboard"), name="board")
    w = check_int(image_width, name="image_width", minimum=16)
    s = 0.11 * max(1.0, 1004 / w) ** 0.75
    gap = 0.1 * s
    patch = (7 * s - 11 * gap) / 12
    chart = ColorChart(origin_m=(0.0, 5 * s + 0.3 * s), patch_m=patch, gap_m=gap, columns=12, rows=2)
    if kind == "charuco":
        return Board("charuco", 7, 5, s, 0.75 * s, "DICT_4X4_50", chart=chart)
    return Board("chessboard", 8, 5, s, chart=chart)


def _card_rect(board: Board) -> tuple[float, float, float, float]:
    x0, y0 = 0.0, 0.0
    x1, y1 = board.extent_m
    if board.chart is not None:
        cw, ch = board.chart.extent_m
        ox, oy = board.chart.origin_m
        x0, y0, x1, y1 = min(x0, ox), min(y0, oy), max(x1, ox + cw), max(y1, oy + ch)
    return x0, y0, x1, y1


def _frame_from_facing(centre: np.ndarray, facing: np.ndarray, spin: float, board: Board) -> np.ndarray:
    """Board -> world transform with the printed side facing ``facing`` (unit, world)."""
    ez = -facing / np.linalg.norm(facing)
    ref = np.array([0.0, 0.0, 1.0]) if abs(ez[2]) < 0.9 else np.array([1.0, 0.0, 0.0])
    ex = np.cross(ref, ez)
    ex /= np.linalg.norm(ex)
    ey = np.cross(ez, ex)
    c, s = np.cos(spin), np.sin(spin)
    ex, ey = c * ex + s * ey, -s * ex + c * ey
    R = np.stack([ex, ey, ez], axis=1)
    x0, y0, x1, y1 = _card_rect(board)
    mid = np.array([(x0 + x1) / 2, (y0 + y1) / 2, 0.0])
    T = np.eye(4)
    T[:3, :3] = R
    T[:3, 3] = centre - R @ mid
    return T


def board_poses(
    rig: Rig,
    board: Board,
    n_frames: int,
    *,
    floor_fraction: float = 0.15,
    close_fraction: float = 0.35,
    volume_m: tuple[float, float, float] = (4.0, 4.0, 3.0),
    origin_board: bool = False,
    min_views: int = 0,
    rng: np.random.Generator | int | None = 0,
) -> tuple[np.ndarray, np.ndarray]:
    """Board poses moved through the studio at varied tilts, some lying on the floor.

    With ``origin_board`` (and ``floor_fraction`` > 0) frame 0 is the board laid on the
    floor at the world origin, as a studio marks its world frame: origin corner at
    (0, 0, 0), board x along world +X, printed side up. Calibrating with
    ``world=("board", 0)`` (``studiocap calibrate --floor-frame 0``) then recovers the
    simulation's world frame.

    Three kinds of frames, interleaved:

    - in the volume: the centre uniform in the central 80 % of the ``volume_m`` box
      (x, y centred on the origin, z from 0.3 m), facing a random camera of the rig
      turned by up to +-40 deg in azimuth and +-25 deg in elevation, so neighbouring
      cameras share views and boards near the edges are partly out of some views;
    - close to a camera (``close_fraction``): 1.6 to 2.8 m in front of a random camera
      on the ray through a random pixel (up to 10 % beyond the image border, so some
      views are partial), tilted by up to +-50 deg: these fill the image and pin down
      the intrinsics, as an operator walking the board up to each camera does;
    - on the floor (``floor_fraction``): flat at z = 0, printed side up, anywhere in the
      central 3 x 3 m.

    Every pose is spun in its plane at random (by up to +-35 deg when standing).

    With ``min_views`` > 0, a camera that would see the board in fewer than ``min_views``
    frames (:func:`board_views`; the cameras far from most boards, with few of them
    facing it) gets frames re-aimed at it: boards held 2.2 to 3.4 m in front of it,
    replacing the least seen frames no other camera needs (never a floor frame), as long
    as such frames remain. Where every camera sees the board in ``min_views`` frames the
    poses are those drawn without it, and ``rng`` is left as it would be without it.

    Returns
    -------
    poses : (n_frames, 4, 4) float64
        Board -> world.
    on_floor : (n_frames,) bool
    """
    n = check_int(n_frames, name="n_frames", minimum=1)
    min_views = check_int(min_views, name="min_views", minimum=0)
    gen = check_rng(rng)
    centres = np.array([c.centre for c in rig])
    n_floor = int(round(check_nonnegative(floor_fraction, name="floor_fraction") * n))
    n_close = int(round(check_nonnegative(close_fraction, name="close_fraction") * n))
    if n_floor + n_close > n:
        raise ValueError(f"floor_fraction + close_fraction must be <= 1, got {floor_fraction} + {close_fraction}")
    kind = np.zeros(n, dtype=np.int8)  # 0 volume, 1 close, 2 floor
    if n_floor:
        kind[np.linspace(0, n - 1, n_floor).round().astype(int)] = 2
    free = np.flatnonzero(kind == 0)
    if n_close:
        kind[free[np.linspace(0, len(free) - 1, n_close).round().astype(int) if len(free) > 1 else [0]]] = 1
    poses = np.empty((n, 4, 4))
    vx, vy, vz = volume_m
    for f in range(n):
        if f == 0 and kind[f] == 2 and origin_board:
            # board -> world: x -> +X, y -> -Y, z -> -Z (printed side, board -z, faces up)
            poses[f] = np.diag([1.0, -1.0, -1.0, 1.0])
            continue
        if kind[f] == 2:
            centre = np.array([gen.uniform(-1.5, 1.5), gen.uniform(-1.5, 1.5), 0.0])
            poses[f] = _frame_from_facing(centre, np.array([0.0, 0.0, 1.0]), gen.uniform(-np.pi, np.pi), board)
            continue
        if kind[f] == 1:
            poses[f] = _pose_before_camera(rig[int(gen.integers(len(rig)))], board, gen)
            continue
        centre = np.array([gen.uniform(-0.4, 0.4) * vx, gen.uniform(-0.4, 0.4) * vy, gen.uniform(0.3, 0.8 * vz)])
        cam_c = centres[gen.integers(len(centres))]
        d = cam_c - centre
        az = np.arctan2(d[1], d[0]) + np.radians(gen.uniform(-40, 40))
        el = np.arctan2(d[2], np.hypot(d[0], d[1])) + np.radians(gen.uniform(-25, 25))
        facing = np.array([np.cos(el) * np.cos(az), np.cos(el) * np.sin(az), np.sin(el)])
        poses[f] = _frame_from_facing(centre, facing, np.radians(gen.uniform(-35, 35)), board)
    if min_views:
        poses = _aim_at_short_cameras(rig, board, poses, kind != 2, min_views=min_views, gen=gen)
    return poses, kind == 2


def _pose_before_camera(cam: Camera, board: Board, gen: np.random.Generator, *,
                        distance_m: tuple[float, float] = (1.6, 2.8), border: float = 0.1,
                        tilt_deg: float = 50.0) -> np.ndarray:
    """Board -> world of a board held in front of ``cam``: on the ray through a random pixel
    (up to ``border`` of the image beyond its edges; negative: within the central part),
    ``distance_m`` from the camera and at least 0.4 m above the floor where 20 tries allow,
    facing the camera tilted by up to ``tilt_deg``, spun in its plane by up to +-35 deg."""
    for _ in range(20):
        uv = np.array([[gen.uniform(-border, 1 + border) * cam.width, gen.uniform(-border, 1 + border) * cam.height]])
        ray = cam.rays(uv)[1][0]
        centre = cam.centre + gen.uniform(*distance_m) * ray
        if centre[2] > 0.4:
            break
    d = cam.centre - centre
    d /= np.linalg.norm(d)
    tilt_axis = np.cross(d, gen.normal(size=3))
    tilt_axis /= np.linalg.norm(tilt_axis)
    ang = np.radians(gen.uniform(-tilt_deg, tilt_deg))
    facing = d * np.cos(ang) + np.cross(tilt_axis, d) * np.sin(ang)
    return _frame_from_facing(centre, facing, np.radians(gen.uniform(-35, 35)), board)


#: The smallest side [px] of a projected board square (its Jacobian's smaller singular
#: value) at which :func:`board_views` counts a view: ChArUco markers must be decoded
#: (4 x 4 bits and a border in 0.75 of a square), chessboard corners only found. Measured
#: on the simulated footage at 384 and 512 px: below about 9 px (ChArUco) and 6 px
#: (chessboard) the detector finds almost no board, above about 12 and 9 px almost every one.
MIN_SQUARE_PX = {"charuco": 11.0, "chessboard": 8.0}


def board_views(rig: Rig, board: Board, poses: Any) -> np.ndarray:
    """The views in which a board detector can be expected to find the board.

    A view counts when the printed side faces the camera, every inner corner lies in
    front of it, at least half of them (ChArUco, found in part) or all of them
    (chessboard) project into the image, and the median projected square is at least
    :data:`MIN_SQUARE_PX` on its shorter side (the smaller singular value of its two edge
    vectors: an oblique square is as small as it is thin). A geometric estimate: on the
    simulated footage (ChArUco at 384 and 512 px, chessboard at 512 px) it agrees with
    the detector in 96 to 97 % of the views.

    Parameters
    ----------
    rig : Rig
    board : Board
    poses : (n_frames, 4, 4) float
        Board -> world.

    Returns
    -------
    (n_cameras, n_frames) bool
    """
    T = check_array(poses, name="poses", shape=(None, 4, 4))
    cols, rows = board.pattern_size
    X = np.einsum("fij,kj->fki", T[:, :3, :3], board.corner_points()) + T[:, None, :3, 3]  # (f, k, 3) world
    out = np.zeros((len(rig), len(T)), dtype=bool)
    need = board.n_corners if board.type == "chessboard" else (board.n_corners + 1) // 2
    for c, cam in enumerate(rig):
        front = np.einsum("fi,fi->f", T[:, :3, 3] - cam.centre, T[:, :3, 2]) > 0
        ahead = (cam.depth(X.reshape(-1, 3)) > 0).reshape(len(T), board.n_corners).all(axis=1)
        ok = front & ahead
        if not ok.any():
            continue
        uv = cam.project(X[ok].reshape(-1, 3)).reshape(-1, rows, cols, 2)
        inside = ((uv[..., 0] >= 0) & (uv[..., 0] <= cam.width - 1) & (uv[..., 1] >= 0)
                  & (uv[..., 1] <= cam.height - 1)).reshape(len(uv), -1).sum(axis=1)
        J = np.stack([np.diff(uv, axis=2)[:, :-1], np.diff(uv, axis=1)[:, :, :-1]], axis=-1)
        side = np.median(np.linalg.svd(J, compute_uv=False)[..., -1].reshape(len(uv), -1), axis=1)
        out[c, ok] = (inside >= need) & (side >= MIN_SQUARE_PX[board.type])
    return out


def _aim_at_short_cameras(rig: Rig, board: Board, poses: np.ndarray, movable: np.ndarray, *, min_views: int,
                          gen: np.random.Generator) -> np.ndarray:
    """``poses`` with frames re-aimed until every camera has ``min_views`` :func:`board_views`
    where possible: the least seen frame that no camera needs (each camera seeing it keeps
    ``min_views`` without it) among ``movable`` ones becomes a board held 2.2 to 3.4 m in
    front of the camera shortest of views, the one of 30 draws that most cameras see. The
    draws come from a child of ``gen`` (``Generator.spawn``): ``gen``'s own stream, and so
    what is drawn from it afterwards, is the same whether or not a frame was re-aimed."""
    views = board_views(rig, board, poses)
    if views.sum(axis=1).min() >= min_views:
        return poses
    poses = poses.copy()
    child = gen.spawn(1)[0]
    given_up: set[int] = set()
    while True:
        counts = views.sum(axis=1)
        short = [int(c) for c in np.argsort(counts, kind="stable") if counts[c] < min_views and c not in given_up]
        if not short:
            return poses
        c = short[0]
        spare = [f for f in np.flatnonzero(movable & ~views[c]) if np.all(counts[views[:, f]] > min_views)]
        best = None
        for _ in range(30 if spare else 0):
            T = _pose_before_camera(rig[c], board, child, distance_m=(2.2, 3.4), border=-0.2, tilt_deg=40.0)
            seen = board_views(rig, board, T[None])[:, 0]
            if seen[c] and (best is None or seen.sum() > best[1].sum()):
                best = (T, seen)
        if best is None:
            given_up.add(c)
            continue
        f = min(spare, key=lambda f: int(views[:, f].sum()))
        poses[f], views[:, f] = best


def _background(cam: Camera, gen: np.random.Generator) -> np.ndarray:
    """A plain studio backdrop with soft, low-contrast texture, ``(h, w, 3)`` float32."""
    w, h = cam.size
    low = gen.normal(0.0, 1.0, (max(2, h // 48), max(2, w // 48), 4)).astype(np.float32)
    smooth = cv2.resize(low, (w, h), interpolation=cv2.INTER_CUBIC)
    base = np.array([118.0, 112.0, 104.0], dtype=np.float32)
    return base + 10.0 * smooth[:, :, :1] + 3.0 * smooth[:, :, 1:]


class _Texture(NamedTuple):
    levels: list[np.ndarray]  # RGBA float32, premultiplied alpha, level L at px_per_m / 2**L
    origin_m: tuple[float, float]
    px_per_m: float


def _texture_pyramid(board: Board, px_per_square: int) -> _Texture:
    tex = board_texture(board, px_per_square=px_per_square)
    rgba = tex.image.astype(np.float32)
    rgba[:, :, :3] *= rgba[:, :, 3:4] / 255.0
    levels = [rgba]
    while min(levels[-1].shape[:2]) > 16:
        levels.append(cv2.pyrDown(levels[-1]))
    return _Texture(levels=levels, origin_m=tex.origin_m, px_per_m=tex.px_per_m)


def render_board_view(
    cam: Camera,
    pose: np.ndarray,
    texture: Any,
    background: np.ndarray,
    *,
    rays: np.ndarray | None = None,
    back_rgb: float = 80.0,
) -> tuple[np.ndarray, bool, tuple[int, int, int, int]]:
    """The true scene colour seen by ``cam``: the board at ``pose`` over ``background``.

    Parameters
    ----------
    cam : Camera
    pose : (4, 4) float
        Board -> world.
    texture : the pre-filtered card pyramid (internal ``_Texture``).
    background : (h, w, 3) float32
        The empty studio as this camera sees it.
    rays : (h, w, 3) float32, optional
        World ray directions of the pixels (``Camera.rays(Camera.pixel_grid())``),
        precomputed by the caller when rendering many frames.

    Returns
    -------
    image : (h, w, 3) float32
        Scene colour (0..255 scale), before the camera's response.
    printed_side_visible : bool
    box : (u0, v0, u1, v1) int
        The pixels that may differ from ``background`` (half-open; empty if none).
    """
    w, h = cam.size
    if rays is None:
        rays = cam.rays(cam.pixel_grid())[1].reshape(h, w, 3).astype(np.float32)
    out = background.copy()
    R, t = pose[:3, :3], pose[:3, 3]
    n = R[:, 2]
    C = cam.centre
    x0, y0, x1, y1 = texture.origin_m[0], texture.origin_m[1], None, None
    lv0 = texture.levels[0]
    x1 = x0 + lv0.shape[1] / texture.px_per_m
    y1 = y0 + lv0.shape[0] / texture.px_per_m
    corners = np.array([[x0, y0, 0], [x1, y0, 0], [x1, y1, 0], [x0, y1, 0]]) @ R.T + t
    depth = cam.depth(corners)
    if np.all(depth <= 0):
        return out, False, (0, 0, 0, 0)
    if np.all(depth > 0):
        edge = np.concatenate([corners[k] + np.linspace(0, 1, 9)[:, None] * (corners[(k + 1) % 4] - corners[k]) for k in range(4)])
        uv = cam.project(edge)
        u0, v0 = np.floor(uv.min(axis=0)).astype(int) - 2
        u1, v1 = np.ceil(uv.max(axis=0)).astype(int) + 3
        u0, v0, u1, v1 = max(u0, 0), max(v0, 0), min(u1, w), min(v1, h)
        if u0 >= u1 or v0 >= v1:
            return out, False, (0, 0, 0, 0)
    else:
        u0, v0, u1, v1 = 0, 0, w, h
    d = rays[v0:v1, u0:u1]
    denom = d @ n
    dist_plane = float((t - C) @ n)
    with np.errstate(divide="ignore", invalid="ignore"):
        s = dist_plane / denom
    P = C + s[..., None] * d - t
    bx = P @ R[:, 0]
    by = P @ R[:, 1]
    hit = (s > 0) & np.isfinite(s)
    # The printed side faces -z_board: seen when the ray runs along +z_board.
    front = dist_plane > 0
    # Pyramid level from the pixel footprint on the board at the card's centre.
    centre_w = (corners[0] + corners[2]) / 2
    depth_c = max(float(cam.depth(centre_w[None])[0]), 1e-6)
    view = centre_w - C
    cos_t = abs(float(view @ n)) / np.linalg.norm(view)
    footprint = depth_c / cam.K[0, 0] / max(cos_t, 0.2) ** 0.5
    level = int(np.clip(np.floor(np.log2(max(texture.px_per_m * footprint, 1.0))), 0, len(texture.levels) - 1))
    tex = texture.levels[level]
    # cv2.pyrDown centres pixel u of a level on pixel 2u of the level below, so a
    # level-0 pixel index x is at index x / 2**level.
    ppm, scale = texture.px_per_m, 0.5**level
    mapx = np.where(hit, ((bx - texture.origin_m[0]) * ppm - 0.5) * scale, -10).astype(np.float32)
    mapy = np.where(hit, ((by - texture.origin_m[1]) * ppm - 0.5) * scale, -10).astype(np.float32)
    if not front:
        tex = np.zeros_like(tex)
        tex[:, :, 3] = 255
        tex[:, :, :3] = back_rgb
    sample = cv2.remap(tex, mapx, mapy, interpolation=cv2.INTER_LINEAR, borderMode=cv2.BORDER_CONSTANT, borderValue=0)
    alpha = sample[:, :, 3:4] / 255.0
    region = out[v0:v1, u0:u1]
    out[v0:v1, u0:u1] = sample[:, :, :3] + (1.0 - alpha) * region
    return out, bool(front and np.any(alpha > 0.5)), (int(u0), int(v0), int(u1), int(v1))


def _render_camera(job: dict[str, Any]) -> np.ndarray:
    cam: Camera = job["camera"]
    gen = np.random.default_rng(job["seed"])
    texture = _texture_pyramid(job["board"], job["px_per_square"])
    w, h = cam.size
    rays = cam.rays(cam.pixel_grid())[1].reshape(h, w, 3).astype(np.float32)
    bg = _background(cam, gen)
    folder = Path(job["folder"])
    folder.mkdir(parents=True, exist_ok=True)
    A = job["color_response"]
    if A is None:
        A = np.hstack([np.eye(3), np.zeros((3, 1))])
    blur = job["blur_sigma"]

    def respond(scene: np.ndarray) -> np.ndarray:
        img = apply_affine_color(scene, A)
        return cv2.GaussianBlur(img, (0, 0), blur) if blur > 0 else img

    # Colour response and blur are per pixel or local, so the static backdrop is
    # processed once and each frame only redoes the board's box (grown by the blur
    # kernel's reach): the same pixels as processing the whole frame, 10x faster.
    bg_cam = respond(bg)
    reach = 2 * (int(np.ceil(3 * blur)) + 1)
    # Sensor noise: fresh Gaussian values per frame would dominate the cost, so each
    # frame takes a window at a random offset into a long per-camera noise stream.
    size = h * w * 3
    extra = 1 << 18
    sigma = job["noise_sigma"]
    stream = None
    if sigma > 0:
        stream = np.round(sigma * gen.standard_normal(size + extra, dtype=np.float32)).astype(np.int16)
    visible = np.zeros(len(job["poses"]), dtype=bool)
    params = png_params(huffman=True)  # sensor noise leaves LZ77 no repeats to find
    for f, pose in enumerate(job["poses"]):
        scene, visible[f], (u0, v0, u1, v1) = render_board_view(cam, pose, texture, bg, rays=rays)
        img = bg_cam.copy()
        if u1 > u0 and v1 > v0:
            a0, b0, a1, b1 = max(u0 - reach, 0), max(v0 - reach, 0), min(u1 + reach, w), min(v1 + reach, h)
            crop = respond(scene[b0:b1, a0:a1])
            c0, d0 = max(u0 - reach // 2, 0), max(v0 - reach // 2, 0)
            c1, d1 = min(u1 + reach // 2, w), min(v1 + reach // 2, h)
            img[d0:d1, c0:c1] = crop[d0 - b0 : d1 - b0, c0 - a0 : c1 - a0]
        if stream is not None:
            k = int(gen.integers(0, extra))
            img = cv2.add(img, stream[k : k + size].reshape(h, w, 3), dtype=cv2.CV_8U)
        if job["inverted"]:
            img = 255 - img
        cv2.imwrite(str(folder / f"{f:06d}.png"), cv2.cvtColor(img, cv2.COLOR_RGB2BGR), params)
    return visible


def write_calibration_footage(
    out_dir: str | os.PathLike,
    rig: Rig,
    *,
    n_frames: int = 60,
    board: str | Board = "charuco",
    color_responses: Any = None,
    noise_sigma: float = 1.5,
    blur_sigma: float = 0.6,
    floor_fraction: float = 0.15,
    close_fraction: float = 0.35,
    inverted: bool = False,
    origin_board: bool = False,
    min_views: int = 0,
    workers: int | None = None,
    rng: np.random.Generator | int | None = 0,
) -> CalibrationFootage:
    """Render synchronized board footage: ``out_dir/<cam>/%06d.png`` and ``out_dir/board.toml``.

    Parameters
    ----------
    out_dir : path
        Created if missing; the n-th file of every camera folder is the same instant.
    rig : Rig
        The cameras (true calibration).
    n_frames : int
        Board poses (instants).
    board : {'charuco', 'chessboard'} or Board
        A kind (then :func:`default_board` for the rig's image width) or a board.
    color_responses : (n_cameras, 3, 4) float or None
        Each camera records ``A @ [rgb_true, 1]``; ``None`` records true colour.
    noise_sigma : float
        Sensor noise standard deviation [grey levels].
    blur_sigma : float
        Gaussian blur of the optics [px]; 0 for none.
    floor_fraction, close_fraction : float
        Share of frames with the board lying on the floor, and close to one camera
        (see :func:`board_poses`).
    inverted : bool
        Print the board with inverted colours (the whole image is inverted, as a
        negative print seen by the camera would be).
    origin_board : bool
        Frame 0 is the board laid on the floor at the world origin (see
        :func:`board_poses`), so ``studiocap calibrate --floor-frame 0`` recovers the
        simulation's world frame.
    min_views : int, default 0
        Re-aim frames so that every camera sees the board in at least this many (see
        :func:`board_poses`); 0 keeps the poses as drawn.
    workers : int or None
        Threads, one camera each at a time (default: ``min(2, os.cpu_count())``).
    rng : Generator, int or None

    Returns
    -------
    CalibrationFootage
        The board, its true poses, which frames are on the floor, where it is visible.
    """
    if not isinstance(rig, Rig):
        raise TypeError(f"rig must be a Rig, got {type(rig).__name__}")
    n = check_int(n_frames, name="n_frames", minimum=1)
    if isinstance(board, str):
        board = default_board(board, image_width=min(c.width for c in rig))
    elif not isinstance(board, Board):
        raise TypeError(f"board must be 'charuco', 'chessboard' or a Board, got {type(board).__name__}")
    A = None
    if color_responses is not None:
        A = check_array(color_responses, name="color_responses", shape=(len(rig), 3, 4))
    noise = check_nonnegative(noise_sigma, name="noise_sigma")
    blur = check_nonnegative(blur_sigma, name="blur_sigma")
    gen = check_rng(rng)
    poses, on_floor = board_poses(rig, board, n, floor_fraction=floor_fraction, close_fraction=close_fraction,
                                  origin_board=origin_board, min_views=min_views, rng=gen)
    seeds = gen.integers(0, 2**63 - 1, size=len(rig))
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    write_board(board, out / "board.toml")
    # Texture resolution: fine enough for the closest view (about 1.5 m) of the sharpest camera.
    fmax = max(c.K[0, 0] for c in rig)
    pps = int(np.clip(np.ceil(fmax * board.square_length_m / 1.5), 16, 256))
    jobs = [
        dict(camera=cam, seed=int(seeds[i]), board=board, px_per_square=pps, folder=str(out / cam.name), poses=poses,
             color_response=None if A is None else A[i], noise_sigma=noise, blur_sigma=blur, inverted=bool(inverted))
        for i, cam in enumerate(rig)
    ]
    n_workers = min(len(jobs), workers if workers is not None else min(2, os.cpu_count() or 1))
    # Threads, not processes: the work is in OpenCV and large NumPy operations, which
    # release the GIL, and threads need no picklable jobs, no __main__ guard in the
    # caller's script and cannot deadlock as forked children of a threaded process can.
    threads_before = cv2.getNumThreads()
    cv2.setNumThreads(1)
    try:
        if n_workers <= 1:
            vis = [_render_camera(j) for j in jobs]
        else:
            with ThreadPoolExecutor(n_workers) as ex:
                vis = list(ex.map(_render_camera, jobs))
    finally:
        cv2.setNumThreads(threads_before)
    return CalibrationFootage(board=board, poses=poses, on_floor=on_floor, cameras=rig.names, visible=np.array(vis))

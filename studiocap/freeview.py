"""Free-viewpoint video of a reconstruction: render it in any camera, measure it in hidden ones.

The application side of :mod:`toolkit.freeview`: it reads a reconstruction output folder
(``meshes/<frame>.ply``, or ``meshes_stc/`` for the silhouette fit alone) and the take it
was made from (images, masks when present, the rig with its colour transforms), renders
every frame in every camera of a views rig into ``DIR/<cam>/<frame>.png`` (RGBA, alpha =
coverage) plus one MP4 per camera, and, for a simulated session, compares renders in
the hidden cameras of ``truth/hidden/`` with their true images (PSNR and SSIM in the
person's box and over the whole image, mask IoU; :mod:`toolkit.image_quality`).

Renders are in the rig's reference colour space; a render for comparison with a real
camera's image is mapped into that camera's colour response first
(:func:`toolkit.freeview.to_camera_colors`, from the ``color_transform`` of its rig).
"""

from __future__ import annotations

import math
import os
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any, NamedTuple

import cv2
import numpy as np

from ingest.take import Take
from toolkit.camera import Camera, Rig, look_at
from toolkit.rig_file import read_rig
from toolkit.fileio import atomic_write, check_output_location, check_real_folders, png_params, read_image
from toolkit.freeview import FreeViewRender, ViewRays, ViewTexturer, default_threads, rgba_image, to_camera_colors
from toolkit.image_quality import compare_views
from toolkit.mesh import read_mesh
from toolkit.render import SilhouetteRenderer

__all__ = ["RenderSummary", "output_frames", "orbit_cameras", "frame_views", "FrameRenderer", "render_frame",
           "render_output", "check_render_destination", "write_video", "HiddenViewFigures", "evaluate_hidden_views"]

#: Where the meshes of each kind of result sit in a reconstruction output folder.
MESH_DIRS = {"refined": "meshes", "stc": "meshes_stc"}


class RenderSummary(NamedTuple):
    """What :func:`render_output` wrote."""

    folder: Path
    cameras: list[str]
    frames: list[int]
    images: int
    videos: list[Path]
    seconds_per_view: float  # mean wall time of one frame in one view (texturing set-up shared) [s]


def output_frames(out_dir: str | os.PathLike, *, mesh_dir: str = "meshes",
                  frames: tuple[int | None, int | None] | None = None) -> list[int]:
    """Frames of a reconstruction output that have a mesh in ``mesh_dir``, sorted.

    ``frames`` is a half-open range ``(A, B)`` (either end None) to keep.
    """
    folder = Path(out_dir) / mesh_dir
    if not folder.is_dir():
        raise ValueError(f"{folder}: no such folder (is {out_dir} a reconstruction output?)")
    found = sorted(int(p.stem) for p in folder.glob("*.ply") if p.stem.isdigit())
    if frames is not None:
        a, b = frames
        found = [f for f in found if (a is None or f >= a) and (b is None or f < b)]
    if not found:
        raise ValueError(f"{folder}: no meshes" + ("" if frames is None else f" in frames {frames[0]}:{frames[1]}"))
    return found


def orbit_cameras(rig: Rig | Sequence[Camera], centre: Any, n: int, *, size: tuple[int, int] | None = None,
                  name: str = "orbit") -> list[Camera]:
    """``n`` cameras on a horizontal circle around ``centre``, looking at it.

    The circle's radius and height are the medians of the rig's cameras' horizontal
    distance from ``centre`` and of their heights; the focal length and image size are
    the first camera's (``size`` overrides it, the focal length scaled with the width).
    No distortion. The first orbit camera sits at the azimuth of the rig's first camera.

    Returns
    -------
    list of Camera
        Named ``f"{name}{i:03d}"``.
    """
    cams = list(rig)
    if not cams:
        raise ValueError("orbit_cameras needs a rig with at least one camera")
    if int(n) < 1:
        raise ValueError(f"the number of orbit views must be >= 1, got {n}")
    c = np.asarray(centre, dtype=np.float64).reshape(3)
    C = np.array([cam.centre for cam in cams])
    radius = float(np.median(np.hypot(C[:, 0] - c[0], C[:, 1] - c[1])))
    height = float(np.median(C[:, 2]))
    first = cams[0]
    w, h = size if size is not None else first.size
    f = float(first.K[0, 0]) * w / first.width
    a0 = math.atan2(C[0, 1] - c[1], C[0, 0] - c[0])
    target = np.array([c[0], c[1], c[2]])
    out = []
    for i in range(int(n)):
        a = a0 + 2 * math.pi * i / int(n)
        eye = [c[0] + radius * math.cos(a), c[1] + radius * math.sin(a), height]
        out.append(look_at(f"{name}{i:03d}", eye, target, size=(int(w), int(h)), focal_px=f))
    return out


def _input_rig(take: Take, rig: Rig | None) -> Rig:
    if rig is None:
        return take.rig
    if rig.names != take.rig.names:
        raise ValueError(f"rig must name the take's cameras {take.rig.names}, got {rig.names}")
    return rig


def _crop_silhouette(image: np.ndarray, background: np.ndarray, cam: Camera, V: np.ndarray) -> np.ndarray:
    """Background subtraction inside the box of the projected mesh (plus a margin that
    holds any silhouette the texturer compares the mesh with): about a quarter of the
    image's cost."""
    from ingest.background import subtract_background

    from toolkit.render import projected_box

    mask = np.zeros(image.shape[:2], dtype=bool)
    box = projected_box(V, cam, max(12.0, 0.03 * max(cam.size))) or (0, cam.width, 0, cam.height)
    u0, u1, v0, v1 = box
    if u1 - u0 >= 8 and v1 - v0 >= 8:
        mask[v0:v1, u0:u1] = subtract_background(image[v0:v1, u0:u1], background[v0:v1, u0:u1])
    return mask


def _recorded_cameras(take: Take, frame: int, rig: Rig) -> list[Camera]:
    """The cameras of ``rig`` with an image at ``frame`` (a dropped frame gives no texture)."""
    return [cam for cam in rig if take.has_image(cam.name, frame)]


def frame_views(take: Take, frame: int, rig: Rig, V: Any | None = None, *, silhouettes: bool = True,
                plates: dict[str, np.ndarray | None] | None = None, out_dir: str | os.PathLike | None = None
                ) -> tuple[list[Camera], list[np.ndarray], list[np.ndarray] | None]:
    """The input cameras, images and silhouettes of one frame for :class:`toolkit.freeview.ViewTexturer`.

    Cameras without an image at ``frame`` (dropped frames) are left out. Silhouettes
    (with ``silhouettes``): those the reconstruction in ``out_dir`` kept in
    ``OUT/.work/silhouettes/<frame>.npz`` (:func:`studiocap.scaleout.read_frame_silhouettes`,
    the ones the fit and the refinement used), else the take's masks, else background
    subtraction against its clean plates inside the box of the projected mesh ``V``
    (the whole image without ``V``); None if some camera has none of these. ``plates``
    is a dict that keeps the clean plates read (by camera name) for the next frames.
    """
    from concurrent.futures import ThreadPoolExecutor

    from .scaleout import read_frame_silhouettes

    cams = _recorded_cameras(take, frame, rig)
    if not cams:
        raise ValueError(f"{take.path}: frame {frame} has no image in any camera")
    if plates is None:
        plates = {}
    kept: dict[str, np.ndarray] = {}
    if silhouettes and out_dir is not None:
        got = read_frame_silhouettes(out_dir, int(frame))
        if got is not None:
            kept = {n: m for n, m in zip(*got)}
    if silhouettes:
        for cam in cams:
            if cam.name not in plates and _kept_mask(kept, cam) is None:
                plates[cam.name] = take.background(cam.name)
    Vm = None if V is None else np.asarray(V, dtype=np.float64)

    def one(cam: Camera) -> tuple[np.ndarray, np.ndarray | None]:
        image = take.image(cam.name, frame)
        if not silhouettes:
            return image, None
        mask = _kept_mask(kept, cam)
        if mask is None:
            mask = take.mask(cam.name, frame)
        bg = plates.get(cam.name)
        if mask is None and bg is not None:
            if Vm is None:
                from ingest.background import subtract_background

                mask = subtract_background(image, bg)
            else:
                mask = _crop_silhouette(image, bg, cam, Vm)
        return image, mask

    # PNG decoding and the background test release the GIL: two cameras at a time
    with ThreadPoolExecutor(max_workers=2) as pool:
        got = list(pool.map(one, cams))
    images = [g[0] for g in got]
    masks = [g[1] for g in got]
    if not silhouettes or any(m is None for m in masks):
        return cams, images, None
    return cams, images, masks


def _kept_mask(kept: dict[str, np.ndarray], cam: Camera) -> np.ndarray | None:
    """The kept silhouette of ``cam`` if it has the camera's image size."""
    m = kept.get(cam.name)
    return m if m is not None and m.shape == (cam.height, cam.width) else None


def _png_rgba(rgba: np.ndarray) -> bytes:
    ok, buf = cv2.imencode(".png", cv2.cvtColor(rgba, cv2.COLOR_RGBA2BGRA), png_params())
    if not ok:  # pragma: no cover - cv2 encodes any uint8 image
        raise OSError("could not encode a PNG")
    return buf.tobytes()


def write_video(images: Sequence[np.ndarray], path: str | os.PathLike, *, fps: float = 25.0, crf: int = 18) -> Path:
    """Write RGB(A) frames to an MP4 (H.264, yuv420p, through PyAV where installed, else
    OpenCV's MPEG-4 part 2); alpha is composited over black. ``crf`` is libx264's constant
    rate factor (18: visually lossless; 23: libx264's default, what cameras and web video
    often use). Written to a temporary file first, then renamed: a crash leaves no half
    video."""
    p = Path(path)
    if not images:
        raise ValueError(f"{p}: no frames to write")
    h, w = images[0].shape[:2]
    W, H = w + (w % 2), h + (h % 2)  # yuv420p needs even sizes
    tmp = p.with_name(f".{p.name}.tmp{os.getpid()}.mp4")

    def rgb_of(im: np.ndarray) -> np.ndarray:
        x = im[..., :3].astype(np.float32)
        if im.shape[2] == 4:
            x *= im[..., 3:4].astype(np.float32) / 255.0
        out = np.zeros((H, W, 3), np.uint8)
        out[:h, :w] = np.clip(np.rint(x), 0, 255).astype(np.uint8)
        return out

    try:
        try:
            import av
        except ImportError:
            av = None
        if av is not None:
            with av.open(str(tmp), "w", format="mp4") as box:
                stream = box.add_stream("libx264", rate=max(1, int(round(fps))))
                stream.width, stream.height, stream.pix_fmt = W, H, "yuv420p"
                stream.options = {"crf": str(int(crf))}
                for im in images:
                    for pkt in stream.encode(av.VideoFrame.from_ndarray(rgb_of(im), format="rgb24")):
                        box.mux(pkt)
                for pkt in stream.encode():
                    box.mux(pkt)
        else:
            vw = cv2.VideoWriter(str(tmp), cv2.VideoWriter_fourcc(*"mp4v"), float(fps), (W, H))
            if not vw.isOpened():
                raise OSError(f"{p}: OpenCV cannot write MP4 here")
            for im in images:
                vw.write(cv2.cvtColor(rgb_of(im), cv2.COLOR_RGB2BGR))
            vw.release()
        os.replace(tmp, p)
    finally:
        if tmp.exists():
            tmp.unlink()
    return p


class FrameRenderer:
    """The state shared by every frame of one rendering run: the input cameras' pixel rays
    (:class:`toolkit.render.SilhouetteRenderer`) and each view's
    (:class:`toolkit.freeview.ViewRays`), undistorted once, and the take's clean plates.

    Parameters
    ----------
    take : Take
    rig : Rig
        The input cameras (the take's rig or one with colour transforms).
    views : sequence of Camera
        The cameras to render.
    out_dir : path-like, optional
        The reconstruction output folder: the silhouettes it kept in
        ``OUT/.work/silhouettes/`` are read instead of subtracting the background again
        (:func:`frame_views`).
    """

    def __init__(self, take: Take, rig: Rig, views: Sequence[Camera], *,
                 out_dir: str | os.PathLike | None = None) -> None:
        self.take = take
        self.rig = rig
        self.views = list(views)
        self.out_dir = None if out_dir is None else Path(out_dir)
        self._renderer = SilhouetteRenderer(list(rig))
        self._rays = {c.name: ViewRays(c) for c in self.views}
        self._plates: dict[str, np.ndarray | None] = {}

    def texturer(self, V: Any, F: Any, frame: int, *, silhouettes: bool = True, **texture_options: Any) -> ViewTexturer:
        """The :class:`toolkit.freeview.ViewTexturer` of one frame's mesh (:func:`frame_views`)."""
        from concurrent.futures import ThreadPoolExecutor

        full = len(_recorded_cameras(self.take, frame, self.rig)) == len(self.rig)
        threads = texture_options.get("threads")
        with ThreadPoolExecutor(max_workers=1) as pool:
            # the input depth maps (numba, the GIL released) while the images are decoded
            overlap = full and (default_threads() if threads is None else threads) != 1
            depths = pool.submit(self._renderer.rasterize_depth, V, F) if overlap else None
            in_cams, images, masks = frame_views(self.take, frame, self.rig, V, silhouettes=silhouettes,
                                                 plates=self._plates, out_dir=self.out_dir)
            return ViewTexturer(V, F, in_cams, images, masks=masks, renderer=self._renderer if full else None,
                                depths=None if depths is None else depths.result(), **texture_options)

    def render(self, tex: ViewTexturer, view: Camera, *, supersample: int = 1) -> FreeViewRender:
        """One view of a frame (the view's cached rays when it is one of ``views``)."""
        rays = self._rays.get(view.name)
        if rays is not None and rays.camera != view:
            rays = None
        return tex.render(view, supersample=supersample, rays=rays)


def render_frame(
    out_dir: str | os.PathLike,
    frame: int,
    dest: str | os.PathLike,
    state: FrameRenderer,
    *,
    mesh_dir: str = "meshes",
    supersample: int = 1,
    silhouettes: bool = True,
    **texture_options: Any,
) -> dict[str, np.ndarray]:
    """Render one frame of a reconstruction in every view of ``state`` into
    ``dest/<cam>/<frame>.png`` (RGBA, alpha = coverage, ``%06d``).

    Parameters
    ----------
    out_dir : path-like
        The reconstruction output folder (``mesh_dir/<frame>.ply``).
    frame : int
    dest : path-like
        Where the ``<cam>/`` folders are (created).
    state : FrameRenderer
        The take, input rig and views, kept across frames.
    mesh_dir, supersample, silhouettes, **texture_options
        As :func:`render_output`.

    Returns
    -------
    dict of str to (h, w, 4) uint8
        The RGBA image written for each view, by camera name.
    """
    mesh = read_mesh(Path(out_dir) / mesh_dir / f"{int(frame):06d}.ply")
    tex = state.texturer(mesh.V, mesh.F, int(frame), silhouettes=silhouettes, **texture_options)
    out = {}
    for c in state.views:
        r = state.render(tex, c, supersample=supersample)
        rgba = rgba_image(r, rgb=to_camera_colors(r.rgb, c))
        (Path(dest) / c.name).mkdir(parents=True, exist_ok=True)
        atomic_write(Path(dest) / c.name / f"{int(frame):06d}.png", _png_rgba(rgba))
        out[c.name] = rgba
    return out


def check_render_destination(dest: str | os.PathLike, out_dir: str | os.PathLike, take: str | os.PathLike,
                             cameras: Sequence[str]) -> Path:
    """Refuse a render folder that would write over the inputs: the take (or inside it:
    renders named like its images would replace them), the reconstruction folder itself
    or its ``meshes*/`` and ``.work/``, and camera folders that are links elsewhere.
    Returns ``dest`` as a Path.

    Raises
    ------
    ValueError
        Naming ``dest`` and the input.
    """
    out = Path(out_dir)
    d = check_output_location(dest, {"take": take, "reconstruction's meshes": out / "meshes",
                                     "silhouette fit's meshes": out / "meshes_stc", "work folder": out / ".work"})
    if d.resolve() == out.resolve():
        raise ValueError(f"{d}: is the reconstruction folder itself; give a folder for the renders (e.g. {out / 'renders'})")
    check_real_folders(d, list(cameras))
    return d


def render_output(
    out_dir: str | os.PathLike,
    take: Take | str | os.PathLike,
    views: Rig | Sequence[Camera],
    dest: str | os.PathLike,
    *,
    frames: tuple[int | None, int | None] | None = None,
    mesh_dir: str = "meshes",
    supersample: int = 1,
    video: bool = True,
    rig: Rig | None = None,
    silhouettes: bool = True,
    progress: Callable[[str], None] | None = None,
    **texture_options: Any,
) -> RenderSummary:
    """Render every frame of a reconstruction in every camera of ``views``.

    Parameters
    ----------
    out_dir : path-like
        The reconstruction output folder.
    take : Take or path-like
        The take it was reconstructed from (images, masks, rig).
    views : Rig or sequence of Camera
        The cameras to render; names must be plain names (they become folders).
    dest : path-like
        Where ``<cam>/<frame>.png`` (RGBA, ``%06d``) and ``<cam>.mp4`` go (created).
    frames : (A, B), optional
        Half-open range of frames; default every frame with a mesh.
    mesh_dir : {'meshes', 'meshes_stc'}
        Refined meshes or the silhouette fit's.
    supersample : int, default 1
        Sample rays per pixel along each axis (:meth:`toolkit.freeview.ViewTexturer.render`).
    video : bool, default True
        Also write one MP4 per camera.
    rig : Rig, optional
        The input cameras to texture from, e.g. with colour transforms from a colour
        calibration (default: the take's rig).
    silhouettes : bool, default True
        Give the texturer the input silhouettes (those the reconstruction kept in
        ``OUT/.work/silhouettes/``, else the take's masks, else background subtraction
        against its clean plates; :func:`frame_views`): a camera textures
        only points inside its own, and the outline is trimmed to their visual hull.
    progress : callable(str), optional
        Receives one line per frame.
    **texture_options
        :class:`toolkit.freeview.ViewTexturer`'s options (``k``, ``edge_px``, ...).

    Returns
    -------
    RenderSummary
    """
    import time

    from toolkit.checks import check_camera_name

    tk = take if isinstance(take, Take) else Take.open(take)
    in_rig = _input_rig(tk, rig)
    cams = list(views)
    if not cams:
        raise ValueError("no cameras to render")
    for c in cams:
        check_camera_name(c.name)
    if mesh_dir not in MESH_DIRS.values():
        raise ValueError(f"mesh_dir must be one of {sorted(MESH_DIRS.values())}, got {mesh_dir!r}")
    todo = output_frames(out_dir, mesh_dir=mesh_dir, frames=frames)
    dest = check_render_destination(dest, out_dir, tk.path, [c.name for c in cams])
    for c in cams:
        (dest / c.name).mkdir(parents=True, exist_ok=True)
    seq: dict[str, list[np.ndarray]] = {c.name: [] for c in cams}
    state = FrameRenderer(tk, in_rig, cams, out_dir=out_dir)
    spent, n = 0.0, 0
    for j, f in enumerate(todo):
        t0 = time.perf_counter()
        shots = render_frame(out_dir, f, dest, state, mesh_dir=mesh_dir, supersample=supersample,
                             silhouettes=silhouettes, **texture_options)
        spent += time.perf_counter() - t0
        n += len(cams)
        if video:
            for c in cams:
                seq[c.name].append(shots[c.name])
        if progress is not None:
            progress(f"rendered frame {f} in {len(cams)} view(s) ({j + 1}/{len(todo)})")
    videos = []
    if video:
        for c in cams:
            videos.append(write_video(seq[c.name], dest / f"{c.name}.mp4", fps=tk.fps))
    return RenderSummary(dest, [c.name for c in cams], todo, n, videos, spent / max(n, 1))


class HiddenViewFigures(NamedTuple):
    """Free-viewpoint figures in the hidden cameras, per camera and over all of them."""

    per_camera: dict[str, dict[str, float]]  # camera -> means over frames
    per_frame: list[dict[str, Any]]  # {"frame", "camera", psnr/ssim/iou values}
    mean: dict[str, float]  # over every (frame, camera)


def _finite(x: float) -> float | None:
    return float(x) if math.isfinite(x) else None


def evaluate_hidden_views(
    out_dir: str | os.PathLike,
    take: Take | str | os.PathLike,
    truth_dir: str | os.PathLike,
    *,
    frames: tuple[int | None, int | None] | None = None,
    mesh_dir: str = "meshes",
    supersample: int = 1,
    write_dir: str | os.PathLike | None = None,
    rig: Rig | None = None,
    silhouettes: bool = True,
    progress: Callable[[str], None] | None = None,
    **texture_options: Any,
) -> HiddenViewFigures:
    """Render a reconstruction in the hidden cameras of a simulated session and compare.

    For every frame and hidden camera of ``truth_dir/hidden/`` (``rig.toml``,
    ``images/<cam>/<frame>.png``, ``masks/<cam>/<frame>.png``): PSNR [dB] and SSIM in the
    person's bounding box and over the whole image (background removed alike from
    both, :func:`toolkit.image_quality.compare_views`), and the IoU of the render's
    coverage (alpha >= 0.5) with the true mask. With ``write_dir``, the renders are
    written there as ``<cam>/<frame>.png`` too. ``rig``, ``silhouettes`` and
    ``texture_options`` are as in :func:`render_output`; the hidden cameras' own images
    and masks are never used for texturing.

    Returns
    -------
    HiddenViewFigures
        JSON-ready (non-finite values as None).
    """
    hidden = Path(truth_dir) / "hidden"
    rig_path = hidden / "rig.toml"
    if not rig_path.is_file():
        raise ValueError(f"{rig_path}: no hidden cameras in this truth folder")
    hrig = read_rig(rig_path)
    tk = take if isinstance(take, Take) else Take.open(take)
    in_rig = _input_rig(tk, rig)
    todo = output_frames(out_dir, mesh_dir=mesh_dir, frames=frames)
    state = FrameRenderer(tk, in_rig, list(hrig), out_dir=out_dir)
    rows: list[dict[str, Any]] = []
    for f in todo:
        mesh = read_mesh(Path(out_dir) / mesh_dir / f"{f:06d}.ply")
        tex = None
        for cam in hrig:
            img_p = hidden / "images" / cam.name / f"{f:06d}.png"
            mask_p = hidden / "masks" / cam.name / f"{f:06d}.png"
            if not img_p.is_file() or not mask_p.is_file():
                continue
            if tex is None:
                tex = state.texturer(mesh.V, mesh.F, f, silhouettes=silhouettes, **texture_options)
            image = read_image(img_p)
            mask = read_image(mask_p, grey=True) > 127
            r = state.render(tex, cam, supersample=supersample)
            rgb = to_camera_colors(r.rgb, cam)
            q = compare_views(rgb, r.alpha, image, mask)
            cover = r.alpha >= 0.5
            union = int((cover | mask).sum())
            iou = float((cover & mask).sum() / union) if union else 1.0
            rows.append({"frame": f, "camera": cam.name, "psnr_box_db": _finite(q.psnr_box_db),
                         "ssim_box": q.ssim_box, "psnr_image_db": _finite(q.psnr_image_db),
                         "ssim_image": q.ssim_image, "mask_iou": iou})
            if write_dir is not None:
                d = Path(write_dir) / cam.name
                d.mkdir(parents=True, exist_ok=True)
                atomic_write(d / f"{f:06d}.png", _png_rgba(rgba_image(r, rgb=rgb)))
        if progress is not None:
            progress(f"hidden views of frame {f} compared")
    if not rows:
        raise ValueError(f"{hidden}: no hidden image matches a reconstructed frame")
    keys = ("psnr_box_db", "ssim_box", "psnr_image_db", "ssim_image", "mask_iou")

    def means(sel: list[dict[str, Any]]) -> dict[str, float]:
        out = {}
        for k in keys:
            vals = [r[k] for r in sel if r[k] is not None]
            out[k] = float(np.mean(vals)) if vals else None
        return out

    per_cam = {c: means([r for r in rows if r["camera"] == c]) for c in dict.fromkeys(r["camera"] for r in rows)}
    return HiddenViewFigures(per_cam, rows, means(rows))

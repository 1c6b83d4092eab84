"""Free-viewpoint rendering: view-dependent projective texturing of a reconstructed mesh.

The paper reconstructs shape and motion for free-viewpoint video (its reference [3],
Carranza et al. 2003): the time-varying model, textured from the input cameras, seen
from a view no camera had. This module renders one frame's mesh in any camera, its
colour blended per pixel from the input images in the manner of Unstructured Lumigraph
Rendering (Buehler et al. 2001):

1. **Surface points.** Every pixel of the new view casts a ray (Open3D ray casting,
   distortion respected) and the first hit ``X`` on the mesh is the surface point; the
   alpha channel is the fraction of the pixel's sample rays that hit (``supersample``).
2. **Visibility.** An input camera sees ``X`` when ``X`` projects inside its image, faces
   it (``n . (c - X) > 0``), and passes a depth test against the mesh's own depth map in
   that camera (a shadow-map test with ``depth_tol_m``): no texture is taken from an
   occluded camera. Where the input silhouettes are given, ``X`` must also project into
   the camera's observed silhouette, so a model slightly fatter than the person never
   samples the backdrop.
3. **Blending weights** (ULR). Each visible camera gets the penalty
   ``p = angle(X -> view centre, X -> camera centre) + resolution_weight * r`` where
   ``r`` is how much coarser that camera samples ``X`` than the new view does
   (``max(0, d_i / f_i - d_v / f_v) / (d_v / f_v)``, distances ``d`` [m], focal lengths
   ``f`` [px]). The ``k`` best cameras are blended with ``w = (1 - p / p_k+1) / p``, so
   the weights fall smoothly to zero as a camera leaves the k best, and a view that
   coincides with an input camera reproduces that camera's image.
4. **No ghosting at the rims.** Each weight is multiplied by a ramp ``min(1, e / edge_px)``
   of the distance ``e`` [px], in that input image, from the nearest depth discontinuity
   or silhouette edge (of the mesh's depth map and of the observed silhouette). Samples
   right at an input view's rim are where a small geometric error picks up background or
   the wrong limb; where every visible camera sees ``X`` at a rim, the ramp is dropped for
   that pixel rather than leaving it black.

The weights depend on the geometry and the cameras only, so they change smoothly from
frame to frame with the mesh: the blending is consistent between frames. Colours are
blended in the rig's reference colour space (each input image passed through its
camera's ``color_transform``, :meth:`toolkit.camera.Camera.apply_color_transform`);
:func:`to_camera_colors` maps a render into a given camera's own colour response.

:class:`ViewTexturer` holds the per-frame set-up (the ray-casting scene, the depth and
edge-distance maps of every input camera, the colour-corrected images) and renders any
number of views; :func:`render_free_view` is the one-shot function.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any, NamedTuple

import cv2
import numpy as np

from .camera import Camera, check_cameras, check_camera
from .checks import check_image, check_image_mask, check_int, check_mesh, check_nonnegative, check_positive
from .render import SilhouetteRenderer, projected_box, raycasting_scene

__all__ = ["FreeViewRender", "ViewTexturer", "render_free_view", "to_camera_colors", "rgba_image"]

#: A relative depth jump between 4-neighbours of an input camera's depth map above which
#: the pixel is a depth discontinuity (an arm in front of the torso).
_DISCONTINUITY_REL = 0.03


class FreeViewRender(NamedTuple):
    """One rendered view.

    Attributes
    ----------
    rgb : (h, w, 3) float32
        Colour in the rig's reference colour space, 0..255; 0 where alpha is 0.
    alpha : (h, w) float32
        Coverage in [0, 1]: the fraction of the pixel's sample rays that hit the mesh.
    cameras_used : (h, w) uint8
        Number of input cameras blended at the pixel. 0 where no input camera sees the
        surface point: those pixels are filled from the rendered pixels around them
        (``cv2.inpaint``, Telea's method).
    """

    rgb: np.ndarray
    alpha: np.ndarray
    cameras_used: np.ndarray


class _InputView(NamedTuple):
    camera: Camera
    image: np.ndarray  # (h, w, 3) float32, reference colours
    depth: np.ndarray  # (h, w) float32 z-depth [m], inf off the mesh
    edge_px: np.ndarray  # (h, w) float32 distance to the nearest rim or discontinuity [px]
    mask: np.ndarray | None  # (h, w) bool observed silhouette


def _edge_distance(depth: np.ndarray, mask: np.ndarray | None) -> np.ndarray:
    """Distance [px] of every pixel from the nearest silhouette edge or depth jump."""
    hit = np.isfinite(depth)
    z = np.where(hit, depth, 0.0)
    edge = np.zeros(depth.shape, dtype=bool)
    for axis in (0, 1):
        a = [slice(None)] * 2
        b = [slice(None)] * 2
        a[axis] = slice(1, None)
        b[axis] = slice(None, -1)
        ha, hb = hit[tuple(a)], hit[tuple(b)]
        za, zb = z[tuple(a)], z[tuple(b)]
        with np.errstate(invalid="ignore"):
            jump = (ha != hb) | (ha & hb & (np.abs(za - zb) > _DISCONTINUITY_REL * np.minimum(za, zb)))
        edge[tuple(a)] |= jump
        edge[tuple(b)] |= jump
    if mask is not None:
        m = mask.astype(np.uint8)
        edge |= cv2.morphologyEx(m, cv2.MORPH_GRADIENT, np.ones((3, 3), np.uint8)).astype(bool)
    if not edge.any():
        return np.full(depth.shape, np.inf, dtype=np.float32)
    return cv2.distanceTransform((~edge).astype(np.uint8), cv2.DIST_L2, 3).astype(np.float32)


def _bilinear(image: np.ndarray, uv: np.ndarray) -> np.ndarray:
    """Sample ``image`` at ``uv`` ``(k, 2)`` [px] bilinearly (borders replicated)."""
    m = uv.astype(np.float32).reshape(-1, 1, 2)
    out = cv2.remap(image, m[..., 0], m[..., 1], cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE)
    return out.reshape(len(uv), -1) if out.ndim == 3 else out.reshape(len(uv))


def _depth_aware_sample(image: np.ndarray, depth: np.ndarray, uv: np.ndarray, z: np.ndarray,
                        tol: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Bilinear colour at ``uv`` from the footprint pixels whose depth agrees with ``z``.

    Of the 2 x 2 pixels a bilinear sample interpolates, only those whose mesh depth is
    within ``tol`` of the point's own depth ``z`` contribute (renormalised): an
    occluder's pixels never bleed into the colour of a point beside its rim.

    Returns
    -------
    colour : (k, c) float
    support : (k,) float
        The bilinear weight of the agreeing pixels, in [0, 1]; 0 = occluded.
    """
    h, w = depth.shape
    x = np.clip(uv[:, 0], 0.0, w - 1.0)
    y = np.clip(uv[:, 1], 0.0, h - 1.0)
    u0 = np.minimum(np.floor(x).astype(np.int64), w - 2 if w > 1 else 0)
    v0 = np.minimum(np.floor(y).astype(np.int64), h - 2 if h > 1 else 0)
    fx, fy = x - u0, y - v0
    corners = ((v0, u0, (1 - fx) * (1 - fy)), (v0, np.minimum(u0 + 1, w - 1), fx * (1 - fy)),
               (np.minimum(v0 + 1, h - 1), u0, (1 - fx) * fy),
               (np.minimum(v0 + 1, h - 1), np.minimum(u0 + 1, w - 1), fx * fy))
    img = image.reshape(h, w, -1)
    col = np.zeros((len(uv), img.shape[2]))
    support = np.zeros(len(uv))
    for vv, uu, wt in corners:
        agree = np.abs(depth[vv, uu] - z) <= tol
        ww = np.where(agree, wt, 0.0)
        col += ww[:, None] * img[vv, uu]
        support += ww
    col /= np.maximum(support, 1e-12)[:, None]
    return col, support


def _nearest(image: np.ndarray, uv: np.ndarray) -> np.ndarray:
    h, w = image.shape[:2]
    u = np.clip(np.rint(uv[:, 0]).astype(np.int64), 0, w - 1)
    v = np.clip(np.rint(uv[:, 1]).astype(np.int64), 0, h - 1)
    return image[v, u]


class ViewTexturer:
    """View-dependent texturing of one frame's mesh from the input cameras.

    Parameters
    ----------
    V : (n, 3) float
        Vertices in the world [m].
    F : (m, 3) int
        Triangles, counter-clockwise seen from outside (outward normals).
    cameras : sequence of Camera
        The input cameras; their ``color_transform`` (if any) maps each image into the
        rig's reference colours.
    images : sequence of (h, w, 3) uint8 or float
        One sRGB image per camera, at that camera's size.
    masks : sequence of (h, w) bool or None, optional
        The observed silhouettes; a camera only textures points inside its own.
    k : int, default 3
        Number of cameras blended per pixel (ULR's k), >= 1.
    resolution_weight : float, default 0.2
        Weight of the resolution penalty against the angle penalty [rad per unit], >= 0.
    edge_px : float, default 3.0
        Width of the weight ramp at input-view rims and depth discontinuities [px], >= 0
        (0 turns the ramp off).
    depth_tol_m : float, default 0.01
        Tolerance of the depth test [m], plus 0.5 % of the depth.
    renderer : SilhouetteRenderer, optional
        A renderer of exactly ``cameras``, kept across frames (its pixel rays are
        undistorted once); by default one is made for this frame.

    Notes
    -----
    The set-up casts one ray per pixel of each input camera inside the box of the
    projected mesh (the depth maps, :meth:`toolkit.render.SilhouetteRenderer.render_depth`,
    all cameras in one cast).
    """

    def __init__(
        self,
        V: Any,
        F: Any,
        cameras: Sequence[Camera],
        images: Sequence[Any],
        *,
        masks: Sequence[Any] | None = None,
        k: int = 3,
        resolution_weight: float = 0.2,
        edge_px: float = 3.0,
        depth_tol_m: float = 0.01,
        renderer: SilhouetteRenderer | None = None,
    ) -> None:
        self.V, self.F = check_mesh(V, F)
        cams = check_cameras(cameras)
        if len(images) != len(cams):
            raise ValueError(f"images must hold one image per camera ({len(cams)}), got {len(images)}")
        if masks is not None and len(masks) != len(cams):
            raise ValueError(f"masks must hold one mask per camera ({len(cams)}), got {len(masks)}")
        self.k = check_int(k, name="k", minimum=1)
        self.resolution_weight = check_nonnegative(resolution_weight, name="resolution_weight")
        self.edge_px = check_nonnegative(edge_px, name="edge_px")
        self.depth_tol_m = check_nonnegative(depth_tol_m, name="depth_tol_m")
        self._scene = raycasting_scene(self.V, self.F)
        self._face_normals = _face_normals(self.V, self.F)
        if renderer is None:
            renderer = SilhouetteRenderer(cams, precompute=False)
        elif renderer.cameras != cams:
            raise ValueError("renderer must render exactly the input cameras, in order")
        depths = renderer.render_depth(self.V, self.F)  # one scene, one cast for every camera
        views = []
        for i, cam in enumerate(cams):
            img = check_image(images[i], name=f"images[{i}]")
            if img.shape[:2] != (cam.height, cam.width):
                raise ValueError(f"images[{i}] must be {cam.width}x{cam.height} px (camera {cam.name!r}), "
                                 f"got {img.shape[1]}x{img.shape[0]}")
            ref = cam.apply_color_transform(img) if cam.color_transform is not None else img
            mask = None
            if masks is not None and masks[i] is not None:
                mask = check_image_mask(masks[i], name=f"masks[{i}]", shape=(cam.height, cam.width))
            depth = depths[i].astype(np.float32)
            views.append(_InputView(cam, np.ascontiguousarray(ref, dtype=np.float32), depth,
                                    _edge_distance(depth, mask), mask))
        self._views = tuple(views)

    @property
    def cameras(self) -> tuple[Camera, ...]:
        """The input cameras, in order."""
        return tuple(v.camera for v in self._views)

    # -- the steps ------------------------------------------------------------------
    def _surface_points(self, view: Camera, supersample: int) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """Pixel index, hit points, face normals and hit counts of the view's sample rays."""
        box = projected_box(self.V, view, 2.0)
        if box is None:
            box = (0, view.width, 0, view.height)
        u0, u1, v0, v1 = box
        if u1 <= u0 or v1 <= v0:
            return (np.zeros(0, np.int64),) + (np.zeros((0, 3)),) * 2 + (np.zeros(0),)
        s = supersample
        offs = (np.arange(s) + 0.5) / s - 0.5
        uu, vv = np.meshgrid(np.arange(u0, u1, dtype=np.float64), np.arange(v0, v1, dtype=np.float64))
        pix = (vv.astype(np.int64) * view.width + uu.astype(np.int64)).ravel()
        ou, ov = np.meshgrid(offs, offs)
        uv = np.stack([(uu.ravel()[:, None] + ou.ravel()[None]).ravel(),
                       (vv.ravel()[:, None] + ov.ravel()[None]).ravel()], axis=1)
        o, d = view.rays(uv)
        rays = np.hstack([o, d]).astype(np.float32)
        import open3d as o3d

        hit = self._scene.cast_rays(o3d.core.Tensor.from_numpy(rays))
        t = hit["t_hit"].numpy().astype(np.float64)
        ok = np.isfinite(t)
        X = o[ok] + d[ok] * t[ok, None]
        N = self._face_normals[hit["primitive_ids"].numpy()[ok].astype(np.int64)]
        sample_pix = np.repeat(pix, s * s)[ok]
        counts = np.bincount(np.repeat(np.arange(len(pix)), s * s)[ok], minlength=len(pix))
        return sample_pix, X, N, np.stack([pix, counts], axis=1)

    def _weights(self, X: np.ndarray, N: np.ndarray, view: Camera) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Penalties ``(n, n_cam)`` (inf = not visible), rim ramps ``(n, n_cam)`` and the
        depth-aware colour samples ``(n_cam, n, 3)``."""
        n, m = len(X), len(self._views)
        pen = np.full((n, m), np.inf)
        edge = np.ones((n, m))
        cols = np.zeros((m, n, 3))
        to_view = view.centre - X
        d_view = np.linalg.norm(to_view, axis=1)
        to_view /= d_view[:, None]
        foot_view = d_view / view.K[0, 0]
        for i, iv in enumerate(self._views):
            cam = iv.camera
            uv = cam.project(X)
            to_cam = cam.centre - X
            d_cam = np.linalg.norm(to_cam, axis=1)
            to_cam /= d_cam[:, None]
            ok = cam.in_image(uv) & (np.einsum("ij,ij->i", N, to_cam) > 0)
            z = cam.depth(X)
            cos = np.einsum("ij,ij->i", N, to_cam)
            # the depth of a surface seen at a grazing angle changes fast from pixel to
            # pixel: allow one and a half pixel footprints of it on top of the tolerance
            tol = self.depth_tol_m + 0.005 * z + 1.5 * z / cam.K[0, 0] / np.maximum(cos, 0.1)
            col, support = _depth_aware_sample(iv.image, iv.depth, uv, z, tol)
            cols[i] = col
            ok &= support >= 0.25
            if iv.mask is not None:
                ok &= _nearest(iv.mask, uv)
            ang = np.arccos(np.clip(np.einsum("ij,ij->i", to_view, to_cam), -1.0, 1.0))
            res = np.maximum(0.0, d_cam / cam.K[0, 0] - foot_view) / foot_view
            pen[ok, i] = ang[ok] + self.resolution_weight * res[ok]
            if self.edge_px > 0:
                edge[:, i] = np.minimum(1.0, _bilinear(iv.edge_px, uv) / self.edge_px)
        return pen, edge, cols

    def _blend(self, pen: np.ndarray, edge: np.ndarray) -> np.ndarray:
        """ULR weights from penalties (inf = invisible), normalised per row."""
        n, m = pen.shape
        eps = 1e-6
        k = min(self.k, m)
        if k < m:
            thresh = np.partition(pen, k, axis=1)[:, k]
        else:
            thresh = np.full(n, np.inf)
        # where fewer than k+1 cameras are visible the threshold is inf: then blend the
        # visible ones with weights 1 / p alone
        with np.errstate(invalid="ignore", divide="ignore"):
            ramp = np.where(np.isfinite(thresh)[:, None], 1.0 - pen / thresh[:, None], 1.0)
            w = np.where(np.isfinite(pen), np.clip(ramp, 0.0, None) / (pen + eps), 0.0)
        # the (k+1)-th itself gets 0; a tie at the threshold would give all-zero rows
        zero = w.sum(axis=1) <= 0
        if zero.any():
            best = np.argmin(pen[zero], axis=1)
            w[np.flatnonzero(zero), best] = np.isfinite(pen[zero, best]).astype(float)
        we = w * edge
        keep = we.sum(axis=1) > 1e-9 * w.sum(axis=1).clip(min=1e-30)
        w = np.where(keep[:, None], we, w)
        s = w.sum(axis=1, keepdims=True)
        return np.divide(w, s, out=np.zeros_like(w), where=s > 0)

    def render(self, view: Camera, *, supersample: int = 1) -> FreeViewRender:
        """Render the mesh in ``view``.

        Parameters
        ----------
        view : Camera
            The new camera (any intrinsics, size and distortion).
        supersample : int, default 1
            ``s``: ``s x s`` sample rays per pixel; colour and alpha are their averages.

        Returns
        -------
        FreeViewRender
        """
        view = check_camera(view, name="view")
        s = check_int(supersample, name="supersample", minimum=1)
        h, w = view.height, view.width
        rgb = np.zeros((h * w, 3), dtype=np.float64)
        used = np.zeros(h * w, dtype=np.uint8)
        alpha = np.zeros(h * w, dtype=np.float32)
        spix, X, N, counts = self._surface_points(view, s)
        if len(counts):
            alpha[counts[:, 0]] = counts[:, 1] / float(s * s)
        if len(X):
            pen, edge, cols = self._weights(X, N, view)
            W = self._blend(pen, edge)
            col = np.einsum("nm,mnc->nc", W, cols)
            n_used = (W > 0).sum(axis=1)
            np.add.at(rgb, spix, col)
            hits = np.maximum(np.bincount(spix, minlength=h * w), 1)
            rgb /= hits[:, None]
            np.maximum.at(used, spix, n_used.astype(np.uint8))
        image = rgb.reshape(h, w, 3)
        holes = (alpha.reshape(h, w) > 0) & (used.reshape(h, w) == 0)
        if holes.any() and (used > 0).any():
            # surface no input camera sees: filled from the rendered pixels around it
            filled = cv2.inpaint(np.clip(np.rint(image), 0, 255).astype(np.uint8), holes.astype(np.uint8),
                                 3, cv2.INPAINT_TELEA)
            image[holes] = filled[holes]
        return FreeViewRender(image.astype(np.float32), alpha.reshape(h, w), used.reshape(h, w))


def _face_normals(V: np.ndarray, F: np.ndarray) -> np.ndarray:
    n = np.cross(V[F[:, 1]] - V[F[:, 0]], V[F[:, 2]] - V[F[:, 0]])
    ln = np.linalg.norm(n, axis=1, keepdims=True)
    return np.divide(n, ln, out=np.zeros_like(n), where=ln > 0)


def render_free_view(
    V: Any,
    F: Any,
    cameras: Sequence[Camera],
    images: Sequence[Any],
    view: Camera,
    *,
    masks: Sequence[Any] | None = None,
    supersample: int = 1,
    **options: Any,
) -> FreeViewRender:
    """One-shot :class:`ViewTexturer` render of ``(V, F)`` in ``view``.

    ``options`` are :class:`ViewTexturer`'s (``k``, ``resolution_weight``, ``edge_px``,
    ``depth_tol_m``). To render several views of one frame, make one
    :class:`ViewTexturer` and call :meth:`ViewTexturer.render` for each.
    """
    return ViewTexturer(V, F, cameras, images, masks=masks, **options).render(view, supersample=supersample)


def to_camera_colors(rgb: Any, camera: Camera) -> np.ndarray:
    """Map reference colours into ``camera``'s own colour response.

    The inverse of the camera's ``color_transform`` (which maps the camera's colours to
    the reference): what that camera would have recorded. Identity without a transform.

    Parameters
    ----------
    rgb : (h, w, 3) float
        Reference colours, 0..255.
    camera : Camera

    Returns
    -------
    (h, w, 3) float32
        Not clipped.
    """
    cam = check_camera(camera)
    x = np.asarray(rgb, dtype=np.float64)
    if cam.color_transform is None:
        return x.astype(np.float32)
    A = np.asarray(cam.color_transform, dtype=np.float64)
    M, b = A[:, :3], A[:, 3]
    y = (x.reshape(-1, 3) - b) @ np.linalg.inv(M).T
    return y.reshape(x.shape).astype(np.float32)


def rgba_image(render: FreeViewRender, *, rgb: Any = None) -> np.ndarray:
    """An 8-bit RGBA image of a render (colour clipped to 0..255, alpha = coverage).

    Parameters
    ----------
    render : FreeViewRender
    rgb : (h, w, 3) float, optional
        Colours to use instead of ``render.rgb`` (e.g. :func:`to_camera_colors` of it).
    """
    c = render.rgb if rgb is None else np.asarray(rgb)
    out = np.empty(c.shape[:2] + (4,), dtype=np.uint8)
    out[..., :3] = np.clip(np.rint(c), 0, 255)
    out[..., 3] = np.clip(np.rint(render.alpha * 255.0), 0, 255)
    return out

"""The studio renderer: a textured, Lambert-lit mesh (the actor) in a textured studio.

This is the image formation of the simulated studio (the paper's Sect. 4 set-up made
virtual): a static backdrop (floor, four walls and a ceiling, procedurally textured)
and a triangle mesh, lit by one directional light plus ambient light, seen by OpenCV
cameras (:class:`toolkit.camera.Camera`, distortion included) through Open3D ray
casting. One ray per pixel centre; the pixel's colour is that of the first surface
hit:

``radiance = 255 * albedo * (ambient + intensity * max(0, n . l) * lit)``

with ``n`` the unit surface normal (interpolated vertex normals on the mesh, face
normals on the backdrop), ``l`` the unit direction *towards* the light and ``lit``
0 where a shadow ray from the surface point towards the light hits the mesh (cast
shadows of the actor on the floor and walls, and self-shadowing). The backdrop does not
shadow itself (a closed room under a directional light would be all shadow).

The mesh's albedo is evaluated procedurally at an attribute interpolated with the
barycentric coordinates of the ray hit (typically the rest-pose position of the hit
point), so texture is finer than the mesh. Open3D's barycentrics: a hit at
``(u, v)`` on triangle ``(a, b, c)`` is ``(1 - u - v) a + u b + v c``.

Speed: the backdrop is cast once per camera when the renderer is built; per frame only
rays inside the mesh's projected bounding box are cast against the mesh, and shadow
rays only from backdrop points whose light-space position can lie in the mesh's shadow.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import Any, NamedTuple

import numpy as np

from .camera import Camera, Rig, apply_affine_color, check_cameras
from .mesh import per_vertex_normals
from .render.raycast import raycasting_scene
from .checks import check_array, check_image, check_mesh, check_nonnegative, check_positive, check_rng

__all__ = [
    "Light",
    "Backdrop",
    "SceneRender",
    "StudioRenderer",
    "studio_backdrop",
    "lambert_radiance",
    "sensor_image",
    "barycentric_interpolate",
]

#: Albedo function: ``albedo(attributes (k, d) float, face_ids (k,) int) -> (k, 3)`` in [0, 1].
AlbedoFn = Callable[[np.ndarray, np.ndarray], np.ndarray]


class Light(NamedTuple):
    """A directional light plus ambient light.

    Attributes
    ----------
    direction : (3,) float
        Unit vector from the scene *towards* the light (world).
    intensity : float
        Direct light on a surface facing it (fraction of full scale).
    ambient : float
        Light everywhere, shadows included (fraction of full scale).
    """

    direction: np.ndarray = np.array([0.35, -0.45, 0.82]) / np.linalg.norm([0.35, -0.45, 0.82])
    intensity: float = 0.5
    ambient: float = 0.5


class Backdrop(NamedTuple):
    """Static, textured scenery.

    Attributes
    ----------
    V : (n, 3) float64 [m]
    F : (m, 3) int64
    albedo : callable
        ``albedo(points (k, 3) world [m], face_ids (k,)) -> (k, 3)`` in [0, 1].
    """

    V: np.ndarray
    F: np.ndarray
    albedo: AlbedoFn


class SceneRender(NamedTuple):
    """One camera's view of the scene.

    Attributes
    ----------
    radiance : (h, w, 3) float32
        Scene colour on the 0..255 scale (reference colour space, before any camera
        response, noise or quantization).
    mask : (h, w) bool
        Pixels whose ray hits the mesh first (the exact silhouette).
    depth : (h, w) float64
        Distance along the ray to the first hit of the mesh [m]; ``inf`` elsewhere.
    """

    radiance: np.ndarray
    mask: np.ndarray
    depth: np.ndarray


def _unit(x: Any, name: str) -> np.ndarray:
    v = check_array(x, name=name, shape=(3,))
    n = float(np.linalg.norm(v))
    if n < 1e-12:
        raise ValueError(f"{name} must be a non-zero vector, got {v.tolist()}")
    return v / n


def lambert_radiance(albedo: Any, normals: Any, light: Light, *, lit: Any = None) -> np.ndarray:
    """Lambertian shading ``255 * albedo * (ambient + intensity * max(0, n . l) * lit)``.

    Parameters
    ----------
    albedo : (k, 3) float
        Reflectance in [0, 1].
    normals : (k, 3) float
        Unit surface normals (world).
    light : Light
    lit : (k,) bool, optional
        False where the point is in shadow; default all lit.

    Returns
    -------
    (k, 3) float64
        Radiance on the 0..255 scale.
    """
    a = check_array(albedo, name="albedo", shape=(None, 3))
    n = check_array(normals, name="normals", shape=(len(a), 3))
    l_dir = _unit(light.direction, "light.direction")
    amb = check_nonnegative(light.ambient, name="light.ambient")
    inten = check_nonnegative(light.intensity, name="light.intensity")
    cos = np.clip(n @ l_dir, 0.0, None)
    if lit is not None:
        lit_arr = np.asarray(lit, dtype=bool)
        if lit_arr.shape != (len(a),):
            raise ValueError(f"lit must have shape ({len(a)},), got {lit_arr.shape}")
        cos = cos * lit_arr
    return 255.0 * a * (amb + inten * cos)[:, None]


def _rows_times(X: np.ndarray, M: np.ndarray) -> np.ndarray:
    """``X @ M.T`` for ``X (k, 3)``, ``M (m, 3)``, by einsum: numpy's BLAS matrix product
    is slow for an inner dimension of 3 and, with its thread pool on a loaded machine,
    erratic (0.4 s against 0.04 s per megapixel measured here)."""
    return np.einsum("ij,kj->ik", X, M.astype(X.dtype, copy=False))


def barycentric_interpolate(values: np.ndarray, F: np.ndarray, face_ids: np.ndarray, uv: np.ndarray) -> np.ndarray:
    """Interpolate per-vertex ``values (n, d)`` at hits ``(face_ids (k,), uv (k, 2))``.

    Open3D's convention: ``(1 - u - v) * values[a] + u * values[b] + v * values[c]``.
    """
    tri = F[face_ids]
    u, v = uv[:, 0:1], uv[:, 1:2]
    return (1.0 - u - v) * values[tri[:, 0]] + u * values[tri[:, 1]] + v * values[tri[:, 2]]


def _wave_pattern(p: np.ndarray, freqs: np.ndarray, phases: np.ndarray) -> np.ndarray:
    """Smooth band-limited pattern in [-1, 1]: a normalized sum of plane waves at ``p (k, 3)``."""
    arg = _rows_times(p.astype(np.float32), freqs.astype(np.float32)) + phases.astype(np.float32)
    return np.sin(arg, out=arg).mean(axis=1, dtype=np.float64)


def studio_backdrop(
    *,
    half_width_m: float = 6.5,
    height_m: float = 4.5,
) -> Backdrop:
    """The empty studio: a floor at z = 0, four walls and a ceiling, textured.

    The floor is neutral grey tiles (0.5 m) with darker joints and a faint mottle; the
    walls are a muted green (a desaturated keying backdrop) with vertical panels and a
    soft mid-frequency pattern; the ceiling is plain. Colours are chosen unlike skin and
    the actor's clothes, as a studio backdrop would be.

    Parameters
    ----------
    half_width_m : float
        The room spans ``[-half_width_m, half_width_m]`` in x and y [m].
    height_m : float
        Ceiling height [m].
    """
    s = check_positive(half_width_m, name="half_width_m")
    h = check_positive(height_m, name="height_m")
    # 8 corners of the box; faces wound counter-clockwise seen from inside the room
    # (their normals point inwards, towards the cameras).
    V = np.array(
        [[-s, -s, 0], [s, -s, 0], [s, s, 0], [-s, s, 0], [-s, -s, h], [s, -s, h], [s, s, h], [-s, s, h]],
        dtype=np.float64,
    )
    F = np.array(
        [
            [0, 1, 2], [0, 2, 3],  # floor, normal +z
            [4, 6, 5], [4, 7, 6],  # ceiling, normal -z
            [0, 4, 5], [0, 5, 1],  # wall y = -s, normal +y
            [1, 5, 6], [1, 6, 2],  # wall x = +s, normal -x
            [2, 6, 7], [2, 7, 3],  # wall y = +s, normal -y
            [3, 7, 4], [3, 4, 0],  # wall x = -s, normal +x
        ],
        dtype=np.int64,
    )
    gen = np.random.default_rng(1234)  # fixed: the studio looks the same in every session
    freqs = gen.normal(0.0, 6.0, (4, 3))
    phases = gen.uniform(0, 2 * np.pi, 4)

    def albedo(points: np.ndarray, face_ids: np.ndarray) -> np.ndarray:
        p = np.asarray(points, dtype=np.float64)
        out = np.empty((len(p), 3))
        mottle = _wave_pattern(p, freqs, phases)
        floor = face_ids < 2
        ceiling = (face_ids >= 2) & (face_ids < 4)
        wall = face_ids >= 4
        if floor.any():
            q = p[floor]
            fx = np.abs(((q[:, 0] / 0.5) % 1.0) - 0.5)
            fy = np.abs(((q[:, 1] / 0.5) % 1.0) - 0.5)
            joint = (np.maximum(fx, fy) > 0.47).astype(float)
            base = np.array([0.50, 0.50, 0.49]) * (1.0 + 0.08 * mottle[floor])[:, None]
            out[floor] = base * (1.0 - 0.35 * joint)[:, None]
        if ceiling.any():
            out[ceiling] = np.array([0.7, 0.7, 0.7])
        if wall.any():
            q = p[wall]
            along = np.where(np.abs(q[:, 0]) > np.abs(q[:, 1]) - 1e-9, q[:, 1], q[:, 0])
            panel = np.abs(((along / 1.2) % 1.0) - 0.5) > 0.48
            base = np.array([0.46, 0.62, 0.44]) * (1.0 + 0.12 * mottle[wall])[:, None]
            out[wall] = base * (1.0 - 0.25 * panel)[:, None]
        return np.clip(out, 0.0, 1.0)

    return Backdrop(V=V, F=F, albedo=albedo)


def sensor_image(
    radiance: Any,
    *,
    response: Any = None,
    noise_sigma: float = 2.0,
    rng: np.random.Generator | int | None = None,
) -> np.ndarray:
    """What a camera records: radiance -> Gaussian sensor noise -> colour response -> 8 bit.

    Parameters
    ----------
    radiance : (h, w, 3) float
        Scene colour on the 0..255 scale.
    response : (3, 4) float, optional
        The camera's affine colour response ``rgb_cam = A @ [rgb, 1]``; identity if None.
    noise_sigma : float
        Standard deviation of the per-pixel, per-channel noise [levels of 0..255].
    rng : Generator, int or None

    Returns
    -------
    (h, w, 3) uint8
        Rounded and clipped (through :func:`toolkit.camera.apply_affine_color`).
    """
    img = check_image(radiance, name="radiance").astype(np.float32)  # float32: half the work per view
    sigma = check_nonnegative(noise_sigma, name="noise_sigma")
    gen = check_rng(rng)
    if sigma > 0:
        img += np.float32(sigma) * gen.standard_normal(img.shape, dtype=np.float32)
    A = np.hstack([np.eye(3), np.zeros((3, 1))]) if response is None else check_array(response, name="response", shape=(3, 4))
    return apply_affine_color(img, A)


class _CameraCache(NamedTuple):
    # float32 throughout: about 50 MB per 1004 x 1004 camera
    origin: np.ndarray  # (3,) float32, the camera centre
    dirs: np.ndarray  # (h*w, 3) float32, unit ray directions
    bg_radiance: np.ndarray  # (h*w, 3) float32, lit
    bg_ambient: np.ndarray  # (h*w, 3) float32: radiance if the point were in shadow
    bg_t: np.ndarray  # (h*w,) float32, inf where nothing
    bg_light: np.ndarray  # (h*w, 3) float32: hit points in light coordinates (e1, e2, l)
    bg_lit_possible: np.ndarray  # (h*w,) bool: hit and n . l > 0


class StudioRenderer:
    """Renders a mesh in the studio for a fixed set of cameras.

    Building the renderer casts the backdrop once per camera and keeps the rays, the
    hit points and their shading; :meth:`render` then casts only the mesh.

    Parameters
    ----------
    cameras : Rig or sequence of Camera
    backdrop : Backdrop, optional
        Default :func:`studio_backdrop`.
    light : Light, optional
    shadow_offset_m : float
        Shadow rays start this far off the surface along its normal [m] (avoids the
        surface shadowing itself through rounding).
    """

    def __init__(
        self,
        cameras: Rig | Sequence[Camera],
        *,
        backdrop: Backdrop | None = None,
        light: Light = Light(),
        shadow_offset_m: float = 2e-3,
    ) -> None:
        import open3d as o3d

        cams = check_cameras(cameras)
        self.cameras = cams
        self.backdrop = studio_backdrop() if backdrop is None else backdrop
        if not isinstance(self.backdrop, Backdrop):
            raise TypeError(f"backdrop must be a Backdrop, got {type(self.backdrop).__name__}")
        l_dir = _unit(light.direction, "light.direction")
        self.light = Light(direction=l_dir, intensity=float(light.intensity), ambient=float(light.ambient))
        self.shadow_offset_m = check_nonnegative(shadow_offset_m, name="shadow_offset_m")
        # light frame: e1, e2 span the plane across the light, l along it
        a = np.array([1.0, 0, 0]) if abs(l_dir[0]) < 0.9 else np.array([0, 1.0, 0])
        e1 = np.cross(l_dir, a)
        e1 /= np.linalg.norm(e1)
        e2 = np.cross(l_dir, e1)
        self._light_frame = np.stack([e1, e2, l_dir]).astype(np.float32)

        bV, bF = check_mesh(self.backdrop.V, self.backdrop.F)
        scene = raycasting_scene(bV, bF)
        self._cache: list[_CameraCache] = []
        for cam in cams:
            o, d = cam.rays(cam.pixel_grid())
            rays = np.hstack([o, d]).astype(np.float32)
            hit = scene.cast_rays(o3d.core.Tensor(rays))
            t = hit["t_hit"].numpy()
            ok = np.isfinite(t)
            fid = hit["primitive_ids"].numpy()[ok].astype(np.int64)
            P = np.zeros((len(t), 3), np.float32)
            P[ok] = rays[ok, :3] + t[ok, None] * rays[ok, 3:]
            n = hit["primitive_normals"].numpy()[ok].astype(np.float64)
            n *= -np.sign(np.sum(n * d[ok], axis=1))[:, None]  # face the camera
            alb = np.zeros((len(t), 3))
            alb[ok] = self.backdrop.albedo(P[ok].astype(np.float64), fid)
            rad = np.zeros((len(t), 3))
            rad[ok] = lambert_radiance(alb[ok], n, self.light)
            lit_possible = np.zeros(len(t), bool)
            lit_possible[ok] = n @ l_dir > 0
            self._cache.append(
                _CameraCache(
                    origin=rays[0, :3].copy(),
                    dirs=rays[:, 3:].copy(),
                    bg_radiance=rad.astype(np.float32),
                    bg_ambient=(255.0 * self.light.ambient * alb).astype(np.float32),
                    bg_t=t.astype(np.float32),
                    bg_light=_rows_times(P, self._light_frame),
                    bg_lit_possible=lit_possible,
                )
            )
            del rays, P, alb, rad

    def __len__(self) -> int:
        return len(self.cameras)

    def _index(self, camera: int | str) -> int:
        if isinstance(camera, str):
            names = [c.name for c in self.cameras]
            if camera not in names:
                raise ValueError(f"camera must be one of {names}, got {camera!r}")
            return names.index(camera)
        if isinstance(camera, bool) or not isinstance(camera, (int, np.integer)):
            raise TypeError(f"camera must be an index or a name, got {type(camera).__name__}")
        if not 0 <= int(camera) < len(self.cameras):
            raise ValueError(f"camera index must lie in [0, {len(self.cameras)}), got {camera}")
        return int(camera)

    def clean_plate(self, camera: int | str) -> np.ndarray:
        """The empty studio seen by ``camera``: ``(h, w, 3)`` float32 radiance (0..255)."""
        i = self._index(camera)
        c = self.cameras[i]
        return self._cache[i].bg_radiance.reshape(c.height, c.width, 3).copy()

    def render(
        self,
        V: Any,
        F: Any,
        *,
        albedo: AlbedoFn,
        attributes: Any = None,
        normals: Any = None,
        cameras: Sequence[int | str] | None = None,
        shadows: bool = True,
    ) -> list[SceneRender]:
        """Render the mesh ``(V, F)`` in the studio.

        Parameters
        ----------
        V : (n, 3) float [m]
        F : (m, 3) int
            Triangles, counter-clockwise seen from outside.
        albedo : callable
            ``albedo(attributes at the hits (k, d), face_ids (k,)) -> (k, 3)`` in [0, 1].
        attributes : (n, d) float, optional
            Per-vertex values interpolated to the hit (e.g. the rest-pose positions, so
            the texture sticks to the body); default ``V``.
        normals : (n, 3) float, optional
            Unit vertex normals (outward); default :func:`toolkit.mesh.per_vertex_normals`.
        cameras : sequence of int or str, optional
            Which cameras to render (default all), in that order.
        shadows : bool
            Cast shadows of the mesh (on itself and on the backdrop).

        Returns
        -------
        list of SceneRender
            One per requested camera.
        """
        import open3d as o3d

        V, F = check_mesh(V, F)
        if not callable(albedo):
            raise TypeError(f"albedo must be callable, got {type(albedo).__name__}")
        attr = V if attributes is None else check_array(attributes, name="attributes")
        if attr.ndim == 1:
            attr = attr[:, None]
        if attr.ndim != 2 or len(attr) != len(V):
            raise ValueError(f"attributes must have shape ({len(V)}, d), got {attr.shape}")
        if normals is None:
            N = per_vertex_normals(V, F, degenerate="zero")
        else:
            N = check_array(normals, name="normals", shape=(len(V), 3))
        idx = list(range(len(self.cameras))) if cameras is None else [self._index(c) for c in cameras]
        scene = raycasting_scene(V, F)
        l_dir = self.light.direction
        VL = V @ self._light_frame.T.astype(np.float64)
        lo, hi = VL.min(axis=0), VL.max(axis=0)
        out = []
        for i in idx:
            cam, cc = self.cameras[i], self._cache[i]
            h, w = cam.height, cam.width
            rad = cc.bg_radiance.copy()
            # cast shadows on the backdrop: only points whose shadow ray can pass the mesh
            if shadows:
                bl = cc.bg_light
                cand = (
                    cc.bg_lit_possible
                    & (bl[:, 0] >= lo[0]) & (bl[:, 0] <= hi[0])
                    & (bl[:, 1] >= lo[1]) & (bl[:, 1] <= hi[1])
                    & (bl[:, 2] <= hi[2])
                )
                ci = np.flatnonzero(cand)
                if len(ci):
                    sr = np.empty((len(ci), 6), np.float32)
                    sr[:, :3] = cc.origin + cc.bg_t[ci, None] * cc.dirs[ci]
                    sr[:, 3:] = l_dir
                    occ = scene.test_occlusions(o3d.core.Tensor(sr), tnear=float(self.shadow_offset_m)).numpy()
                    rad[ci[occ]] = cc.bg_ambient[ci[occ]]
            # primary rays against the mesh, only inside its projected bounding box
            sel = _bbox_pixels(cam, V)
            mask = np.zeros(h * w, bool)
            depth = np.full(h * w, np.inf)
            if len(sel):
                rays = np.empty((len(sel), 6), np.float32)
                rays[:, :3] = cc.origin
                rays[:, 3:] = cc.dirs[sel]
                hit = scene.cast_rays(o3d.core.Tensor(rays))
                t = hit["t_hit"].numpy()
                ok = np.isfinite(t) & (t < cc.bg_t[sel])
                pix = sel[ok]
                if len(pix):
                    fid = hit["primitive_ids"].numpy()[ok].astype(np.int64)
                    buv = hit["primitive_uvs"].numpy()[ok].astype(np.float64)
                    d = rays[ok, 3:].astype(np.float64)
                    P = cc.origin.astype(np.float64) + t[ok, None].astype(np.float64) * d
                    n = barycentric_interpolate(N, F, fid, buv)
                    n /= np.maximum(np.linalg.norm(n, axis=1, keepdims=True), 1e-12)
                    gn = hit["primitive_normals"].numpy()[ok].astype(np.float64)
                    back = np.sum(gn * d, axis=1) > 0  # the inside of an open mesh
                    n[back] *= -1
                    gn[back] *= -1
                    a = np.asarray(albedo(barycentric_interpolate(attr, F, fid, buv), fid), dtype=np.float64)
                    if a.shape != (len(pix), 3):
                        raise ValueError(f"albedo must return shape ({len(pix)}, 3), got {a.shape}")
                    lit = None
                    if shadows:
                        facing = (n @ l_dir > 0) & (gn @ l_dir > 0)
                        lit = facing.copy()
                        fi = np.flatnonzero(facing)
                        if len(fi):
                            sr = np.empty((len(fi), 6), np.float32)
                            sr[:, :3] = P[fi] + self.shadow_offset_m * gn[fi]
                            sr[:, 3:] = l_dir
                            lit[fi] = ~scene.test_occlusions(o3d.core.Tensor(sr), tnear=float(self.shadow_offset_m)).numpy()
                    rad[pix] = lambert_radiance(np.clip(a, 0.0, 1.0), n, self.light, lit=lit)
                    mask[pix] = True
                    depth[pix] = t[ok]
            out.append(SceneRender(radiance=rad.reshape(h, w, 3), mask=mask.reshape(h, w), depth=depth.reshape(h, w)))
        return out


def _bbox_pixels(cam: Camera, V: np.ndarray, margin_px: int = 2) -> np.ndarray:
    """Flat indices of the pixels in the projected bounding box of ``V`` (clipped to the image)."""
    if len(V) == 0:
        return np.zeros(0, np.int64)
    z = cam.depth(V)
    if np.any(z <= 1e-6):  # part of the mesh behind the camera: cast everything
        return np.arange(cam.width * cam.height)
    uv = cam.project(V)
    u0 = max(int(np.floor(uv[:, 0].min())) - margin_px, 0)
    u1 = min(int(np.ceil(uv[:, 0].max())) + margin_px, cam.width - 1)
    v0 = max(int(np.floor(uv[:, 1].min())) - margin_px, 0)
    v1 = min(int(np.ceil(uv[:, 1].max())) + margin_px, cam.height - 1)
    if u0 > u1 or v0 > v1:
        return np.zeros(0, np.int64)
    us, vs = np.meshgrid(np.arange(u0, u1 + 1), np.arange(v0, v1 + 1))
    return (vs * cam.width + us).ravel()

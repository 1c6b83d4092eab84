"""Pictures of the refinement: colour-coded consistency (the paper's Fig. 5a) and surfaces.

Meshes are drawn with per-vertex colours through the studio renderer
(:class:`toolkit.scene.StudioRenderer`: Open3D ray casting, Lambert shading), the
colours interpolated across each triangle. Every function returns RGB images
``(h, w, 3)`` uint8 in memory; saving them is the caller's business (studiocap's
report).
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np

from ..camera import Camera, check_camera
from ..checks import (
    check_array,
    check_int,
    check_mesh,
    check_nonnegative,
    check_vertex_values,
)
from ..consistency import inconsistent_vertices
from ..scene import Backdrop, Light, StudioRenderer

__all__ = ["CONSISTENT_RGB", "INCONSISTENT_RGB", "UNKNOWN_RGB", "consistency_pictures", "render_vertex_colors", "surface_pictures"]

#: Fig. 5a's code: colour-consistent vertices red, inconsistent black; unmeasured grey.
CONSISTENT_RGB = (0.85, 0.1, 0.1)
INCONSISTENT_RGB = (0.0, 0.0, 0.0)
UNKNOWN_RGB = (0.6, 0.6, 0.6)


def _plain_backdrop(gray: float = 1.0) -> Backdrop:
    """A huge plain octahedron around the scene: the mesh alone on a light ground."""
    s = 1e3
    V = np.array([[s, 0, 0], [-s, 0, 0], [0, s, 0], [0, -s, 0], [0, 0, s], [0, 0, -s]], dtype=np.float64)
    F = np.array([[0, 2, 4], [2, 1, 4], [1, 3, 4], [3, 0, 4], [2, 0, 5], [1, 2, 5], [3, 1, 5], [0, 3, 5]], dtype=np.int64)
    return Backdrop(V, F, lambda p, f: np.full((len(p), 3), gray))


def _crop(images: list[np.ndarray], points: np.ndarray, camera: Camera, margin_px: int | None) -> list[np.ndarray]:
    """Cut every image to the projected bounding box of ``points`` plus a margin (None: no crop)."""
    if margin_px is None or len(points) == 0:
        return images
    m = check_int(margin_px, name="crop_margin_px", minimum=0)
    uv = camera.project(points)
    uv = uv[np.all(np.isfinite(uv), axis=1) & (camera.depth(points) > 0)]
    if len(uv) == 0:
        return images
    u0 = int(np.clip(np.floor(uv[:, 0].min()) - m, 0, camera.width - 1))
    u1 = int(np.clip(np.ceil(uv[:, 0].max()) + m, u0, camera.width - 1))
    v0 = int(np.clip(np.floor(uv[:, 1].min()) - m, 0, camera.height - 1))
    v1 = int(np.clip(np.ceil(uv[:, 1].max()) + m, v0, camera.height - 1))
    return [im[v0 : v1 + 1, u0 : u1 + 1].copy() for im in images]


def render_vertex_colors(
    V: Any,
    F: Any,
    colors: Any,
    cameras: Sequence[Camera],
    *,
    light: Light = Light(),
) -> list[np.ndarray]:
    """Render a mesh with per-vertex colours in each camera.

    Parameters
    ----------
    V : (n, 3) float
        Vertex positions [m].
    F : (m, 3) int
        Triangles.
    colors : (n, 3) float
        Albedo per vertex in [0, 1], interpolated across triangles.
    cameras : sequence of Camera
    light : Light
        Shading (default: the studio's directional plus ambient light).

    Returns
    -------
    list of (h, w, 3) uint8
        One RGB picture per camera; background white-grey.
    """
    V, F = check_mesh(V, F)
    C = check_vertex_values(colors, len(V), name="colors", columns=3)
    if np.any(C < 0) or np.any(C > 1):
        raise ValueError("colors must lie in [0, 1]")
    r = StudioRenderer(list(cameras), backdrop=_plain_backdrop(), light=light)
    out = r.render(V, F, albedo=lambda a, f: a, attributes=C, shadows=False)
    return [np.clip(x.radiance + 0.5, 0, 255).astype(np.uint8) for x in out]


def consistency_pictures(
    V: Any,
    F: Any,
    energy: Any,
    camera: Camera,
    *,
    t_lods: Sequence[float] = (100.0, 150.0, 175.0, 200.0, 225.0),
    crop_margin_px: int | None = 8,
) -> list[np.ndarray]:
    """Colour-coded colour consistency for a sweep of T_LOD, as the paper's Fig. 5a.

    Parameters
    ----------
    V, F
        The mesh, as :func:`render_vertex_colors`.
    energy : (n,) float
        E_I per vertex (:attr:`toolkit.consistency.Consistency.energy`); NaN = unmeasured.
    camera : Camera
        The viewpoint.
    t_lods : sequence of float
        The thresholds [(intensity level)^2, summed over RGB], one picture each.
    crop_margin_px : int or None, default 8
        Cut the pictures to the mesh's projected bounding box plus this margin [px];
        None keeps the camera's full image.

    Returns
    -------
    list of (h, w, 3) uint8
        One picture per threshold (all the same size): consistent vertices red,
        inconsistent (E_I > T_LOD) black, unmeasured grey.
    """
    V, F = check_mesh(V, F)
    e = check_array(energy, name="energy", shape=(len(V),), finite=False)
    ts = [check_nonnegative(t, name="t_lods") for t in t_lods]
    if not ts:
        raise ValueError("t_lods must not be empty")
    check_camera(camera)
    pics = []
    for t in ts:
        C = np.tile(np.array(CONSISTENT_RGB), (len(V), 1))
        C[inconsistent_vertices(e, t)] = INCONSISTENT_RGB
        C[np.isnan(e)] = UNKNOWN_RGB
        pics.append(render_vertex_colors(V, F, C, [camera])[0])
    return _crop(pics, V, camera, crop_margin_px)


def surface_pictures(
    V_before: Any,
    V_after: Any,
    F: Any,
    camera: Camera,
    *,
    target: Any = None,
    max_error_m: float = 0.02,
    crop_margin_px: int | None = 8,
) -> list[np.ndarray]:
    """The surface before and after refinement, side by side in one camera.

    Parameters
    ----------
    V_before, V_after : (n, 3) float
        The two surfaces [m], same topology.
    F : (m, 3) int
        Triangles.
    camera : Camera
    target : (n, 3) float, optional
        The true surface with the same topology [m]; if given, the surfaces are
        coloured by their per-vertex distance to it (matplotlib's 'viridis', from 0
        to ``max_error_m``) instead of plain grey.
    max_error_m : float, default 0.02
        Top of the error colour scale [m].
    crop_margin_px : int or None, default 8
        Cut both pictures to the surfaces' projected bounding box plus this margin
        [px]; None keeps the camera's full image.

    Returns
    -------
    list of two (h, w, 3) uint8
        Before, after (the same size).
    """
    Vb, F = check_mesh(V_before, F)
    Va = check_vertex_values(V_after, len(Vb), name="V_after", columns=3)
    top = check_nonnegative(max_error_m, name="max_error_m")
    pics = []
    for Vs in (Vb, Va):
        if target is None:
            C = np.full((len(Vs), 3), 0.75)
        else:
            from matplotlib import colormaps

            T = check_vertex_values(target, len(Vb), name="target", columns=3)
            err = np.linalg.norm(Vs - T, axis=1) / max(top, 1e-12)
            C = colormaps["viridis"](np.clip(err, 0, 1))[:, :3]
        pics.append(render_vertex_colors(Vs, F, C, [camera])[0])
    return _crop(pics, np.vstack([Vb, Va]), camera, crop_margin_px)

"""Rendering a triangle mesh in calibrated cameras: silhouettes, depth, visibility.

Used by the silhouette energy of the paper's Sect. 6 (model silhouettes for the XOR
energy E_F) and by the colour consistency and refinement of Sect. 7 (which cameras
see a vertex). Two silhouette paths, both sampling at pixel centres:

- :mod:`toolkit.render.raycast`: ray casting through Open3D (:func:`render_silhouette`,
  :class:`SilhouetteRenderer`, :func:`render_depth`, :func:`vertex_visibility`, and
  :func:`raycasting_scene`, the one builder of Open3D ray-casting scenes), distortion
  respected exactly;
- :mod:`toolkit.render.raster`: rasterizing with straight edges in the distorted image
  (:func:`rasterize_silhouette`, :func:`rasterize_silhouettes` for several cameras), the fast path for the fitting energy, and a depth
  z-buffer (:meth:`SilhouetteRenderer.rasterize_depth`) for the free-viewpoint renderer.
"""

from . import raster, raycast
from .raster import rasterize_silhouette, rasterize_silhouettes
from .raycast import SilhouetteRenderer, projected_box, raycasting_scene, render_depth, render_silhouette, vertex_visibility

__all__ = [*raycast.__all__, *raster.__all__]

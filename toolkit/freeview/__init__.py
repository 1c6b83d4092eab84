"""Free-viewpoint rendering: view-dependent projective texturing of a reconstructed mesh.

The paper reconstructs shape and motion for free-viewpoint video (its reference [3],
Carranza et al. 2003): the time-varying model, textured from the input cameras, seen
from a view no camera had. This module renders one frame's mesh in any camera, its
colour blended per pixel from the input images in the manner of Unstructured Lumigraph
Rendering (Buehler et al. 2001):

1. **Surface points.** Every pixel of the new view casts a ray (Open3D ray casting,
   distortion respected) and the first hit ``X`` on the mesh is the surface point; the
   alpha channel is the fraction of the pixel's sample rays that hit (``supersample``).
   The pixels on the rendered outline cast ``edge_supersample`` x ``edge_supersample``
   rays (3 x 3 by default), each trimmed to the visual hull (step 2): their alpha is the
   coverage, and their colour the mean of the rays that hit.
2. **Visual hull.** With the input silhouettes, a hit ``X`` that projects outside the
   observed silhouette of a camera (by more than ``hull_px``, on a sub-pixel signed
   distance) is not on the person: the ray is followed deeper (up to ``hull_depth_m``)
   to the first point inside every silhouette, and the pixel is left empty if there is
   none. This is the image-based visual hull (Matusik et al. 2000) applied to the mesh:
   where a fitted model is fatter than the person, its outline is trimmed to what the
   cameras saw. Where it is thinner (a thumb, the hair the body model lacks), the
   silhouettes show person the mesh does not cover: each input camera's *residual*, its
   silhouette farther than ``hull_residual_px`` from the mesh's projection. The view's
   pixels around the rendered outline (within ``hull_grow_m``) that miss the mesh follow
   their ray, within ``hull_grow_m`` of the nearest rendered depth, to the first point
   inside every silhouette that lies on some camera's residual; those points are
   coloured from the cameras whose residual holds them (ULR weights on the angle, taps
   on the silhouette only), their outline supersampled as the mesh's. A mesh that
   explains every silhouette has no residual, and its render does not change.
3. **Visibility.** An input camera sees ``X`` when ``X`` projects inside its image, faces
   it (``n . (c - X) > 0``), and passes a depth test against the mesh's own depth map in
   that camera (a shadow-map test with ``depth_tol_m``): no texture is taken from an
   occluded camera. Where the input silhouettes are given, ``X`` must also project into
   the camera's observed silhouette, so a model slightly fatter than the person never
   samples the backdrop.
4. **Blending weights** (ULR). Each visible camera gets the penalty
   ``p = angle(X -> view centre, X -> camera centre) + resolution_weight * r`` where
   ``r`` is how much coarser that camera samples ``X`` than the new view does
   (``max(0, d_i / f_i - d_v / f_v) / (d_v / f_v)``, distances ``d`` [m], focal lengths
   ``f`` [px]). The ``k`` best cameras are blended with ``w = (1 - p / p_k+1) / p``, so
   the weights fall smoothly to zero as a camera leaves the k best, and a view that
   coincides with an input camera reproduces that camera's image.
5. **No ghosting at the rims.** Each weight is multiplied by a ramp ``min(1, e / edge_px)``
   of the distance ``e`` [px], in that input image, from the nearest depth discontinuity
   or silhouette edge (of the mesh's depth map and of the observed silhouette). Samples
   right at an input view's rim are where a small geometric error picks up background or
   the wrong limb; where every visible camera sees ``X`` at a rim, the ramp is dropped for
   that pixel rather than leaving it black.

The weights depend on the geometry and the cameras only, so they change smoothly from
frame to frame with the mesh: the blending is consistent between frames. Colours are
blended in the rig's reference colour space (each input image passed through its
camera's ``color_transform``, the affine map of
:meth:`toolkit.camera.Camera.apply_color_transform` without its rounding to 8 bits);
:func:`to_camera_colors` maps a render into a given camera's own colour response.

:class:`ViewTexturer` (:mod:`.texturer`) holds the per-frame set-up (the ray-casting
scene, and in the box of the projected mesh of every input camera the depth, rim-distance
and silhouette distance maps and the colour-corrected image: :mod:`.input_views`) and
renders any number of views; :class:`ViewRays` keeps a view's undistorted pixel rays
across frames; :func:`render_free_view` is the one-shot function. Steps 2 to 5 run per
sample ray in compiled kernels (:mod:`.kernels`; numba, on ``threads`` threads) that
repeat the float32 arithmetic of the NumPy formulation step for step (OpenCV's bilinear
sampling, NumPy's row sums), so the renders do not depend on the thread count.
:mod:`.images` turns a render into a camera's own colours and 8-bit RGBA.

Optionally (``float_textures``, :mod:`.floating`), the projected textures of the main
cameras are aligned to their weighted consensus by optical flow before blending
(Floating Textures, Eisemann et al. 2008, with OpenCV's DIS flow): it undoes
misregistered textures, but on the simulated studio the fitted meshes gain < 0.05 dB in
a hidden camera for 0.1-0.3 s more per view, so it is off by default. Measured there
(docs/EXPERIMENTS.md, bench/bench_freeview.py): the interior of a render of the fitted
mesh is within 10 % of the true surface's error, and most of that error is the shirt's
1.7 mm lines, a quarter of a pixel at 512 px, which the simulator point-samples
(aliased: no resampling kernel, bicubic or a sharper Gaussian, reproduces them); the
outline (where the fitted silhouette misses the person's by a pixel) is the rest. The
coverage alpha of the supersampled outline is what gained there (+0.6 dB in the box).
"""

from __future__ import annotations

from .images import rgba_image, to_camera_colors
from .texturer import FreeViewRender, ViewRays, ViewTexturer, default_threads, render_free_view

__all__ = ["FreeViewRender", "ViewRays", "ViewTexturer", "render_free_view", "to_camera_colors", "rgba_image", "default_threads"]

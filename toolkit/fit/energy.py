"""The silhouette-XOR energy EF of Sect. 6, over an image pyramid.

EF is the number of pixels set in the XOR of the model's and the image's silhouettes,
summed over all cameras (Sect. 6). :class:`SilhouetteEnergy` holds, for one frame, the
image silhouettes and the cameras at every level of a pyramid (level 0 = full
resolution, level ``l`` = ``2**-l`` times it, cameras through
:meth:`toolkit.camera.Camera.scaled`), so fits can run coarse-to-fine.

The XOR count is piecewise constant in the model parameters: it changes only when a
silhouette edge crosses a pixel centre. For the gradient-based stage a smoothed
variant is offered, the *distance-weighted XOR*: every XOR pixel counts
``1 + d`` where ``d`` [px] is its distance to the image silhouette's boundary (from the
inner and outer distance fields of :func:`toolkit.silhouette.distance_fields`). It is
zero exactly where EF is zero, grows with how far a limb is off, and so gives a
central-difference gradient (step about one pixel at the level) a direction even when
the limb is several pixels away. It is computed as ``const + sum(W[model])`` with
``W = 1 + d_out`` outside and ``-(1 + d_in)`` inside the image silhouette
(:func:`smooth_weights`).

Speed: the model is rasterized with :func:`toolkit.render.rasterize_silhouettes`.
While a fit moves only some segments (a limb), the silhouettes of the fixed rest are
rendered once (:meth:`SilhouetteEnergy.render`) and passed as ``base``; each
evaluation then rasterizes only the moving triangles and ORs them in.

Keypoints (issue 14): a frame's energy may also hold the frame's 2D body keypoints
(:class:`toolkit.fit.keypoint_term.KeypointTerm`, ``keypoints=``). The pose fit
(:mod:`.pose`) then adds :meth:`SilhouetteEnergy.keypoint_cost` to EF: the robust
reprojection error of the model's joints, expressed in pixels of EF at the level
(``weight * outline_px * factor * rho / scale``: with every joint ``r`` pixels off,
``r`` well below the loss scale ``s``, the term costs ``weight * r / s`` times what
moving every outline by ``r`` pixels costs in EF). A silhouette cannot tell a body
seen from the front from one seen from behind, nor which leg is which; keypoints can.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any, NamedTuple

import numpy as np

from ..camera import Camera, check_cameras
from ..checks import check_image_mask, check_int, check_mesh, check_nonnegative
from ..render import rasterize_silhouettes
from .keypoint_term import KeypointTerm
from ..silhouette import (
    XorEnergy,
    distance_fields,
    mask_pyramid,
    pyramid_size,
    silhouette_iou,
    xor_energy,
)

__all__ = ["PyramidLevel", "SilhouetteEnergy", "smooth_weights"]


class PyramidLevel(NamedTuple):
    """One level of a :class:`SilhouetteEnergy` pyramid.

    Attributes
    ----------
    factor : float
        Resolution relative to the input (``2**-level``).
    cameras : tuple of Camera
        The cameras scaled to this level.
    masks : tuple of (h, w) bool
        Image silhouettes at this level.
    """

    factor: float
    cameras: tuple[Camera, ...]
    masks: tuple[np.ndarray, ...]


def smooth_weights(mask: Any) -> tuple[np.ndarray, float]:
    """Per-pixel weights of the distance-weighted XOR of one silhouette.

    Parameters
    ----------
    mask : (h, w) bool
        The image silhouette.

    Returns
    -------
    weights : (h, w) float32
        ``1 + d_out`` on background, ``-(1 + d_in)`` on the person [px], with ``d`` the
        distance to the nearest pixel of the other class (an empty or full mask, with
        no boundary, uses the image diagonal).
    offset : float
        ``sum(1 + d_in)`` over the person's pixels, so that the distance-weighted XOR
        of a model silhouette ``M`` is ``offset + sum(weights[M])``.
    """
    m = check_image_mask(mask, name="mask")
    inner, outer = distance_fields(m)
    cap = float(np.hypot(*m.shape))
    inner = np.minimum(inner, cap)
    outer = np.minimum(outer, cap)
    w = np.where(m, -(1.0 + inner), 1.0 + outer).astype(np.float32)
    return w, float(np.sum(1.0 + inner[m]))


class SilhouetteEnergy:
    """EF for one frame: image silhouettes and cameras over a pyramid.

    Parameters
    ----------
    masks : sequence of (h, w) bool or uint8
        The image silhouettes, one per camera, at the cameras' full size.
    cameras : sequence of Camera
        Same order as ``masks``.
    levels : int
        Number of pyramid levels (1 = full resolution only).
    coarsest_px : int
        Levels are not made smaller than this many pixels across.
    keypoints : KeypointTerm, optional
        The frame's 2D keypoints for the same cameras (:mod:`toolkit.fit.keypoint_term`);
        the pose fit adds :meth:`keypoint_cost` to EF. Default: none (EF alone).
    keypoint_weight : float, default 1
        Weight of that term (module docstring); 0 switches it off.
    closed : bool, default False
        Every mesh given to this energy is closed, each component, and wound
        counter-clockwise seen from outside, as the body model's segments are
        (:class:`toolkit.body.model.BodyModel`): the rasterizer then fills the faces
        towards the camera only (``cull_back_faces`` of
        :func:`toolkit.render.rasterize_silhouettes`), the same silhouettes for about
        half the filling. Leave it off for other meshes (an open one loses pixels).
    """

    def __init__(self, masks: Sequence[Any], cameras: Sequence[Camera], *, levels: int = 3, coarsest_px: int = 32,
                 keypoints: Any = None, keypoint_weight: float = 1.0, closed: bool = False) -> None:
        if len(masks) != len(cameras):
            raise ValueError(f"masks and cameras must have the same length, got {len(masks)} and {len(cameras)}")
        cameras = check_cameras(cameras)
        n_levels = check_int(levels, name="levels", minimum=1)
        full = [check_image_mask(m, name=f"masks[{i}]", shape=(c.height, c.width)) for i, (m, c) in enumerate(zip(masks, cameras))]
        small = min(min(c.size) for c in cameras)
        n = 1
        while n < n_levels and min(pyramid_size((small, small), n)) >= coarsest_px:
            n += 1
        pyramids = [mask_pyramid(m, n) for m in full]
        self._levels: list[PyramidLevel] = []
        for lev in range(n):
            cams = tuple(c if lev == 0 else c.scaled(0.5**lev) for c in cameras)
            self._levels.append(PyramidLevel(0.5**lev, cams, tuple(p[lev] for p in pyramids)))
        self._weights: dict[int, tuple[list[np.ndarray], float]] = {}
        self._outline: dict[int, int] = {}
        if keypoints is not None and not isinstance(keypoints, KeypointTerm):
            raise TypeError(f"keypoints must be a KeypointTerm, got {type(keypoints).__name__}")
        if keypoints is not None and len(keypoints.cameras) != len(cameras):
            raise ValueError(f"keypoints must hold the same {len(cameras)} cameras, got {len(keypoints.cameras)}")
        self.keypoints = keypoints
        self.keypoint_weight = check_nonnegative(keypoint_weight, name="keypoint_weight")
        self.closed = bool(closed)

    @property
    def has_keypoints(self) -> bool:
        """Whether the pose fit adds a keypoint term (keypoints given, weight > 0, something seen)."""
        return self.keypoints is not None and self.keypoint_weight > 0 and self.keypoints.n_observed > 0

    def keypoint_cost(self, positions: Any, *, rotations: Any = None, level: int = 0) -> float:
        """The keypoint term of a skeleton's joints at ``level`` [px of EF] (0 without keypoints).

        Parameters
        ----------
        positions : (17, 3) float
            The posed skeleton's joints [m] (:data:`~toolkit.body.skeleton.JOINT_NAMES` order).
        rotations : (16, 3, 3) float, optional
            The segments' world rotations (``PosedBody.segment_transforms[:, :3, :3]``);
            required when the term compares the keypoints with virtual markers
            (:meth:`~toolkit.fit.keypoint_term.KeypointTerm.points`).
        level : int
        """
        term = self.keypoints
        if term is None or not self.has_keypoints:
            return 0.0
        lev = self.level(level)
        return float(self.keypoint_weight * self.outline_px(level) * lev.factor * term.of_positions(positions, rotations=rotations)
                     / term.scale_px)

    # -- pyramid --------------------------------------------------------------------
    @property
    def n_levels(self) -> int:
        """Number of pyramid levels actually built."""
        return len(self._levels)

    @property
    def n_cameras(self) -> int:
        return len(self._levels[0].cameras)

    def level(self, level: int) -> PyramidLevel:
        """The pyramid level ``level`` (0 = full resolution)."""
        lev = check_int(level, name="level", minimum=0, maximum=self.n_levels - 1)
        return self._levels[lev]

    def weights(self, level: int) -> tuple[list[np.ndarray], float]:
        """:func:`smooth_weights` of every camera at ``level`` and their summed offset.

        Computed on first use and kept (the distance transforms cost more than a
        rasterization, and only the gradient-based stage needs them).
        """
        lev = self.level(level)
        if level not in self._weights:
            pairs = [smooth_weights(m) for m in lev.masks]
            self._weights[level] = ([w for w, _ in pairs], float(sum(o for _, o in pairs)))
        return self._weights[level]

    def outline_px(self, level: int) -> int:
        """Length of the image silhouettes' outlines at ``level`` [px], summed over cameras.

        Counted as silhouette pixels with a 4-neighbour off the silhouette. Used to
        express priors in pixels: a cost of ``c * outline_px`` equals moving every
        outline by ``c`` pixels.
        """
        lev = self.level(level)
        if level not in self._outline:
            from scipy.ndimage import binary_erosion

            self._outline[level] = int(sum(int((m & ~binary_erosion(m, border_value=0)).sum()) for m in lev.masks))
        return self._outline[level]

    # -- rendering and energies ------------------------------------------------------
    def render(self, V: Any, F: Any, *, level: int = 0, base: Sequence[np.ndarray] | None = None) -> list[np.ndarray]:
        """Model silhouettes at ``level``: rasterized ``(V, F)`` ORed with ``base``.

        Parameters
        ----------
        V : (n, 3) float
            Vertices, world [m].
        F : (m, 3) int
            Triangles (may be a subset of the body's, e.g. the moving segments).
        level : int
        base : sequence of (h, w) bool, optional
            Already rendered silhouettes of the fixed part, per camera, at ``level``.

        Returns
        -------
        list of (h, w) bool, one per camera
        """
        lev = self.level(level)
        V, F = check_mesh(V, F, allow_empty=True)
        if base is not None:
            if len(base) != len(lev.cameras):
                raise ValueError(f"base must hold one mask per camera ({len(lev.cameras)}), got {len(base)}")
            for i, (b, cam) in enumerate(zip(base, lev.cameras)):
                if np.shape(b) != (cam.height, cam.width):
                    raise ValueError(f"base[{i}] must have the level's image shape {(cam.height, cam.width)}, "
                                     f"got {np.shape(b)}")
        out = [np.zeros((cam.height, cam.width), dtype=bool) if base is None else np.array(base[i], dtype=bool, order="C")
               for i, cam in enumerate(lev.cameras)]
        return rasterize_silhouettes(V, F, lev.cameras, cull_back_faces=self.closed, out=out) if len(F) else out

    def xor(self, V: Any, F: Any, *, level: int = 0, base: Sequence[np.ndarray] | None = None) -> XorEnergy:
        """EF: XOR pixels between model and image silhouettes at ``level``, per camera."""
        return xor_energy(self.render(V, F, level=level, base=base), list(self.level(level).masks))

    def smooth(self, V: Any, F: Any, *, level: int = 0, base: Sequence[np.ndarray] | None = None) -> float:
        """Distance-weighted XOR at ``level`` (see the module docstring) [px]."""
        ws, total = self.weights(level)
        for m, w in zip(self.render(V, F, level=level, base=base), ws):
            total += float(w[m].sum(dtype=np.float64))
        return total

    def value(self, V: Any, F: Any, *, level: int = 0, base: Sequence[np.ndarray] | None = None, smooth: bool = False) -> float:
        """EF (``smooth=False``) or the distance-weighted XOR (``smooth=True``) as a float."""
        if smooth:
            return self.smooth(V, F, level=level, base=base)
        return float(self.xor(V, F, level=level, base=base).total)

    def iou(self, V: Any, F: Any, *, level: int = 0) -> np.ndarray:
        """Silhouette IoU per camera at ``level``, ``(n_cameras,)``."""
        lev = self.level(level)
        return np.array([silhouette_iou(m, t) for m, t in zip(self.render(V, F, level=level), lev.masks)])

    def pixel_size_m(self, point: Any, *, level: int = 0) -> float:
        """Size of one pixel at ``level`` at the world point ``point`` [m], mean over cameras.

        Used to match finite-difference and trust-region steps to the pyramid level.
        """
        lev = self.level(level)
        p = np.asarray(point, dtype=float).reshape(1, 3)
        sizes = []
        for c in lev.cameras:
            z = float(c.depth(p)[0])
            if z > 0:
                sizes.append(z / float(c.K[0, 0]))
        if not sizes:
            raise ValueError(f"point {p.ravel().tolist()} is behind every camera")
        return float(np.mean(sizes))

"""Dynamic shape refinement of Sect. 7: seed displacements and Laplace interpolation of patches.

- :mod:`toolkit.refine.displace`: per seed vertex, the displacement along the normal
  minimizing Eq. 3 (colour, silhouette, distortion and visibility terms, and the rim
  term that measures rim vertices against the silhouette outlines).
- :mod:`toolkit.refine.refine`: :func:`refine_surface` (one frame: consistency, T_LOD,
  region growing, seeds, Laplace interpolation) and :func:`refine_sequence` (every
  frame, then temporal Gaussian filtering of the displacements).
- :mod:`toolkit.refine.pictures`: colour-coded consistency (Fig. 5a) and before/after
  pictures as RGB arrays.
"""

from .displace import (
    DisplacementWeights,
    EnergyTerms,
    RimCameras,
    SeedDisplacements,
    SeedEnergy,
    rim_cameras,
    seed_displacements,
    signed_distance,
)
from .pictures import consistency_pictures, render_vertex_colors, surface_pictures
from .refine import (
    DEFAULT_T_LOD,
    RefineResult,
    SequenceResult,
    refine_sequence,
    refine_surface,
)

__all__ = [
    "DEFAULT_T_LOD",
    "DisplacementWeights",
    "EnergyTerms",
    "RefineResult",
    "RimCameras",
    "SeedDisplacements",
    "SeedEnergy",
    "SequenceResult",
    "consistency_pictures",
    "refine_sequence",
    "refine_surface",
    "render_vertex_colors",
    "rim_cameras",
    "seed_displacements",
    "signed_distance",
    "surface_pictures",
]

"""Dynamic shape refinement of Sect. 7: seed displacements and Laplace interpolation of patches.

- :mod:`toolkit.refine.options`: :class:`RefineOptions`, every option of the
  refinement with one set of defaults, and the weights of Eq. 3.
- :mod:`toolkit.refine.seed_energy`: Eq. 3 for seed vertices moved along their normals
  (colour, silhouette, distortion and visibility terms, and the rim term that measures
  rim vertices against the silhouette outlines).
- :mod:`toolkit.refine.rim`: the rim cameras of surface points (where the outline
  measures the surface).
- :mod:`toolkit.refine.displace`: per seed vertex, the search for the displacement
  along the normal minimizing Eq. 3.
- :mod:`toolkit.refine.refine`: :func:`refine_surface` (one frame: consistency, T_LOD,
  region growing, seeds, Laplace interpolation) and :func:`refine_sequence` (every
  frame, then temporal Gaussian filtering of the displacements).
- :mod:`toolkit.refine.pictures`: colour-coded consistency (Fig. 5a) and before/after
  pictures as RGB arrays.
"""

from ..silhouette import signed_distance
from .displace import SeedDisplacements, minimize_seed_energy, seed_displacements
from .options import DEFAULT_T_LOD, DisplacementWeights, RefineOptions, parse_refine_options, refine_options
from .pictures import consistency_pictures, render_vertex_colors, surface_pictures
from .refine import RefineResult, SequenceResult, refine_sequence, refine_surface
from .rim import RimCameras, rim_cameras
from .seed_energy import EnergyTerms, SeedEnergy

__all__ = [
    "DEFAULT_T_LOD",
    "DisplacementWeights",
    "EnergyTerms",
    "RefineOptions",
    "RefineResult",
    "RimCameras",
    "SeedDisplacements",
    "SeedEnergy",
    "SequenceResult",
    "consistency_pictures",
    "minimize_seed_energy",
    "parse_refine_options",
    "refine_options",
    "refine_sequence",
    "refine_surface",
    "render_vertex_colors",
    "rim_cameras",
    "seed_displacements",
    "signed_distance",
    "surface_pictures",
]

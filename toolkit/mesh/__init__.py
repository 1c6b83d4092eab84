"""Triangle meshes: quantities, the distortion of Eq. 5, and mesh files.

Data form: vertices ``V`` ``(n, 3)`` float64 [m], faces ``F`` ``(m, 3)`` int64 indices
into ``V``, counter-clockwise seen from outside. Every function returns new arrays and
never modifies its inputs.

- :mod:`toolkit.mesh.quantities`: areas, degenerate faces, normals, adjacency, region
  boundaries (Sect. 7.3), displacement along normals (Sect. 7.2), occupancy between
  components, the icosphere;
- :mod:`toolkit.mesh.distortion`: the triangle distortion kappa of Eq. 5 and its
  per-vertex mean (Sect. 7.2, E_D);
- :mod:`toolkit.mesh.io`: PLY files with an optional per-vertex label.
"""

from . import distortion, io, quantities
from .distortion import triangle_distortion, vertex_distortion
from .io import read_mesh, read_vertex_labels, write_mesh
from .quantities import (
    DEGENERATE_TOL,
    Mesh,
    degenerate_faces,
    displace_along_normals,
    exposed_vertices,
    face_areas,
    face_normals,
    icosphere,
    per_vertex_normals,
    subset_boundary,
    vertex_adjacency,
    vertex_neighbors,
)

__all__ = [*quantities.__all__, *distortion.__all__, *io.__all__]

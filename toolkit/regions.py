"""Region growing on a mesh (Sect. 7.1): connected patches of a per-vertex mask.

The colour-inconsistent vertices of Sect. 7.1 are "clustered into contingent
photo-inconsistent surface patches by means of a region growing method". This is a
flood fill of the mask over the mesh's edge graph, done for all seeds at once as the
connected components of the adjacency restricted to the masked vertices
(``scipy.sparse.csgraph.connected_components``). Like scikit-image's ``flood``, the
result is shaped like the input mask: one label per vertex.
"""

from __future__ import annotations

from typing import Any

import numpy as np
import scipy.sparse as sp
from scipy.sparse.csgraph import connected_components

from .checks import check_int, check_vertex_mask
from .mesh import vertex_adjacency

__all__ = ["grow_regions"]


def grow_regions(F: Any, mask: Any, *, n_vertices: int, min_size: int = 1) -> np.ndarray:
    """Label the connected patches of a vertex mask on the mesh graph.

    Two masked vertices belong to the same patch when a path of mesh edges joins them
    through masked vertices only.

    Parameters
    ----------
    F : (m, 3) int
        Triangles.
    mask : (n,) bool
        The vertices to group (e.g. :func:`toolkit.consistency.inconsistent_vertices`).
    n_vertices : int
        Number of vertices ``n``; ``mask`` must have this length.
    min_size : int, default 1
        Patches with fewer vertices are dropped (labelled -1).

    Returns
    -------
    (n,) int64
        Patch label per vertex, ``0 .. k-1`` numbered in the order of each patch's
        smallest vertex index; ``-1`` for vertices outside the mask or in a dropped patch.
    """
    n = check_int(n_vertices, name="n_vertices", minimum=0)
    m = check_vertex_mask(mask, n, name="mask")
    size_min = check_int(min_size, name="min_size", minimum=1)
    labels = np.full(n, -1, dtype=np.int64)
    idx = np.flatnonzero(m)
    if idx.size == 0:
        vertex_adjacency(F, n)  # F is validated even when there is nothing to label
        return labels
    A = sp.csr_matrix(vertex_adjacency(F, n)[idx][:, idx])
    _, comp = connected_components(A, directed=False)
    # renumber: drop small patches, order by smallest member (idx is increasing)
    counts = np.bincount(comp)
    keep = counts >= size_min
    first = np.full(len(counts), np.iinfo(np.int64).max)
    np.minimum.at(first, comp, np.arange(len(comp)))
    order = np.argsort(first, kind="stable")
    new = np.full(len(counts), -1, dtype=np.int64)
    kept = order[keep[order]]
    new[kept] = np.arange(len(kept))
    labels[idx] = new[comp]
    return labels

"""studiocap's geometry layer: meshes, Laplacians, cameras, rendering, the body model,
silhouette fitting and colour-consistency refinement.

Pure functions on ``(V, F)`` arrays (V ``(n, 3)`` float64 [m], F ``(m, 3)`` int64,
counter-clockwise seen from outside). The toolkit imports no sibling package.
"""

"""Dynamic shape refinement of Sect. 7: seed displacements and Laplace interpolation of patches."""

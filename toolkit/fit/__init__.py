"""Silhouette analysis-by-synthesis fitting of Sect. 6: skeleton adaptation, pose, spatio-temporal FFD."""

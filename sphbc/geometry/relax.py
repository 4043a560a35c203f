"""Particle relaxation: interior particles move towards a uniform distribution, boundary particles fixed.

Lloyd's iteration (Du, Faber & Gunzburger, SIAM Review 41, 1999): each interior particle moves to the
centroid of its Voronoi cell clipped to the domain, measured on the sub-cells the volumes use; the
fixed boundary particles shape the cells near the wall, as the boundary does in the body-fitted
relaxation of SPHinXsys (Zhu, Zhang & Hu, Comput. Phys. Commun. 265, 2021).
"""
import numpy as np
from scipy.spatial import cKDTree

ITERATIONS = 30


def relax_interior(boundary, interior, sub, dx, margin, iterations=ITERATIONS):
    """Interior positions after ``iterations`` Lloyd steps, each kept ``margin * dx`` inside the boundary."""
    nb, d = boundary.x.shape
    for _ in range(iterations):
        x = np.concatenate([boundary.x, interior])
        owner = cKDTree(x).query(sub, workers=-1)[1]
        count = np.bincount(owner, minlength=len(x))[nb:]
        centroid = np.stack([np.bincount(owner, sub[:, a], len(x))[nb:] for a in range(d)], axis=1)
        moved = count > 0
        interior = interior.copy()
        interior[moved] = centroid[moved] / count[moved, None]
        dist, side = boundary.distance_and_side(interior, margin * dx)
        close = np.flatnonzero(dist < margin * dx)
        near = boundary.tree.query(interior[close])[1]
        interior[close] -= (side[close] + margin * dx)[:, None] * boundary.sample_normal[near]
    return interior

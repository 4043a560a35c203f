"""Particle relaxation: interior particles move towards a uniform distribution, boundary particles fixed.

Lloyd's iteration (Du, Faber & Gunzburger, SIAM Review 41, 1999): each interior particle moves to the
centroid of its Voronoi cell clipped to the domain, measured on the sub-cells the volumes use; the
fixed boundary particles shape the cells near the wall, as the boundary does in the body-fitted
relaxation of SPHinXsys (Zhu, Zhang & Hu, Comput. Phys. Commun. 265, 2021).
"""
import numpy as np
from scipy.spatial import cKDTree

ITERATIONS = 30


def relax_interior(boundary, interior, sub, dx, margin, iterations=ITERATIONS, weight=None):
    r"""Interior positions after ``iterations`` Lloyd steps, each kept ``margin`` times the spacing inside the
    boundary: each particle moves to :math:`\sum_q w_q x_q / \sum_q w_q` over the sub-cell centres ``sub`` nearest
    to it. ``dx`` is the spacing, or a function of the points (a graded spacing); ``weight`` (m,) the sub-cells'
    :math:`w_q` (their volume times the density; default equal)."""
    nb, d = boundary.x.shape
    weight = np.ones(len(sub)) if weight is None else weight
    for _ in range(iterations):
        x = np.concatenate([boundary.x, interior])
        owner = cKDTree(x).query(sub, workers=-1)[1]
        total = np.bincount(owner, weight, len(x))[nb:]
        centroid = np.stack([np.bincount(owner, weight * sub[:, a], len(x))[nb:] for a in range(d)], axis=1)
        moved = total > 0
        interior = interior.copy()
        interior[moved] = centroid[moved] / total[moved, None]
        gap = margin * (dx(interior) if callable(dx) else np.full(len(interior), dx))
        dist, side = boundary.distance_and_side(interior, gap.max(initial=0.0))
        close = np.flatnonzero(dist < gap)
        near = boundary.tree.query(interior[close])[1]
        interior[close] -= (side[close] + gap[close])[:, None] * boundary.sample_normal[near]
    return interior

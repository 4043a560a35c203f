"""Manufactured solutions on any particle set: a quadratic (exact for consistent + lsq2) and a smooth field,
with Dirichlet on some tags and Robin on the others (T_inf matching each face's own normal); and a measure
of how even a layout is next to its walls."""
import numpy as np
from scipy.spatial import cKDTree

import sphbc

H = 2.0


class Field:
    """T(x), grad T(x) and laplacian(x) of a closed-form field in d dimensions."""

    def __init__(self, kind, dim):
        self.kind, self.dim = kind, dim
        self.A = np.array([[1.0, -0.5, 0.2], [-0.5, 0.5, 0.1], [0.2, 0.1, -0.3]])[:dim, :dim]
        self.b = np.array([1.0, 2.0, -1.0])[:dim]
        self.w = np.array([1.3, 0.7, 1.1])[:dim]

    def T(self, x):
        if self.kind == "quadratic":
            return 1 + x @ self.b + np.einsum("ni,ij,nj->n", x, self.A, x)
        return np.sin(x @ self.w) + np.cos(x @ self.b / 2)

    def grad(self, x):
        if self.kind == "quadratic":
            return self.b + 2 * x @ self.A
        return np.cos(x @ self.w)[:, None] * self.w - 0.5 * np.sin(x @ self.b / 2)[:, None] * self.b

    def laplacian(self, x):
        if self.kind == "quadratic":
            return np.full(len(x), 2 * np.trace(self.A))
        return -np.sin(x @ self.w) * (self.w @ self.w) - 0.25 * np.cos(x @ self.b / 2) * (self.b @ self.b)


def conditions(ps, field, dirichlet):
    """Dirichlet on the tags in ``dirichlet``, Robin (h = H, lsq2) on the others with T_inf from each face's normal."""
    bc = {}
    for tag in ps.tag_names:
        if tag in dirichlet:
            bc[tag] = sphbc.Dirichlet(value=lambda x, t: field.T(x))
            continue
        rows = np.flatnonzero(ps.face_tag == tag)
        if len(np.unique(ps.face_particle[rows])) != len(rows):
            raise AssertionError(f"tag {tag!r} has two faces on one particle; give each face its own tag")
        tree, normal = cKDTree(ps.x[ps.face_particle[rows]]), ps.face_normal[rows]

        def t_inf(x, t, tree=tree, normal=normal):
            n = normal[tree.query(x)[1]]
            return field.T(x) + np.einsum("nd,nd->n", field.grad(x), n) / H

        bc[tag] = sphbc.Robin(h=H, T_inf=t_inf, closure="lsq2")
    return bc


def steady_error(ps, kind="quadratic", dirichlet=(), **options):
    """Max error of the steady solution against the field, relative to the field's range."""
    field = Field(kind, ps.dim)
    pb = sphbc.HeatProblem(ps, boundary=conditions(ps, field, dirichlet), laplacian="consistent",
                           closure="lsq2", source=lambda x, t: -field.laplacian(x), **options)
    exact = field.T(ps.x)
    return np.abs(sphbc.solve_steady(pb).T[-1] - exact).max() / np.ptp(exact)


def near_wall_spread(ps):
    """How even a layout is next to the walls: the spread (std) of each interior particle's nearest-neighbour
    distance over the mean of those of its 8 nearest particles, among the interior particles within 2 spacings
    of the boundary particles (local, so that a graded spacing is not counted)."""
    d, near = cKDTree(ps.x).query(ps.x, 9)
    local = d[:, 1] / d[near[:, 1:], 1].mean(axis=1)
    wall = cKDTree(ps.x[ps.boundary]).query(ps.x[ps.interior])[0] < 2 * ps.spacing[ps.interior]
    return local[ps.interior][wall].std()

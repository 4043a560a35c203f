r"""The discrete system of a heat problem (METHOD.md section 5).

With the closures :math:`T = P T_{int} + p(t)` the interior temperatures obey the linear system
:math:`dT_{int}/dt = K T_{int} + f(t)`, :math:`K = D^{-1} L P`, :math:`f = D^{-1} (L p(t) + Q)`,
:math:`D = \rho c`, L the interior rows of the operator for :math:`\nabla\cdot(k\nabla T)`.
"""
import time

import numpy as np
from scipy import sparse

from . import operators
from .boundary import Faces, StencilBuilder
from .registry import get


class LinearSystem:
    """dT_int/dt = K(t) T_int + f(t) for a :class:`HeatProblem`, and T = P(t) T_int + p(t)."""

    def __init__(self, problem):
        self.problem = pb = problem
        self.linear_solver = pb.linear_solver
        ps = pb.particles
        self.interior = ps.interior
        self.n = ps.n
        start = time.perf_counter()
        pairs = operators.pairs(ps.x, ps.volume, pb.smoothing_length, pb.kernel, rows=self.interior,
                                conductivity=pb.conductivity, n_threads=pb.n_threads)
        rho_c = (pb.density * pb.heat_capacity)[self.interior]
        self.L = sparse.diags_array(1.0 / rho_c) @ pb.laplacian.assemble(pairs)
        self._build = StencilBuilder(ps.x, ps.volume, ~ps.is_boundary, pb.smoothing_length, pb.kernel, pb.n_threads)
        self._faces_setup()
        self.time_dependent_matrix = any(bc.time_dependent for bc in pb.boundary.values())
        self.time_dependent_offsets = (self.time_dependent_matrix
                                       or any(bc.time_dependent_data for bc in pb.boundary.values()))
        self.time_dependent_forcing = callable(pb.source) or self.time_dependent_offsets
        self._cache = {}
        self._constant = {}           # offsets and forcing, where they do not change in time
        self.matrix(0.0)
        self.setup_seconds = time.perf_counter() - start

    def _faces_setup(self):
        """Group the face table by condition, and the flux particles by the closure that closes them."""
        ps, pb = self.problem.particles, self.problem
        self.tag_faces = {tag: np.flatnonzero(ps.face_tag == tag) for tag in ps.tag_names}
        dirichlet_face = self.condition_coefficients(0.0)[1] == 0
        self.dirichlet = np.unique(ps.face_particle[dirichlet_face])
        self.flux_faces = np.flatnonzero(~np.isin(ps.face_particle, self.dirichlet))
        self.flux = np.unique(ps.face_particle[self.flux_faces])
        self.flux_row = np.searchsorted(self.flux, ps.face_particle[self.flux_faces])
        order = np.argsort(self.flux_row, kind="stable")
        self.flux_col = np.empty(len(order), int)
        self.flux_col[order] = np.arange(len(order)) - np.searchsorted(self.flux_row[order], self.flux_row[order])
        self.n_slots = int(self.flux_col.max(initial=-1)) + 1
        chosen = self._closure_per_particle(ps.face_tag[self.flux_faces])
        self.groups = {name: np.flatnonzero(chosen == name) for name in sorted(set(chosen))}
        specs = {_closure_name(pb.closure): pb.closure}
        specs.update({_closure_name(bc.closure): bc.closure for bc in pb.boundary.values() if bc.closure is not None})
        self.closures = {name: get("closure", specs[name]) for name in self.groups}
        for name, closure in self.closures.items():
            if closure.planar_only:
                self._check_planar(name, self.groups[name])

    def _closure_per_particle(self, face_tags):
        """Closure name of every flux particle: a closure named on a condition wins over the problem's
        default, also at the corners and edges that face shares; two different named closures meeting
        at one particle are an error."""
        pb = self.problem
        chosen = np.full(len(self.flux), _closure_name(pb.closure), dtype=object)
        named = np.array([pb.boundary[tag].closure is not None for tag in face_tags], dtype=bool)
        if named.any():
            names = np.array([_closure_name(pb.boundary[tag].closure) for tag in face_tags[named]], dtype=object)
            labels, code = np.unique(names, return_inverse=True)
            rows = self.flux_row[named]
            pairs = np.unique(rows * len(labels) + code)
            clash = np.flatnonzero(np.bincount(pairs // len(labels), minlength=len(self.flux)) > 1)
            if clash.size:
                raise ValueError(f"boundary particle {int(self.flux[clash[0]])} lies on faces whose conditions name "
                                 f"different closures; name the same closure on conditions that meet")
            chosen[rows] = labels[code]
        return chosen

    def _check_planar(self, name, rows):
        """Every face with a particle closed by ``name`` (flux rows ``rows``) must be planar."""
        ps = self.problem.particles
        closed = self.flux_faces[np.isin(self.flux_row, rows)]
        for tag in set(ps.face_tag[closed]):
            normals = ps.face_normal[self.tag_faces[tag]]
            if np.abs(normals - normals[0]).max(initial=0.0) > 1e-8:
                raise ValueError(f"closure {name!r} needs planar walls, but face {tag!r} is curved; "
                                 f"use esmaili, mls1d or lsq2 there")

    def condition_coefficients(self, t):
        """(alpha, beta, gamma) of every row of the face table at time t: alpha T + beta dT/dn = gamma."""
        ps, pb = self.problem.particles, self.problem
        alpha = np.empty(len(ps.face_particle))
        beta, gamma = np.empty_like(alpha), np.empty_like(alpha)
        for tag, faces in self.tag_faces.items():
            idx = ps.face_particle[faces]
            coefs = pb.boundary[tag].coefficients(ps.x[idx], t, pb.conductivity[idx], idx)
            alpha[faces], beta[faces], gamma[faces] = (np.broadcast_to(np.asarray(c, float), (len(faces),))
                                                       for c in coefs)
        return alpha, beta, gamma

    def _face_coefficients(self, t):
        """(a, g) of every flux face at time t (n.grad T = a T + g), and the Dirichlet particles' values."""
        ps = self.problem.particles
        alpha, beta, gamma = self.condition_coefficients(t)
        flux = self.flux_faces
        if (beta[flux] == 0).any():
            raise ValueError("a boundary condition switched between Dirichlet and flux form in time")
        dirichlet_value = np.zeros(ps.n)
        count = np.zeros(ps.n)
        dface = np.flatnonzero(np.isin(ps.face_particle, self.dirichlet) & (beta == 0))
        np.add.at(dirichlet_value, ps.face_particle[dface], gamma[dface] / alpha[dface])
        np.add.at(count, ps.face_particle[dface], 1)
        return -alpha[flux] / beta[flux], gamma[flux] / beta[flux], dirichlet_value[self.dirichlet] / \
            count[self.dirichlet]

    def _slots(self, values, rows):
        out = np.zeros((len(rows), max(self.n_slots, 1)))
        local = np.searchsorted(rows, self.flux_row)
        keep = np.isin(self.flux_row, rows)
        out[local[keep], self.flux_col[keep]] = values[keep]
        return out

    def closure_rows(self, t):
        """(P (N, n_int) sparse, G (n_flux, F)) at time t: T = P T_int + p(t), p_flux = sum_f G_f g_f."""
        ps = self.problem.particles
        a, _, _ = self._face_coefficients(t)
        d = ps.dim
        normal_all = ps.face_normal[self.flux_faces]
        column = np.full(ps.n, -1)
        column[self.interior] = np.arange(len(self.interior))
        rows_i, cols_i, vals = [self.interior], [np.arange(len(self.interior))], [np.ones(len(self.interior))]
        G = np.zeros((len(self.flux), max(self.n_slots, 1)))
        for name, rows in self.groups.items():
            normal = np.zeros((len(rows), max(self.n_slots, 1), d))
            for c in range(d):
                normal[..., c] = self._slots(normal_all[:, c], rows)
            faces = Faces(normal, self._slots(a, rows), self._slots(np.ones_like(a), rows) > 0)
            indptr, indices, data, G_rows = self.closures[name].rows(self._build, self.flux[rows], faces)
            if not (np.isfinite(data).all() and np.isfinite(G_rows).all()):
                raise ValueError(f"closure {name!r} produced non-finite weights; check the normals and hdx")
            rows_i.append(np.repeat(self.flux[rows], np.diff(indptr)))
            cols_i.append(column[indices])
            vals.append(data)
            G[rows] = G_rows
        P = sparse.csr_array((np.concatenate(vals), (np.concatenate(rows_i), np.concatenate(cols_i))),
                             shape=(ps.n, len(self.interior)))
        return P, G

    def _at(self, t):
        key = t if self.time_dependent_matrix else None
        if key not in self._cache:
            if self.time_dependent_matrix:
                self._cache.clear()
            P, G = self.closure_rows(t)
            self._cache[key] = (P, G, (self.L @ P).tocsr())
        return self._cache[key]

    def _once(self, name, varies, compute, t):
        """``compute(t)``, or its value at the first call where it does not vary in time."""
        if varies:
            return compute(t)
        if name not in self._constant:
            self._constant[name] = compute(t)
            self._constant[name].flags.writeable = False
        return self._constant[name]

    def offsets(self, t):
        """p(t) (N,): the part of the boundary temperatures that does not depend on T_int."""
        return self._once("offsets", self.time_dependent_offsets, self._offsets, t)

    def _offsets(self, t):
        G = self._at(t)[1]
        _, g, dvalue = self._face_coefficients(t)
        p = np.zeros(self.n)
        p[self.flux] = (G * self._slots(g, np.arange(len(self.flux)))).sum(axis=1)
        p[self.dirichlet] = dvalue
        return p

    def matrix(self, t):
        """K(t) (n_int, n_int) CSR."""
        return self._at(t)[2]

    def forcing(self, t):
        """f(t) (n_int,)."""
        return self._once("forcing", self.time_dependent_forcing, self._forcing, t)

    def _forcing(self, t):
        pb = self.problem
        f = self.L @ self.offsets(t)
        if pb.source is not None:
            x = pb.particles.x[self.interior]
            Q = pb.source(x, t) if callable(pb.source) else pb.source
            rho_c = (pb.density * pb.heat_capacity)[self.interior]
            f = f + np.broadcast_to(np.asarray(Q, float), f.shape) / rho_c
        return f

    def rhs(self, t, y):
        """K(t) y + f(t)."""
        return self.matrix(t) @ y + self.forcing(t)

    def expand(self, y, t, rows=None):
        """All temperatures T = P(t) y + p(t), or only those of the particles ``rows``."""
        if rows is None:
            return self._at(t)[0] @ y + self.offsets(t)
        return self._at(t)[0][rows] @ y + self.offsets(t)[rows]


def _closure_name(spec):
    return spec if isinstance(spec, str) else getattr(spec, "name", repr(spec))



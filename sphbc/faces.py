r"""The closure rows of a problem's boundary particles: :math:`T = P y + p(t)` from the interior temperatures y
(METHOD.md section 5), a condensation of the boundary unknowns.

The face table is grouped by condition (Dirichlet particles take their values; the others are closed by the
closure their conditions or the discretisation name), and each interface pair is coupled through its contact
resistance (:meth:`FaceClosures.interface_coupling`).
"""
import warnings

import numpy as np
from scipy import sparse

from .materials import difference_step
from .messages import plain, user_level
from .registry import get, plugin_name
from .stencils import Faces, StencilBuilder


class FaceClosures:
    """T = P(t) y + p(t) for the boundary particles of ``problem`` under a closure spec ``closure`` (the
    discretisation's default; a condition may name its own), with stencils of the kernel ``kernel`` and the
    smoothing lengths ``h`` among the interior particles (of the same material). ``closure_support`` (N,) multiplies
    the closures' supports per particle (:meth:`widen`)."""

    def __init__(self, problem, closure, kernel, h, n_threads, closure_support=None):
        self.problem = pb = problem
        ps = pb.particles
        self.interior = ps.interior
        self.n = ps.n
        self.build = StencilBuilder(ps.x, ps.volume, ~ps.is_boundary, h, kernel, n_threads, ps.material_group)
        if closure_support is not None:
            self.build.widen(np.arange(ps.n), closure_support)
        dirichlet_face = pb.condition_coefficients(0.0, pb.initial)[1] == 0
        self.dirichlet = np.unique(ps.face_particle[dirichlet_face])
        # where an interface meets a Dirichlet face both sides take the wall's value, and the interface is not coupled
        fixed = np.isin(ps.interface_pairs, self.dirichlet)
        one_sided = np.flatnonzero(fixed.any(axis=1) & ~fixed.all(axis=1))
        if len(one_sided):
            i = ps.interface_pairs[one_sided[0]]
            raise ValueError(f"an interface particle at {plain(np.round(ps.x[i[0]], 12))} lies on a Dirichlet face of "
                             f"one side only: give both sides' faces there the same kind of condition")
        self.coupled_pairs = ps.interface_pairs[~fixed.any(axis=1)]
        self.interface_faces = np.flatnonzero(np.isin(ps.face_tag, list(pb.interfaces))
                                              & ~np.isin(ps.face_particle, self.dirichlet))
        self.flux_faces = np.flatnonzero(~np.isin(ps.face_particle, self.dirichlet))
        self.flux = np.unique(ps.face_particle[self.flux_faces])
        self.flux_row = np.searchsorted(self.flux, ps.face_particle[self.flux_faces])
        order = np.argsort(self.flux_row, kind="stable")
        self.flux_col = np.empty(len(order), int)
        self.flux_col[order] = np.arange(len(order)) - np.searchsorted(self.flux_row[order], self.flux_row[order])
        self.n_slots = int(self.flux_col.max(initial=-1)) + 1
        self._interface_setup()
        chosen = self._closure_per_particle(ps.face_tag[self.flux_faces], closure)
        self.groups = {name: np.flatnonzero(chosen == name) for name in sorted(set(chosen))}
        specs = {}
        for spec in [closure] + [bc.closure for bc in pb.boundary.values() if bc.closure is not None]:
            kept = specs.setdefault(plugin_name(spec), spec)
            if kept is not spec and kept != spec:
                raise ValueError(f"two different closures are named {plugin_name(spec)!r} (the discretisation's "
                                 f"and a condition's): give the same one, or register the other under its own name")
        self.closures = {name: get("closure", specs[name]) for name in self.groups}
        for name, closure in self.closures.items():
            if closure.planar_only:
                if pb.anisotropic:
                    raise ValueError(f"closure {name!r} mirrors across the wall, but with a conductivity tensor the "
                                     f"flux conditions act along the co-normal K n; use lsq2, esmaili or mls1d")
                self._check_planar(name, self.groups[name])
            elif pb.anisotropic and not closure.exact_for_linear_fields:
                warnings.warn(f"closure {name!r} takes the derivative along the co-normal K n from a stencil made for "
                              f"the normal: with this conductivity tensor it converges slowly (below first order); "
                              f"use lsq2 (second order) or esmaili_corrected (first order)", stacklevel=user_level())

    def _interface_setup(self):
        """For every interface pair (a, b): the flux slot (row, column) of each side's interface face."""
        ps = self.problem.particles
        position = np.full(len(ps.face_particle), -1)
        position[self.flux_faces] = np.arange(len(self.flux_faces))
        at = position[self.interface_faces]
        owner = ps.face_particle[self.interface_faces]
        shared, count = np.unique(owner, return_counts=True)
        if (count > 1).any():
            i = shared[np.argmax(count > 1)]
            tags = sorted(set(ps.face_tag[self.interface_faces[owner == i]]))
            raise ValueError(f"three or more materials meet at {plain(np.round(ps.x[i], 12))}: particle {int(i)} of "
                             f"material {ps.material[i]!r} lies on the interfaces {', '.join(map(repr, tags))}; a "
                             f"particle on two interfaces needs laplacian='voronoi' (the closures take one interface "
                             f"each), or keep the materials' junctions apart by at least 2 dx")
        side = {int(i): k for i, k in zip(owner, at)}
        self.interface_slots = np.array([[side[int(i)], side[int(j)]] for i, j in self.coupled_pairs],
                                        dtype=int).reshape(-1, 2)

    def interface_coupling(self, t, G, face_k):
        r"""C (N, N) sparse with T = C (P y + p) on the interface particles (identity elsewhere), or None;
        ``face_k`` the conductivities of the face table's rows (:meth:`HeatProblem.face_conductivity`).

        Each side's closure takes its interface face as a flux face, :math:`T_a = r_a - (G_a/eta_a) q`,
        :math:`T_b = r_b + (G_b/eta_b) q`, q the heat flux from a to b (r the rest of the closure
        row, :math:`eta = |K n|`); with :math:`q = (T_a - T_b)/R` (R = 0: perfect contact)
        :math:`q = (r_a - r_b)/D`, :math:`D = R + G_a/eta_a + G_b/eta_b`.
        """
        ps, pb = self.problem.particles, self.problem
        if not len(self.coupled_pairs):
            return None
        k = face_k[self.flux_faces]
        slot = self.interface_slots
        g = G[self.flux_row[slot], self.flux_col[slot]] / k[slot]           # (M, 2): G / beta of each side
        a, b = self.coupled_pairs[:, 0], self.coupled_pairs[:, 1]
        R = np.zeros(len(a))
        for name, contact in pb.interfaces.items():
            mine = np.flatnonzero(ps.face_tag[self.flux_faces[slot[:, 0]]] == name)
            R[mine] = contact.resistance(ps.x[a[mine]], t, ps.index[a[mine]])
        D = R + g.sum(axis=1)
        if not (D > 0).all():
            at = ps.x[a[np.argmin(D)]]
            raise ValueError(f"the interface closure at {plain(np.round(at, 12))} is degenerate (a side's closure "
                             f"takes the flux with the wrong sign or not at all): a body is too thin there for dx "
                             f"(use a smaller dx), or the interface normals are wrong")
        w = g / D[:, None]
        rows = np.concatenate([a, a, b, b])
        cols = np.concatenate([a, b, a, b])
        vals = np.concatenate([-w[:, 0], w[:, 0], w[:, 1], -w[:, 1]])
        return sparse.identity(self.n, format="csr") + sparse.csr_array((vals, (rows, cols)), shape=(self.n, self.n))

    def _closure_per_particle(self, face_tags, default):
        """Closure name of every flux particle: a closure named on a condition wins over the problem's
        default, also at the corners and edges that face shares; two different named closures meeting
        at one particle are an error."""
        pb = self.problem
        chosen = np.full(len(self.flux), plugin_name(default), dtype=object)
        named = np.array([tag in pb.boundary and pb.boundary[tag].closure is not None for tag in face_tags], dtype=bool)
        if named.any():
            names = np.array([plugin_name(pb.boundary[tag].closure) for tag in face_tags[named]], dtype=object)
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
            normals = ps.face_normal[self.problem.tag_faces[tag]]
            if np.abs(normals - normals[0]).max(initial=0.0) > 1e-8:
                raise ValueError(f"closure {name!r} needs planar walls, but face {tag!r} is curved; "
                                 f"use esmaili, mls1d or lsq2 there")

    def coefficients(self, t, T=None):
        """(a, g) of every flux face at time t (n.grad T = a T + g), and the Dirichlet particles' values.

        With temperatures T (N,) the conditions are linearised there (Newton): n.grad T = phi(T_b) with
        phi = (gamma - alpha T_b) / beta, a = phi'(T_b) by a forward difference (a condition is never asked below
        the temperatures it is linearised at: radiation refuses T < 0), g = phi(T_b) - a T_b.
        """
        ps, pb = self.problem.particles, self.problem
        alpha, beta, gamma = pb.condition_coefficients(t, T)
        flux = self.flux_faces
        if (beta[flux] == 0).any():
            raise ValueError("a boundary condition switched between Dirichlet and flux form in time")
        if T is not None:
            Tb = T[ps.face_particle[flux]]
            step = difference_step(pb.temperature_scale)
            shifted = T.copy()
            shifted[ps.face_particle[flux]] += step                        # a particle's faces share its step
            al, be, ga = pb.condition_coefficients(t, shifted)
            phi = (gamma[flux] - alpha[flux] * Tb) / beta[flux]
            a = ((ga[flux] - al[flux] * (Tb + step)) / be[flux] - phi) / step
            return a, phi - a * Tb, self._dirichlet_values(alpha, beta, gamma)
        return -alpha[flux] / beta[flux], gamma[flux] / beta[flux], self._dirichlet_values(alpha, beta, gamma)

    def _dirichlet_values(self, alpha, beta, gamma):
        """The Dirichlet particles' values: the mean over their Dirichlet faces."""
        ps = self.problem.particles
        dirichlet_value = np.zeros(ps.n)
        count = np.zeros(ps.n)
        dface = np.flatnonzero(np.isin(ps.face_particle, self.dirichlet) & (beta == 0))
        np.add.at(dirichlet_value, ps.face_particle[dface], gamma[dface] / alpha[dface])
        np.add.at(count, ps.face_particle[dface], 1)
        return dirichlet_value[self.dirichlet] / count[self.dirichlet]

    def _slots(self, values, rows):
        out = np.zeros((len(rows), max(self.n_slots, 1)))
        local = np.searchsorted(rows, self.flux_row)
        keep = np.isin(self.flux_row, rows)
        out[local[keep], self.flux_col[keep]] = values[keep]
        return out

    def rows(self, t, a=None, T=None):
        """(P (N, n_int) sparse, G (n_flux, F), C) at time t: T = P T_int + p(t), p = C p_0 with p_0 on the flux
        particles sum_f G_f g_f (:meth:`offsets`; C: :meth:`interface_coupling`, None without interfaces); ``a``
        the flux faces' a, by default the conditions' at t; ``T`` the temperatures the conductivity is taken at
        (default the initial ones)."""
        ps = self.problem.particles
        a = self.coefficients(t)[0] if a is None else a
        d = ps.dim
        face_k, direction = self.problem.face_conductivity(t, T)
        normal_all = direction[self.flux_faces]
        column = np.full(ps.n, -1)
        column[self.interior] = np.arange(len(self.interior))
        rows_i, cols_i, vals = [self.interior], [np.arange(len(self.interior))], [np.ones(len(self.interior))]
        G = np.zeros((len(self.flux), max(self.n_slots, 1)))
        for name, rows in self.groups.items():
            normal = np.zeros((len(rows), max(self.n_slots, 1), d))
            for c in range(d):
                normal[..., c] = self._slots(normal_all[:, c], rows)
            faces = Faces(normal, self._slots(a, rows), self._slots(np.ones_like(a), rows) > 0)
            indptr, indices, data, G_rows = self.closures[name].rows(self.build, self.flux[rows], faces)
            if not (np.isfinite(data).all() and np.isfinite(G_rows).all()):
                raise ValueError(f"closure {name!r} produced non-finite weights; check the normals and hdx")
            rows_i.append(np.repeat(self.flux[rows], np.diff(indptr)))
            cols_i.append(column[indices])
            vals.append(data)
            G[rows] = G_rows
        P = sparse.csr_array((np.concatenate(vals), (np.concatenate(rows_i), np.concatenate(cols_i))),
                             shape=(ps.n, len(self.interior)))
        C = self.interface_coupling(t, G, face_k)
        return (P if C is None else (C @ P).tocsr()), G, C

    def offsets(self, G, g, dirichlet_value, coupling=None):
        """p (N,): G g on the flux particles (coupled across interfaces), the values on the Dirichlet ones,
        0 inside."""
        p = np.zeros(self.n)
        p[self.flux] = (G * self._slots(g, np.arange(len(self.flux)))).sum(axis=1)
        p[self.dirichlet] = dirichlet_value
        return p if coupling is None else coupling @ p

    def widen(self, particles, factor):
        """Closures ``factor`` times wider around ``particles`` from now on."""
        self.build.widen(particles, factor)

    def closing(self, P, weight):
        """The flux particles whose closure rows P (N, n_int) take an interior particle where ``weight`` (n_int,)
        is at least a fifth of its largest."""
        P = sparse.csc_array(P)[:, np.flatnonzero(weight >= 0.2 * weight.max())]
        return np.intersect1d(P.tocoo().row, self.flux)

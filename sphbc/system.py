r"""The discrete system of a heat problem (METHOD.md section 5).

With the closures :math:`T = P T_{int} + p(t)` the interior temperatures obey the linear system
:math:`dT_{int}/dt = K T_{int} + f(t)`, :math:`K = D^{-1} L P`, :math:`f = D^{-1} (L p(t) + Q)`,
:math:`D = \rho c`, L the interior rows of the operator for :math:`\nabla\cdot(k\nabla T)`.
"""
import dataclasses
import time
import warnings

import numpy as np
from scipy import sparse
from scipy.sparse.linalg import ArpackError, ArpackNoConvergence, eigs

from . import operators
from .stencils import Faces, StencilBuilder
from .integrators import StabilityError, System
from .linear_solvers import narrow
from .materials import difference_step
from .messages import plain
from .registry import get


class LinearSystem(System):
    """dT_int/dt = K(t) T_int + f(t) for a :class:`HeatProblem`, and T = P(t) T_int + p(t).

    Properties of (x, t) are honoured at every time: L(t), the closures and K(t) are rebuilt there. ``rows``
    (interior particles, sorted) limits the rows of K and f to theirs (a rank's own, in a distributed run);
    by default all interior particles have theirs (K square), and the set-up repairs or refuses growing modes
    (:meth:`_check_stability`). ``closure_support`` (N,) multiplies the closures' supports per particle: a
    distributed rank takes those of the whole set's check (:func:`closure_support`)."""

    nonlinear = False
    comm, index, n_ranks = None, None, 1     # a rank's part of a distributed run (:mod:`sphbc.distributed`)
    stability_check_limit = 1e5              # interior unknowns up to which the set-up looks for growing modes
    repair_factors = (1.5,) * 4              # support widenings (cumulated) tried on a growing mode's closures

    def __init__(self, problem, rows=None, closure_support=None):
        self.problem = pb = problem
        self.linear_solver = pb.linear_solver
        ps = pb.particles
        self.interior = ps.interior
        self.rows = self.interior if rows is None else rows
        self.n = ps.n
        start = time.perf_counter()
        pairs = operators.pairs(ps.x, ps.volume, pb.smoothing_length, pb.kernel, rows=self.rows,
                                n_threads=pb.n_threads)          # each use sets its conductivity (conduction)
        self.group = pb.material_group
        self._setup(pairs if self.group is None else operators.within(pairs, self.group))
        self._build = StencilBuilder(ps.x, ps.volume, ~ps.is_boundary, pb.smoothing_length, pb.kernel, pb.n_threads,
                                     self.group)
        if closure_support is not None:
            self._build.widen(np.arange(ps.n), closure_support)
        self._faces_setup()
        self.time_dependent_matrix = (pb.time_dependent_properties
                                      or any(bc.time_dependent for bc in pb.boundary.values())
                                      or any(c.time_dependent for c in pb.interfaces.values()))
        self.time_dependent_offsets = (self.time_dependent_matrix
                                       or any(bc.time_dependent_data for bc in pb.boundary.values()))
        self.time_dependent_forcing = ((pb.source is not None and pb.source.time_dependent)
                                       or self.time_dependent_offsets)
        self._cache = {}
        self._constant = {}           # offsets and forcing, where they do not change in time
        self.matrix(0.0)
        if rows is None:
            self._check_stability()
        if not (self.nonlinear or self.time_dependent_forcing):
            self.forcing(0.0)
            self._drop_conduction()
        self.setup_seconds = time.perf_counter() - start

    def _check_stability(self):
        """Repair or refuse K(0) with a growing mode (:func:`growing_mode`), for a nonlinear problem its Jacobian
        at the initial field: the boundary particles whose closures take the mode's particles get a support
        ``repair_factors`` times wider (cumulated), as the closures give particles with too few neighbours; a mode
        that survives is a ValueError naming where. Skipped where a flux condition feeds heat back (n.grad T =
        a T + g with a > 0): the problem itself may grow then, and the run's bounds check stops it. A source with
        dQ/dT > 0 lets the problem grow at most at the rate max (dQ/dT)/(rho c) (energy estimate), so only modes
        growing faster count."""
        pb = self.problem
        T = pb.initial if self.nonlinear else None
        if len(self.interior) > self.stability_check_limit or (self._face_coefficients(0.0, T)[0] > 0).any():
            return
        physical = 0.0
        if self.nonlinear and pb.source is not None:
            rate = pb.source.derivative(0.0, T, pb.temperature_scale) / pb.heat_capacity_per_volume(0.0, T)
            physical = rate[self.interior].max(initial=0.0)
        for factor in self.repair_factors + (None,):
            mode = growing_mode(self.matrix(0.0), above=physical)
            if mode is None:
                return
            if factor is not None:
                self._build.widen(self._closing(mode[1]), factor)
                self._cache.clear()
                self._constant.clear()
        x = pb.particles.x[self.interior[np.argsort(-mode[1])[:3]]]
        raise ValueError(f"the discrete operator is unstable: it has an eigenvalue {mode[0].real:.4g} 1/s with a "
                         f"positive real part (a transient run grows without bound), concentrated on the particles at "
                         f"{plain(np.round(x, 12))}; wider closure supports there did not help: use a larger hdx "
                         f"(e.g. 1.5), relax=True when making the particles, a smaller dx, or another closure")

    def _closing(self, weight):
        """The flux particles whose closure rows (at the initial field) take an interior particle where
        ``weight`` (n_int,) is at least a fifth of its largest."""
        P = self.close(self._guess[self.interior], 0.0)[1] if self.nonlinear else self._at(0.0)[0]
        P = sparse.csc_array(P)[:, np.flatnonzero(weight >= 0.2 * weight.max())]
        return np.intersect1d(P.tocoo().row, self.flux)

    def _setup(self, pairs):
        self._pairs = pairs
        self.L = self._divided(self.conduction(0.0), 0.0)
        if not self.problem.time_dependent_properties:
            self._pairs = None                                   # kept only to rebuild L(t)

    def _drop_conduction(self):
        """Free L (as large as K) once K and f are built and neither changes in time."""
        P, G, K, _, C = self._cache[None]
        self._cache[None], self.L = (P, G, K, None, C), None

    def _divided(self, operator, t, T=None):
        """diag(1 / rho c) of the rows times ``operator``."""
        return narrow(sparse.diags_array(1.0 / self.problem.heat_capacity_per_volume(t, T)[self.rows]) @ operator)

    def conduction(self, t, T=None):
        """The rows of div(k grad .) (not divided by rho c) with k at time t and temperatures T."""
        pb = self.problem
        k = pb.properties["conductivity"](t, pb.initial if T is None else T)
        if k.ndim == 3:
            return pb.laplacian.assemble_tensor(self._pairs, k)
        return pb.laplacian.assemble(dataclasses.replace(self._pairs, conductivity=k))

    def _faces_setup(self):
        """Group the face table by condition, and the flux particles by the closure that closes them."""
        ps, pb = self.problem.particles, self.problem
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
        chosen = self._closure_per_particle(ps.face_tag[self.flux_faces])
        self.groups = {name: np.flatnonzero(chosen == name) for name in sorted(set(chosen))}
        specs = {_closure_name(pb.closure): pb.closure}
        specs.update({_closure_name(bc.closure): bc.closure for bc in pb.boundary.values() if bc.closure is not None})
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
                              f"use lsq2 (second order) or esmaili_corrected (first order)", stacklevel=2)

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
                             f"particle on two interfaces is not supported yet: keep the materials' junctions apart "
                             f"by at least 2 dx, or merge two of the materials there")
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

    def _closure_per_particle(self, face_tags):
        """Closure name of every flux particle: a closure named on a condition wins over the problem's
        default, also at the corners and edges that face shares; two different named closures meeting
        at one particle are an error."""
        pb = self.problem
        chosen = np.full(len(self.flux), _closure_name(pb.closure), dtype=object)
        named = np.array([tag in pb.boundary and pb.boundary[tag].closure is not None for tag in face_tags], dtype=bool)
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
            normals = ps.face_normal[self.problem.tag_faces[tag]]
            if np.abs(normals - normals[0]).max(initial=0.0) > 1e-8:
                raise ValueError(f"closure {name!r} needs planar walls, but face {tag!r} is curved; "
                                 f"use esmaili, mls1d or lsq2 there")

    def _face_coefficients(self, t, T=None):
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

    def closure_rows(self, t, a=None, T=None):
        """(P (N, n_int) sparse, G (n_flux, F), C) at time t: T = P T_int + p(t), p = C p_0 with p_0 on the flux
        particles sum_f G_f g_f (C: :meth:`interface_coupling`, None without interfaces); ``a`` the flux
        faces' a, by default the conditions' at t; ``T`` the temperatures the conductivity is taken at
        (default the initial ones)."""
        ps = self.problem.particles
        a = self._face_coefficients(t)[0] if a is None else a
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
            indptr, indices, data, G_rows = self.closures[name].rows(self._build, self.flux[rows], faces)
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

    def _at(self, t):
        """(P, G, K, L, C) at time t (:meth:`closure_rows`), rebuilt where they change in time."""
        key = t if self.time_dependent_matrix else None
        if key not in self._cache:
            if self.time_dependent_matrix:
                self._cache.clear()
            P, G, C = self.closure_rows(t)
            K = L = None
            if not self.nonlinear:                       # a nonlinear system forms its Jacobian itself (function)
                L = self._divided(self.conduction(t), t) if self.problem.time_dependent_properties else self.L
                K = narrow((L @ narrow(P)).tocsr())
            self._cache[key] = (P, G, K, L, C)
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
        _, g, dvalue = self._face_coefficients(t)
        _, G, _, _, C = self._at(t)
        return self.boundary_offsets(G, g, dvalue, C)

    def boundary_offsets(self, G, g, dirichlet_value, coupling=None):
        """p (N,): G g on the flux particles (coupled across interfaces), the values on the Dirichlet ones,
        0 inside."""
        p = np.zeros(self.n)
        p[self.flux] = (G * self._slots(g, np.arange(len(self.flux)))).sum(axis=1)
        p[self.dirichlet] = dirichlet_value
        return p if coupling is None else coupling @ p

    def matrix(self, t):
        """K(t) (n_rows, n_int) CSR (square unless ``rows`` were given)."""
        return self._at(t)[2]

    def forcing(self, t):
        """f(t) (n_rows,)."""
        return self._once("forcing", self.time_dependent_forcing, self._forcing, t)

    def _forcing(self, t):
        pb = self.problem
        f = self._at(t)[3] @ self.offsets(t)
        if pb.source is not None:
            f = f + (pb.source(t) / pb.heat_capacity_per_volume(t))[self.rows]
        return f

    def state(self):
        """What a restart needs besides the integrator's state (nothing for a linear system)."""
        return {}

    def restore(self, state):
        """Continue from a :meth:`state`."""

    def expand(self, y, t, rows=None):
        """All temperatures T = P(t) y + p(t), or only those of the particles ``rows``."""
        if rows is None:
            return self._at(t)[0] @ y + self.offsets(t)
        return self._at(t)[0][rows] @ y + self.offsets(t)[rows]


def closure_support(problem):
    """The factors (N,) by which the stability check of the whole set's serial system widened the closures'
    supports (ones where it widened none or did not check): what each rank of a distributed run takes, so that
    every rank count gives the serial operator."""
    if len(problem.particles.interior) > LinearSystem.stability_check_limit:
        return np.ones(problem.particles.n)
    return (NonlinearSystem if problem.nonlinear else LinearSystem)(problem)._build.h / problem.smoothing_length


def growing_mode(K, above=0.0, count=2, restarts=15, basis=40):
    r"""(lambda, \|v\|) of an eigenvalue of the square sparse K with a real part above ``above`` (>= 0), or None.

    The rightmost eigenvalues: dense up to 400 unknowns, else ARPACK's ``which="LR"`` with a Krylov basis of
    ``basis`` vectors and ``restarts`` restarts (what has not converged is taken as it stands). A mode of
    5e-4 max|K_ii| beside the cluster of slow stable modes of a fine set converges within that budget up to 1e5
    unknowns (the former budget, 10 restarts of 20 vectors, missed modes below about 1e-2 max|K_ii|); a stable
    K takes the whole budget. A candidate counts only if its residual
    :math:`\|K v - \lambda v\| \le Re(\lambda)\|v\|/10`: then K is within that distance of a matrix with the
    eigenvalue :math:`\lambda` (a loose ARPACK estimate proves nothing).
    """
    n = K.shape[0]
    if n == 0:
        return None
    if n <= 400:
        values, vectors = np.linalg.eig(K.toarray())
    else:
        try:
            values, vectors = eigs(K, k=min(count, n - 2), which="LR", tol=1e-6, maxiter=restarts,
                                   ncv=min(n - 1, basis), v0=np.cos(np.arange(n) * 0.7) + 1.5)
        except ArpackNoConvergence as exc:
            values, vectors = exc.eigenvalues, exc.eigenvectors
        except ArpackError:
            return None
    floor = max(1e-9 * np.abs(sparse.csr_array(K).data).max(initial=0.0), above)
    for k in np.argsort(-values.real):
        lam, v = values[k], vectors[:, k]
        if lam.real <= floor:
            return None
        if np.linalg.norm(K @ v - lam * v) <= 0.1 * lam.real * np.linalg.norm(v):
            return lam, np.abs(v)
    return None


def _closure_name(spec):
    return spec if isinstance(spec, str) else getattr(spec, "name", repr(spec))


class NonlinearSystem(LinearSystem):
    r"""The system of a problem whose properties, source or conditions depend on T.

    The interior temperatures obey :math:`dy/dt = F(t, y) = N(T) / (\rho c)(T)` with
    :math:`N(T) = \nabla\cdot(k(T)\nabla T) + Q(T)` on the interior rows and T = T(y) the closed field:
    the conditions, linearised at the boundary temperatures (:meth:`LinearSystem._face_coefficients`),
    close the boundary particles, and the boundary temperatures are iterated to convergence
    (:meth:`close`; a Newton iteration of the boundary equations). With k of T the operator is taken in
    its product-rule form :math:`N = k\,\Delta_h T + \nabla_h k\cdot\nabla_h T` (Laplacian and gradient
    weights that do not depend on k, :meth:`sphbc.operators.Laplacian.split`), which gives F and its
    Jacobian :math:`A = \partial F/\partial T` as sparse products; dT/dy = P at a closed field, so
    :meth:`newton` takes exact Newton steps.
    """

    nonlinear = True
    tolerance = 1e-10        # Newton stops when the update is below this fraction of the temperature scale
    roundoff = 256           # ... or below this many eps of max |T| (:meth:`settled`)
    max_iterations = 50

    def _setup(self, pairs):
        pb = self.problem
        self._pairs = pairs
        self.temperature_dependent_conductivity = pb.properties["conductivity"].temperature_dependent
        if self.temperature_dependent_conductivity:
            self._lap, self._grad = pb.laplacian.split(pairs)
        self.closed_boundary = (self.temperature_dependent_conductivity or
                                any(bc.nonlinear for bc in pb.boundary.values()))
        self._select = sparse.csr_array((np.ones(len(self.interior)), (np.arange(len(self.interior)), self.interior)),
                                        shape=(len(self.interior), self.n))
        self._guess = pb.initial.copy()

    def state(self):
        """The boundary temperatures the next :meth:`close` starts from (a restart repeats the run)."""
        return {"guess": self._guess}

    def restore(self, state):
        self._guess = np.array(state["guess"], dtype=float)

    def settled(self, change, T):
        """Whether an iteration (:meth:`close`, :meth:`newton`) whose last change was ``change`` (max norm) at the
        field T has converged: change <= max(tolerance S, roundoff eps max|T|), S the temperature scale. The
        floor is the round-off of T itself (eps |T|, times the growth of rounding errors through the closure and
        Newton solves): with an offset large against the span (T ~ 293 K spanning 1e-3 K, tolerance S = 1e-13 K
        against eps |T| = 6.5e-14 K) the change stalls at a few ulp of T and would never reach tolerance S."""
        floor = self.roundoff * np.finfo(float).eps * np.abs(T).max(initial=0.0)
        return change <= max(self.tolerance * self.problem.temperature_scale, floor)

    def close(self, y, t):
        """(T, P, p): the field of the interior temperatures y at time t, and its closure rows there."""
        if not self.closed_boundary:                  # closures that do not depend on T: one evaluation
            P, p = self._at(t)[0], self.offsets(t)
            self._guess = T = P @ y + p
            return T, P, p
        T = self._guess.copy()
        T[self.interior] = y
        for _ in range(self.max_iterations):
            a, g, dvalue = self._face_coefficients(t, T)
            P, G, C = self.closure_rows(t, a, T)
            p = self.boundary_offsets(G, g, dvalue, C)
            new = P @ y + p
            change = np.abs(new - T).max(initial=0.0)
            T = new
            if self.settled(change, T):
                break
        else:
            raise ValueError(f"the boundary temperatures did not converge at t = {t:.6g} (last change {change:.3g}); "
                             f"check that the boundary data are physical")
        self._guess = T
        return T, P, p

    def function(self, t, T):
        r"""(F (n_int,), A (n_int, N) sparse): :math:`F = N(T)/(\rho c)(T)` and :math:`\partial F/\partial T`."""
        pb = self.problem
        rho_c = pb.heat_capacity_per_volume(t, T)
        S = pb.temperature_scale
        d_rho_c = (pb.properties["density"].derivative(t, T, S) * pb.properties["heat_capacity"](t, T)
                   + pb.properties["density"](t, T) * pb.properties["heat_capacity"].derivative(t, T, S))
        if self.temperature_dependent_conductivity:
            k, dk = pb.properties["conductivity"](t, T), pb.properties["conductivity"].derivative(t, T, S)
            lap_T = self._lap @ T
            N = k[self.interior] * lap_T
            dN = sparse.diags_array(k[self.interior]) @ self._lap + sparse.diags_array(lap_T) @ self._select * dk
            for grad in self._grad:
                grad_T, grad_k = grad @ T, grad @ k
                N = N + grad_k * grad_T
                dN = dN + sparse.diags_array(grad_T) @ (grad * dk) + sparse.diags_array(grad_k) @ grad
        else:
            key = ("conduction", t if pb.time_dependent_properties else None)
            if key not in self._constant:
                self._constant.clear() if pb.time_dependent_properties else None
                self._constant[key] = self.conduction(t)
            dN = self._constant[key]
            N = dN @ T
        if pb.source is not None:
            N = N + pb.source(t, T)[self.interior]
            dN = dN + sparse.diags_array(pb.source.derivative(t, T, S)[self.interior]) @ self._select
        D, dD = rho_c[self.interior], d_rho_c[self.interior]
        F = N / D
        return F, sparse.diags_array(1.0 / D) @ dN - sparse.diags_array(F * dD / D) @ self._select

    def rhs(self, t, y):
        """F(t, y), the properties and conditions at the current temperatures (explicit schemes)."""
        return self.function(t, self.close(y, t)[0])[0]

    def matrix(self, t):
        """The Jacobian dF/dy = A P at the last closed field (the explicit schemes' stability limit)."""
        T, P, _ = self.close(self._guess[self.interior], t)
        return (self.function(t, T)[1] @ P).tocsr()

    def expand(self, y, t, rows=None):
        T = self.close(y, t)[0]
        return T if rows is None else T[rows]

    def newton(self, t, c, rhs, y, linear_solver, mass=1.0):
        """Solve mass (y - rhs) - c F(t, y) = 0 by Newton's method from y: an implicit step (mass = 1) or,
        with mass = 0 and c = -1, the steady state F = 0."""
        y = np.array(y, dtype=float)
        identity = sparse.identity(len(y), format="csr")
        for iteration in range(self.max_iterations):
            T, P, _ = self.close(y, t)
            F, A = self.function(t, T)
            jacobian = (mass * identity - c * (A @ P)).tocsr()
            step = linear_solver.prepare(jacobian)(-(mass * (y - rhs) - c * F))
            y = y + step
            if not np.isfinite(y).all():
                break
            if self.settled(np.abs(step).max(initial=0.0), T):
                return y
        raise StabilityError(f"Newton's method did not converge at t = {t:.6g} in {iteration + 1} iterations; take "
                             f"a smaller dt, or start a steady solve from a closer initial temperature")

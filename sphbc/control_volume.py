r"""The conservative discretisation: two-point fluxes between the particles' control volumes
(:mod:`sphbc.voronoi`; METHOD.md section 10), ``Discretisation(laplacian="voronoi")``.

The heat balance of cell i,

.. math:: V_i \rho_i c_i \frac{dT_i}{dt} = \sum_j G_{ij} (T_j - T_i) + \sum_f A_f\, k_f \frac{\gamma_f - \alpha_f T_i}
          {\beta_f} + V_i Q_i, \qquad G_{ij} = \frac{2 k_i k_j}{k_i + k_j} \frac{A_{ij}}{|x_j - x_i|},

with the faces f of its flux conditions :math:`\alpha T + \beta\,\partial_n T = \gamma` (Neumann q, Robin
h (T_inf - T)). Dirichlet particles keep their value. Across an interface with a contact resistance R > 0 the
two coincident particles exchange :math:`A (T_b - T_a) / R`; in perfect contact (R = 0) the particles at one point,
two or more materials, are one unknown (one temperature; a control volume in each material). Every pair's flux
leaves one cell and enters another, so heat in equals heat out to round-off; the heat rates of the flux faces
(:class:`ControlVolumeMeter`) are their fluxes, and a Dirichlet face carries what its cell does not store of the
heat flowing into it. With :math:`T = P y + p` (p the Dirichlet values) the unknowns y
obey :math:`M\,dy/dt = S y + g`, :math:`S = P^T A P` symmetric with non-negative off-diagonal weights (an M-matrix:
real eigenvalues <= 0, a maximum principle), :math:`M = P^T\,\mathrm{diag}(V \rho c)\,P`; implicit steps and steady
solves are symmetric positive definite (conjugate gradients with AMG).
"""
import time

import numpy as np
from scipy import sparse

from .heat_flow import HeatMeter
from .integrators import StabilityError
from .linear_solvers import narrow
from .materials import difference_step
from .messages import plain
from .newton import NonlinearSystem
from .ode import LinearODE
from .registry import get
from .voronoi import control_volumes


class ControlVolumeSystem(LinearODE):
    """dy/dt = K(t) y + f(t), K = M^-1 S, for a linear :class:`HeatProblem` (scalar conductivity) under a
    control-volume discretisation; T = P y + p(t). Properties and conditions of (x, t) are honoured at every t."""

    index, n_ranks = None, 1                 # all particles, one rank

    def __init__(self, problem, discretisation, prepare=True):
        start = time.perf_counter()
        self.problem = pb = problem
        self.discretisation = d = discretisation
        ps = pb.particles
        self.linear_solver = d.linear_solver_for(ps.dim)
        self.cells = control_volumes(ps)
        self.n = ps.n
        alpha, beta, _ = pb.condition_coefficients(0.0)
        interface = np.isin(ps.face_tag, list(pb.interfaces))
        self.dirichlet_rows = np.flatnonzero((beta == 0) & ~interface)
        self.flux_rows = np.flatnonzero((beta != 0) & ~interface)
        self.row_of = {(int(i), tag): f for f, (i, tag) in enumerate(zip(ps.face_particle.tolist(), ps.face_tag))}
        self.resistive, (self.perfect, self.perfect_names) = self._contacts()
        ra, rb, names = self.resistive            # the mean area of the two interface rows of each resistive pair
        self._contact_area = np.array([0.5 * (self.cells.face_area[self.row_of[(i, n)]]
                                              + self.cells.face_area[self.row_of[(j, n)]])
                                       for i, j, n in zip(ra.tolist(), rb.tolist(), names)])
        group = _components(ps.n, self.perfect)
        fixed = np.zeros(ps.n, bool)
        fixed[group[ps.face_particle[self.dirichlet_rows]]] = True          # by group: then by particle
        self.fixed = np.flatnonzero(fixed[group])
        free_groups, unknown = np.unique(group[~fixed[group]], return_inverse=True)
        free = np.flatnonzero(~fixed[group])
        self.P = sparse.csr_array((np.ones(len(free)), (free, unknown)), shape=(ps.n, len(free_groups)))
        self.group = group
        self.interior = _first(free, unknown, len(free_groups))          # a particle of each unknown
        if not len(self.interior):
            raise ValueError("every particle has a Dirichlet value (through its own face or a perfect contact): "
                             "there is nothing to solve")
        self.time_dependent_matrix = (pb.time_dependent_properties
                                      or any(bc.time_dependent for bc in pb.boundary.values())
                                      or any(c.time_dependent for c in pb.interfaces.values()))
        self.time_dependent_forcing = (self.time_dependent_matrix
                                       or any(bc.time_dependent_data for bc in pb.boundary.values())
                                       or (pb.source is not None and pb.source.time_dependent))
        self._cache = {}
        if prepare:                                  # (a heat meter needs the balance operator only)
            self._at(0.0)
        self.setup_seconds = time.perf_counter() - start

    def _contacts(self):
        """((a, b, name) of the M pairs with a contact resistance, (pairs (K, 2), names) in perfect contact): a pair
        whose resistance is 0 and does not change in time is in perfect contact, any other must stay > 0."""
        pb, ps = self.problem, self.problem.particles
        pairs = ps.interface_pairs
        names = np.array([ps.interface_name(ps.material[i], ps.material[j]) for i, j in pairs.tolist()], dtype=object)
        perfect = np.zeros(len(pairs), bool)
        for name in set(names.tolist()):
            on, contact = np.flatnonzero(names == name), pb.interfaces[name]
            a = pairs[on, 0]
            perfect[on] = (contact.resistance(ps.x[a], 0.0, ps.index[a]) == 0) & (not contact.time_dependent)
        resistive = pairs[~perfect]
        return (resistive[:, 0], resistive[:, 1], names[~perfect]), (pairs[perfect], names[perfect])

    def balance_operator(self, t, T=None):
        """(A (N, N), b (N,)) at time t with the properties and conditions at the temperatures T (default the
        initial ones): A T + b the heat flowing into each cell from its neighbours, its flux faces and its contact
        resistances (W, W/m in 2D), without its Dirichlet faces and source."""
        ps = self.problem.particles
        T = self.problem.initial if T is None else T
        i, j, G = self.conductances(t, T)
        A = sparse.csr_array((np.concatenate([G, G]), (np.concatenate([i, j]), np.concatenate([j, i]))),
                             shape=(ps.n, ps.n))
        _, particle, weight, alpha, gamma = self.face_weights(t, T)
        diagonal = -A.sum(axis=1) - np.bincount(particle, weights=weight * alpha, minlength=ps.n)
        b = np.bincount(particle, weights=weight * gamma, minlength=ps.n).astype(float)    # (float if empty)
        return (A + sparse.diags_array(diagonal)).tocsr(), b

    def conductances(self, t, T):
        """(i, j, G): the pairs of neighbouring cells and then those with a contact resistance, and the conductance
        G of each (W/K; W/(m K) in 2D), k harmonic between the two sides: a flux G (T_j - T_i) into i."""
        cells = self.cells
        k = self.problem.properties["conductivity"](t, T)
        i, j = cells.pairs[:, 0], cells.pairs[:, 1]
        G = 2 * k[i] * k[j] / (k[i] + k[j]) * cells.area / cells.distance
        ra, rb, _ = self.resistive
        return np.concatenate([i, ra]), np.concatenate([j, rb]), np.concatenate([G, self.contact_conductance(t)])

    def face_weights(self, t, T=None):
        r"""(rows, particles, weights, alpha, gamma) of the flux faces and then the contacts
        (:class:`~sphbc.voronoi.ControlVolumes`), with their rows' conditions
        :math:`\alpha T + \beta\,\partial_n T = \gamma` at time t and temperatures T: a particle at depth
        :math:`\delta` below the wall (0 on a flux face) exchanges :math:`w (\gamma - \alpha T)` with
        :math:`w = A k / (\alpha\delta + \beta)` through its piece A of the wall (the condition at the wall with
        :math:`\partial_n T = (T_w - T)/\delta`)."""
        pb, ps, cells = self.problem, self.problem.particles, self.cells
        T = pb.initial if T is None else T
        rows = np.concatenate([self.flux_rows, cells.contacts[:, 1]])
        particle = np.concatenate([ps.face_particle[self.flux_rows], cells.contacts[:, 0]])
        area = np.concatenate([cells.face_area[self.flux_rows], cells.contact_area])
        depth = np.concatenate([np.zeros(len(self.flux_rows)), cells.contact_depth])
        alpha, beta, gamma = (c[rows] for c in pb.condition_coefficients(t, T))
        k = pb.properties["conductivity"](t, T)[particle]        # scalar: the face conductivity of its particle
        return rows, particle, area * k / (alpha * depth + beta), alpha, gamma

    def inflow(self, t, T):
        """(N,) the heat flowing into each cell at time t and temperatures T (A(T) T + b(T) + V Q(T)), summed from
        each pair's and face's temperature difference, so that it does not lose digits to the size of T (a sum
        A T would: 1e-9 of the heat at 293 K, 1e-10 at 20 C)."""
        i, j, G = self.conductances(t, T)
        flow = G * (T[j] - T[i])
        inflow = np.bincount(i, flow, self.n) - np.bincount(j, flow, self.n) + self._face_inflow(t, T)
        source = self.problem.source
        return inflow + (0.0 if source is None else self.cells.volume * source(t, T))

    def _face_inflow(self, t, T):
        """(N,) the heat into each cell through its flux faces and contacts at the temperatures T."""
        _, particle, weight, alpha, gamma = self.face_weights(t, T)
        return np.bincount(particle, weights=weight * (gamma - alpha * T[particle]), minlength=self.n)

    def steady_residual(self, t, y):
        """The heat flowing into each unknown's cells at the temperatures T = P y + p(t) (:meth:`inflow`): the
        residual of the steady equations S y + g = 0."""
        return self.P.T @ self.inflow(t, self.expand(y, t))

    def value_rate(self, t):
        """dp/dt (N,): how fast the Dirichlet values change (central differences, step 1e-6 (1 + |t|)); 0 where the
        data do not change in time."""
        if not self.time_dependent_forcing:
            return np.zeros(self.n)
        step = 1e-6 * (1.0 + abs(t))
        return (self.values(t + step) - self.values(t - step)) / (2 * step)

    def contact_conductance(self, t):
        """A / R (M,) of the pairs with a contact resistance, A the mean area of their two interface rows."""
        pb, ps = self.problem, self.problem.particles
        a, _, names = self.resistive
        R = np.empty(len(a))
        for name in set(names.tolist()):
            on = names == name
            R[on] = pb.interfaces[name].resistance(ps.x[a[on]], t, ps.index[a[on]])
        if (R <= 0).any():
            raise ValueError(f"the contact resistance is 0 at {plain(np.round(ps.x[a[np.argmin(R)]], 12))} at "
                             f"t={plain(t)}; under laplacian='voronoi' a resistance that changes in time must stay > 0")
        return self._contact_area / R

    def values(self, t):
        """p(t) (N,): the Dirichlet values of the fixed particles (the mean of their Dirichlet faces', and a
        particle in perfect contact with a fixed one takes its value), 0 elsewhere."""
        pb, ps = self.problem, self.problem.particles
        alpha, _, gamma = pb.condition_coefficients(t)
        rows = self.dirichlet_rows
        where = self.group[ps.face_particle[rows]]
        total = np.bincount(where, weights=gamma[rows] / alpha[rows], minlength=ps.n)
        count = np.bincount(where, minlength=ps.n)
        p = np.zeros(ps.n)
        p[self.fixed] = total[self.group[self.fixed]] / count[self.group[self.fixed]]
        return p

    def capacity(self, t):
        """V rho c (N,) of every cell (J/K; J/(K m) in 2D)."""
        return self.cells.volume * self.problem.heat_capacity_per_volume(t)

    def _at(self, t):
        """(M, S, g) at time t: M dy/dt = S y + g."""
        key = t if self.time_dependent_forcing else None
        if key not in self._cache:
            if self.time_dependent_forcing:
                self._cache.clear()
            pb, P = self.problem, self.P
            A, b = self.balance_operator(t)
            if pb.source is not None:
                b = b + self.cells.volume * pb.source(t)
            M = P.T @ self.capacity(t)
            S = narrow((P.T @ A @ P).tocsr())
            g = P.T @ (A @ self.values(t) + b)
            for array in (M, g):
                array.flags.writeable = False
            self._cache[key] = (M, S, g, sparse.diags_array(1.0 / M) @ S)
        return self._cache[key]

    def matrix(self, t):
        """K(t) = M^-1 S (n, n) CSR."""
        return narrow(self._at(t)[3].tocsr())

    def forcing(self, t):
        """f(t) = M^-1 g (n,)."""
        M, _, g, _ = self._at(t)
        return g / M

    def symmetric_form(self, t):
        """(M, S): K = M^-1 S with S symmetric."""
        return self._at(t)[:2]

    def expand(self, y, t, rows=None):
        """All temperatures T = P y + p(t), or only those of the particles ``rows``."""
        T = self.P @ y + self.values(t)
        return T if rows is None else T[rows]


class NonlinearControlVolumeSystem(ControlVolumeSystem):
    r"""The control-volume system of a problem whose conductivity, source or conditions depend on T (a constant
    :math:`\rho c`): :math:`M\,dy/dt = P^T F(T)`, :math:`F(T) = A(T)\,T + b(T) + V Q(T)` (:meth:`inflow`), the
    pair conductances with k at each side's temperature and the conditions at the face particle's (radiation in
    its secant form), solved by Newton's method with the Jacobian :meth:`function` (pairs and source exactly, the
    faces by central differences of their inflow)."""

    nonlinear = True
    tolerance, roundoff, max_iterations = NonlinearSystem.tolerance, NonlinearSystem.roundoff, 50
    settled = NonlinearSystem.settled

    def __init__(self, problem, discretisation):
        super().__init__(problem, discretisation, prepare=False)
        self._guess = problem.initial.copy()

    def function(self, t, T):
        """(F (n,), J (n, n)): P^T F(T) and its Jacobian P^T dF/dT P at the temperatures T (N,)."""
        pb, cells, ps = self.problem, self.cells, self.problem.particles
        scale, n = pb.temperature_scale, ps.n
        A, _ = self.balance_operator(t, T)
        inflow = self.inflow(t, T)
        conductivity = pb.properties["conductivity"]
        k, dk = conductivity(t, T), conductivity.derivative(t, T, scale)
        i, j = cells.pairs[:, 0], cells.pairs[:, 1]
        w = cells.area / cells.distance
        drop = T[j] - T[i]
        di = 2 * k[j] ** 2 / (k[i] + k[j]) ** 2 * w * dk[i] * drop          # d(flux into i) / dT_i, beyond -G
        dj = 2 * k[i] ** 2 / (k[i] + k[j]) ** 2 * w * dk[j] * drop
        rows, cols = np.concatenate([i, i, j, j]), np.concatenate([i, j, i, j])
        values = np.concatenate([di, dj, -di, -dj])
        step = difference_step(scale)
        faces = self._face_inflow(t, T + step) - self._face_inflow(t, T - step)
        diagonal = faces / (2 * step) - self._face_diagonal(t, T)
        if pb.source is not None:
            diagonal += cells.volume * pb.source.derivative(t, T, scale)
        J = A + sparse.csr_array((values, (rows, cols)), shape=(n, n)) + sparse.diags_array(diagonal)
        return self.P.T @ inflow, narrow((self.P.T @ J @ self.P).tocsr())

    def _face_diagonal(self, t, T):
        """(N,) the faces' and contacts' part of the diagonal of A(T), with the sign of an outflow."""
        _, particle, weight, alpha, _ = self.face_weights(t, T)
        return np.bincount(particle, weights=weight * alpha, minlength=self.n)

    def rhs(self, t, y):
        """F(t, y) = M^-1 P^T F(T) (its field kept as the last iterate: the explicit schemes' Jacobian)."""
        self._guess = self.expand(y, t)
        return (self.P.T @ self.inflow(t, self._guess)) / (self.P.T @ self.capacity(t))

    def matrix(self, t):
        """M^-1 P^T dF/dT P at the last iterate (the explicit schemes' stability limit)."""
        scale = sparse.diags_array(1.0 / (self.P.T @ self.capacity(t)))
        return narrow((scale @ self.function(t, self._guess)[1]).tocsr())

    def solve_shifted(self, t, c, b, y, keep=True):
        """The x with x - c F(t, x) = b, by Newton's method from y (:meth:`newton`)."""
        return self.newton(t, c, b, y)

    def newton(self, t, c, rhs, y, mass=1.0):
        """Solve mass M (y - rhs) - c P^T F(T(y)) = 0 by Newton's method from y: an implicit step (mass = 1) or,
        with mass = 0 and c = -1, the steady state."""
        y = np.array(y, dtype=float)
        solver, capacity = get("linear_solver", self.linear_solver), self.P.T @ self.capacity(t)
        for _ in range(self.max_iterations):
            T = self.expand(y, t)
            F, J = self.function(t, T)
            residual = mass * capacity * (y - rhs) - c * F
            step = solver.prepare((sparse.diags_array(mass * capacity) - c * J).tocsr())(-residual)
            if not np.isfinite(step).all():
                raise StabilityError(f"Newton's method gave a non-finite iterate at t = {t:.6g}")
            y = y + step
            if self.settled(np.abs(step).max(initial=0.0), T):
                self._guess = self.expand(y, t)
                return y
        raise StabilityError(f"Newton's method did not converge in {self.max_iterations} iterations at t = {t:.6g}; "
                             f"use a smaller dt, or an initial temperature nearer the solution")

    def state(self):
        """The last iterate (the explicit schemes' Jacobian)."""
        return {"guess": self._guess}

    def restore(self, state):
        self._guess = np.array(state["guess"], dtype=float)


def control_volume_system(problem, discretisation):
    """The :class:`ControlVolumeSystem` of ``problem``, nonlinear where the problem is."""
    return (NonlinearControlVolumeSystem if problem.nonlinear else ControlVolumeSystem)(problem, discretisation)


def heat_meter(problem, discretisation):
    """The :class:`HeatMeter` of ``problem`` under ``discretisation``: a :class:`ControlVolumeMeter` for a
    control-volume Laplacian (its heat rates are its own fluxes)."""
    if discretisation.laplacian.control_volumes:
        return ControlVolumeMeter(problem, discretisation)
    return HeatMeter(problem, discretisation)


class ControlVolumeMeter(HeatMeter):
    r"""Heat rates and stored heat of a control-volume discretisation, from its own fluxes
    (:class:`ControlVolumeSystem`): a flux face or a contact carries its condition's heat; the Dirichlet faces of a
    cell carry what it does not store of the heat flowing into it from everywhere else (neighbours, other faces,
    source; stored: :math:`V \rho c\, dT/dt` of its value), several of them (a corner) shared by their
    gradient fluxes and the rest by area; the interface faces of particles in perfect contact carry least-norm
    flows that take away each side's surplus over what it stores,
    :math:`r_i - V_i \rho_i c_i \sum_g r / \sum_g V \rho c` over the particles g at the point (0 at a point
    that holds a Dirichlet value), and a contact resistance its :math:`A (T_a - T_b)/R`. The stored heat is
    :math:`\sum_i V_i \rho_i c_i T_i` over the cells."""

    def __init__(self, problem, discretisation):
        super().__init__(problem, discretisation)
        self.system = ControlVolumeSystem(problem, discretisation, prepare=False)      # its fluxes at any T
        self.volume = self.system.cells.volume

    def face_heat(self, T, t):
        """Heat leaving through every row of the face table (W; W/m in 2D) of the field T (N,) at time t."""
        system, ps = self.system, self.problem.particles
        heat = np.zeros(len(ps.face_particle))
        inflow = system.inflow(t, T)
        group, n = system.group, ps.n
        capacity = system.capacity(t)
        fixed = np.zeros(n, bool)
        fixed[system.fixed] = True
        total = np.bincount(group, weights=capacity, minlength=n)
        rate = np.divide(np.bincount(group, weights=inflow, minlength=n), total, out=np.zeros(n), where=total > 0)
        surplus = inflow - capacity * np.where(fixed, system.value_rate(t), rate[group])   # what a cell does not store
        own = np.zeros(n, bool)
        own[ps.face_particle[system.dirichlet_rows]] = True
        pairs, names = system.perfect, system.perfect_names
        flow = _contact_flows(pairs, group, surplus, own)
        received = np.bincount(pairs[:, 1], weights=flow, minlength=n) - np.bincount(pairs[:, 0], weights=flow,
                                                                                         minlength=n)
        self._dirichlet_heat(heat, surplus + received, T, t)
        rows, particle, weight, alpha, gamma = system.face_weights(t, T)       # flux faces, then contacts
        np.add.at(heat, rows, weight * (alpha * T[particle] - gamma))
        ra, rb, resistive = system.resistive
        pairs = np.concatenate([pairs, np.stack([ra, rb], axis=1)])
        flow = np.concatenate([flow, system.contact_conductance(t) * (T[ra] - T[rb])])
        for (i, j), name, q in zip(pairs.tolist(), np.concatenate([names, resistive]), flow.tolist()):
            heat[system.row_of[(i, name)]], heat[system.row_of[(j, name)]] = q, -q
        return heat

    def _dirichlet_heat(self, heat, total, T, t):
        """heat[rows] of the Dirichlet rows: all of its particle's ``total`` for a particle with one; shared among
        several (a corner of two Dirichlet tags) by their fluxes A_f (-k grad T . n_f) (the least-squares gradient of
        :class:`HeatMeter`), the rest of the total by area."""
        ps, rows = self.problem.particles, self.system.dirichlet_rows
        area = self.system.cells.face_area
        owner = ps.face_particle[rows]
        _share(heat, rows, ps.face_particle, total, area)
        count = np.bincount(owner, minlength=ps.n)
        corner = rows[count[owner] > 1]
        if not len(corner):
            return
        particles = np.unique(ps.face_particle[corner])
        gradient = np.stack([G @ T for G in self._gradient(particles)], axis=1)
        k = self.problem.properties["conductivity"](t, T)[particles]
        at = np.searchsorted(particles, ps.face_particle[corner])
        estimate = -area[corner] * k[at] * np.einsum("fd,fd->f", gradient[at], ps.face_normal[corner])
        rest = total.copy()
        np.subtract.at(rest, ps.face_particle[corner], estimate)
        _share(heat, corner, ps.face_particle, rest, area)
        heat[corner] += estimate


def _contact_flows(pairs, group, surplus, own):
    """The heat (K,) each pair in perfect contact sends from its first particle to its second: the least-norm
    flows that take away the ``surplus`` (N,) of every particle at the point, but those with Dirichlet faces
    (``own``), which send theirs out through them (at a point of two particles, the surplus of one)."""
    flow = np.zeros(len(pairs))
    order = np.argsort(group[pairs[:, 0]], kind="stable")
    bounds = np.flatnonzero(np.diff(group[pairs[order, 0]])) + 1
    for at in np.split(order, bounds) if len(order) else []:
        members, local = np.unique(pairs[at], return_inverse=True)
        local = local.reshape(-1, 2)
        B = np.zeros((len(members), len(at)))
        B[local[:, 0], np.arange(len(at))] = 1.0
        B[local[:, 1], np.arange(len(at))] = -1.0
        balanced = ~own[members]
        flow[at] = np.linalg.lstsq(B[balanced], surplus[members[balanced]], rcond=None)[0]
    return flow


def _share(heat, rows, owner, total, area):
    """heat[rows] = each row's share, by area among the rows of its owner (``owner`` (F,) of every row), of its
    owner's ``total``."""
    if len(rows):
        whole = np.bincount(owner[rows], weights=area[rows], minlength=len(total))
        heat[rows] = total[owner[rows]] * area[rows] / whole[owner[rows]]


def _components(n, pairs):
    """(N,) the smallest particle of each particle's connected component under ``pairs`` (K, 2)."""
    graph = sparse.csr_array((np.ones(len(pairs)), (pairs[:, 0], pairs[:, 1])), shape=(n, n))
    count, label = sparse.csgraph.connected_components(graph, directed=False)
    smallest = np.full(count, n)
    np.minimum.at(smallest, label, np.arange(n))
    return smallest[label]


def _first(members, label, count):
    """The smallest member of each of ``count`` labels."""
    first = np.full(count, np.iinfo(int).max)
    np.minimum.at(first, label, members)
    return first

r"""The discrete system of a heat problem under a discretisation (METHOD.md section 5).

With the closures :math:`T = P T_{int} + p(t)` (:mod:`sphbc.faces`) the interior temperatures obey the linear
system :math:`dT_{int}/dt = K T_{int} + f(t)`, :math:`K = D^{-1} L P`, :math:`f = D^{-1} (L p(t) + Q)`,
:math:`D = \rho c`, L the interior rows of the operator for :math:`\nabla\cdot(k\nabla T)`. The system owns
its caches, keyed on time only: problem and discretisation are immutable.
"""
import dataclasses
import time

import numpy as np
from scipy import sparse

from . import operators
from .faces import FaceClosures
from .ode import LinearODE
from .linear_solvers import narrow
from .messages import plain
from .stability import growing_mode


class LinearSystem(LinearODE):
    """dT_int/dt = K(t) T_int + f(t) for a :class:`HeatProblem` under a
    :class:`~sphbc.discretisation.Discretisation` (default the problem's), and T = P(t) T_int + p(t).

    Properties of (x, t) are honoured at every time: L(t), the closures and K(t) are rebuilt there. ``rows``
    (interior particles, sorted) limits the rows of K and f to theirs (a rank's own, in a distributed run);
    by default all interior particles have theirs (K square), and the set-up repairs or refuses growing modes
    (:meth:`_repair_growing_modes`). ``closure_support`` (N,) multiplies the closures' supports per
    particle: a distributed rank takes those of the whole set's check (:func:`sphbc.distributed.closure_support`)."""

    index, n_ranks = None, 1                 # the particles expand gives (all) and the ranks (a distributed run)
    stability_check_limit = 1e5              # interior unknowns up to which the set-up looks for growing modes
    repair_factors = (1.5,) * 4              # support widenings (cumulated) tried on a growing mode's closures

    def __init__(self, problem, discretisation=None, rows=None, closure_support=None):
        self.problem = pb = problem
        self.discretisation = d = problem.discretisation if discretisation is None else discretisation
        ps = pb.particles
        self.kernel = d.kernel_for(ps.dim)
        self.linear_solver = d.linear_solver_for(ps.dim)
        self.h = d.smoothing_length(ps)
        self.interior = ps.interior
        self.rows = self.interior if rows is None else rows
        self.n = ps.n
        start = time.perf_counter()
        pairs = operators.pairs(ps.x, ps.volume, self.h, self.kernel, rows=self.rows,
                                n_threads=d.n_threads)          # each use sets its conductivity (conduction)
        group = ps.material_group
        self._setup(pairs if group is None else operators.within(pairs, group))
        self.faces = FaceClosures(pb, d.closure, self.kernel, self.h, d.n_threads, closure_support)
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
            self._repair_growing_modes()
        if not (self.nonlinear or self.time_dependent_forcing):
            self.forcing(0.0)
            self._drop_conduction()
        self.setup_seconds = time.perf_counter() - start

    def _repair_growing_modes(self):
        """Repair or refuse K(0) with a growing mode (:func:`sphbc.stability.growing_mode`), for a nonlinear problem
        its Jacobian at the initial field: the boundary particles whose closures take the mode's particles get a
        support ``repair_factors`` times wider (cumulated), as the closures give particles with too few neighbours;
        a mode that survives is a ValueError naming where. Skipped above ``stability_check_limit`` unknowns, and
        where a flux condition feeds heat back (n.grad T = a T + g with a > 0): the problem itself may grow then, and
        the run's bounds check stops it. A source with dQ/dT > 0 lets the problem grow at most at the rate
        max (dQ/dT)/(rho c) (energy estimate), so only modes growing faster count."""
        pb, interior = self.problem, self.interior
        T = pb.initial if self.nonlinear else None
        if len(interior) > self.stability_check_limit or (self.faces.coefficients(0.0, T)[0] > 0).any():
            return
        physical = 0.0
        if self.nonlinear and pb.source is not None:
            rate = pb.source.derivative(0.0, T, pb.temperature_scale) / pb.heat_capacity_per_volume(0.0, T)
            physical = rate[interior].max(initial=0.0)
        for factor in self.repair_factors + (None,):
            mode = growing_mode(self.matrix(0.0), above=physical)
            if mode is None:
                return
            if factor is not None:
                self.faces.widen(self.faces.closing(self._closure_rows_at_start(), mode[1]), factor)
                self._cache.clear()
                self._constant.clear()
        x = pb.particles.x[interior[np.argsort(-mode[1])[:3]]]
        raise ValueError(f"the discrete operator is unstable: it has an eigenvalue {mode[0].real:.4g} 1/s with a "
                         f"positive real part (a transient run grows without bound), concentrated on the particles at "
                         f"{plain(np.round(x, 12))}; wider closure supports there did not help: use a larger hdx "
                         f"(e.g. 1.5), relax=True when making the particles, a smaller dx, or another closure")

    def _closure_rows_at_start(self):
        """P (N, n_int) at t = 0 (at the initial field for a nonlinear system)."""
        return self._at(0.0)[0]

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
            return self.discretisation.laplacian.assemble_tensor(self._pairs, k)
        return self.discretisation.laplacian.assemble(dataclasses.replace(self._pairs, conductivity=k))

    def _at(self, t):
        """(P, G, K, L, C) at time t (:meth:`FaceClosures.rows`), rebuilt where they change in time."""
        key = t if self.time_dependent_matrix else None
        if key not in self._cache:
            if self.time_dependent_matrix:
                self._cache.clear()
            P, G, C = self.faces.rows(t)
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
        _, g, dvalue = self.faces.coefficients(t)
        _, G, _, _, C = self._at(t)
        return self.faces.offsets(G, g, dvalue, C)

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

    def expand(self, y, t, rows=None):
        """All temperatures T = P(t) y + p(t), or only those of the particles ``rows``."""
        if rows is None:
            return self._at(t)[0] @ y + self.offsets(t)
        return self._at(t)[0][rows] @ y + self.offsets(t)[rows]



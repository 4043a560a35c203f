r"""Heat problems on particles and their solution (METHOD.md sections 1, 5, 6).

With the closures :math:`T = P T_{int} + p(t)` the interior temperatures obey the linear system
:math:`dT_{int}/dt = K T_{int} + f(t)`, :math:`K = D^{-1} L P`, :math:`f = D^{-1} (L p(t) + Q)`,
:math:`D = \rho c`, L the interior rows of the operator for :math:`\nabla\cdot(k\nabla T)`.
"""
import math
import time
import warnings
from dataclasses import dataclass, field

import numpy as np
from scipy import sparse
from scipy.sparse.linalg import spsolve

from . import operators
from .boundary import BoundaryCondition, Faces, StencilBuilder
from .integrators import StabilityError
from .parallel import resolve_threads
from .particles import ParticleSet
from .registry import get


def _per_particle(value, n, name, positive=True):
    arr = np.asarray(value, dtype=float)
    arr = np.full(n, float(arr)) if arr.ndim == 0 else arr
    if arr.shape != (n,):
        raise ValueError(f"{name} must be a scalar or an array of shape ({n},); got shape {arr.shape}")
    if not np.isfinite(arr).all() or (positive and arr.min() <= 0):
        raise ValueError(f"{name} must be finite{' and positive' if positive else ''}; got min {arr.min()!r}")
    return arr


class HeatProblem:
    r"""rho c dT/dt = div(k grad T) + Q on a particle set with conditions per boundary tag.

    Parameters
    ----------
    particles : ParticleSet
    conductivity, density, heat_capacity : float or (N,) array, > 0
    initial : float, (N,) array or callable(x) -> (N,)
    source : None, float or callable(x, t), volumetric heat source Q
    boundary : dict tag -> BoundaryCondition
        Every boundary tag of the particle set must be covered.
    kernel, laplacian, closure : plug-in names, classes or instances
    hdx : float, smoothing length h = hdx * dx
    n_threads : int, optional
    """

    def __init__(self, particles, conductivity=1.0, density=1.0, heat_capacity=1.0, initial=0.0, source=None,
                 boundary=None, kernel="cubic_spline", hdx=1.2, laplacian="consistent", closure="esmaili",
                 n_threads=None):
        if not isinstance(particles, ParticleSet):
            raise ValueError(f"particles must be a sphbc.ParticleSet; got {type(particles).__name__}")
        ps = self.particles = particles
        n = ps.n
        self.conductivity = _per_particle(conductivity, n, "conductivity")
        self.density = _per_particle(density, n, "density")
        self.heat_capacity = _per_particle(heat_capacity, n, "heat_capacity")
        if not (isinstance(hdx, (int, float)) and math.isfinite(hdx) and 0.5 <= hdx <= 5):
            raise ValueError(f"hdx={hdx!r} must be a number between 0.5 and 5 (typically 1.2 to 2)")
        self.hdx = float(hdx)
        self.kernel = get("kernel", kernel, dim=ps.dim)
        self.laplacian = get("laplacian", laplacian)
        self.closure = closure
        self.n_threads = resolve_threads(n_threads)
        self.initial = initial(ps.x) if callable(initial) else initial
        self.initial = _per_particle(self.initial, n, "initial", positive=False)
        if source is not None and not callable(source):
            source = float(_per_particle(source, 1, "source", positive=False)[0])
        self.source = source
        self.boundary = self._check_boundary(boundary or {})
        if not (~ps.is_boundary).any():
            raise ValueError("the particle set has no interior particles")
        if self.laplacian.name == "brookshaw" and ps.is_boundary.any():
            warnings.warn("the brookshaw Laplacian does not converge next to walls with boundary particles and no "
                          "ghosts (errors of 2-23 % that do not shrink with dx); use laplacian='consistent'",
                          stacklevel=2)
        self._system = None

    def _check_boundary(self, boundary):
        ps = self.particles
        unknown = sorted(set(boundary) - set(ps.tag_names))
        if unknown:
            raise ValueError(f"boundary names tags {unknown} that the particle set does not have; "
                             f"its tags are {list(ps.tag_names)}")
        missing = sorted(set(ps.tag_names) - set(boundary))
        if missing:
            raise ValueError(f"boundary conditions missing for tags {missing}; add an entry for each "
                             f"(e.g. sphbc.Neumann(q=0.0) for insulated)")
        for tag, bc in boundary.items():
            if not isinstance(bc, BoundaryCondition):
                raise ValueError(f"boundary[{tag!r}] must be a sphbc.BoundaryCondition; got {bc!r}")
        return dict(boundary)

    @property
    def h(self):
        """Smoothing length of each particle."""
        return np.full(self.particles.n, self.hdx * self.particles.dx)

    @property
    def diffusivity(self):
        """alpha = k / (rho c) per particle."""
        return self.conductivity / (self.density * self.heat_capacity)

    def system(self):
        """The :class:`LinearSystem` of the interior unknowns (built once)."""
        if self._system is None:
            self._system = LinearSystem(self)
        return self._system


class LinearSystem:
    """dT_int/dt = K(t) T_int + f(t) for a :class:`HeatProblem`, and T = P(t) T_int + p(t)."""

    def __init__(self, problem):
        self.problem = pb = problem
        ps = pb.particles
        self.interior = ps.interior
        self.n = ps.n
        start = time.perf_counter()
        pairs = operators.pairs(ps.x, ps.volume, pb.h, pb.kernel, rows=self.interior,
                                conductivity=pb.conductivity, n_threads=pb.n_threads)
        rho_c = (pb.density * pb.heat_capacity)[self.interior]
        self.L = sparse.diags_array(1.0 / rho_c) @ pb.laplacian.assemble(pairs)
        self._build = StencilBuilder(ps.x, ps.volume, ~ps.is_boundary, pb.h, pb.kernel, pb.n_threads)
        self._faces_setup()
        self.time_dependent_matrix = any(bc.time_dependent for bc in pb.boundary.values())
        self.time_dependent_forcing = (callable(pb.source) or self.time_dependent_matrix
                                       or any(bc.time_dependent_data for bc in pb.boundary.values()))
        self._cache = {}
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

    def offsets(self, t):
        """p(t) (N,): the part of the boundary temperatures that does not depend on T_int."""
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


@dataclass
class Result:
    """Temperatures ``T`` (n_out, N) of all particles at ``times``."""
    times: np.ndarray
    T: np.ndarray
    particles: ParticleSet
    problem: HeatProblem
    stats: dict = field(default_factory=dict)


def _output_times(t_end, output_times):
    if not (isinstance(t_end, (int, float)) and math.isfinite(t_end) and t_end > 0):
        raise ValueError(f"t_end={t_end!r} must be a positive finite time")
    times = np.array([t_end] if output_times is None else output_times, dtype=float).ravel()
    if not (np.isfinite(times).all() and (times >= 0).all() and (times <= t_end * (1 + 1e-12)).all()
            and (np.diff(times) > 0).all()):
        raise ValueError("output_times must be increasing times in [0, t_end]")
    return times


def default_dt(problem, t_end):
    """Implicit default: about one diffusion time dx^2/alpha a step, 50 to 2000 steps to t_end."""
    steps = t_end * problem.diffusivity.max() / problem.particles.dx ** 2
    return t_end / int(np.clip(math.ceil(steps), 50, 2000))


class Simulation:
    """A run of ``problem`` from t = 0 to ``t_end`` on a fixed step schedule, restartable bit for bit.

    Each output interval [t_k-1, t_k] is split into equal steps no longer than dt; the state (the
    integrator's, the position in the schedule, the outputs so far) round-trips through
    :meth:`state` / :meth:`restore`, so a restarted run performs the same floating-point operations.
    ``dt=None``: the stability limit for explicit schemes, :func:`default_dt` for implicit ones, one step
    per output interval for ``exponential``. An explicit dt above the stability limit raises ValueError.
    """

    def __init__(self, problem, t_end, integrator="backward_euler", dt=None, output_times=None):
        self.problem = problem
        self.t_end = t_end
        self.times = _output_times(t_end, output_times)
        self.system = problem.system()
        self.integrator = get("integrator", integrator, system=self.system,
                              y0=problem.initial[self.system.interior], dt=dt)
        integ = self.integrator
        if integ.explicit:
            limit = integ.stability_limit()
            if dt is None:
                integ.dt = limit
            elif dt > limit:
                raise ValueError(f"dt={dt:.4g} exceeds the stability limit {limit:.4g} of {integ.name} for this "
                                 f"operator; use dt <= {limit:.4g} or an implicit integrator (backward_euler, bdf2)")
        elif dt is None:
            integ.dt = np.inf if integ.name == "exponential" else default_dt(problem, t_end)
        if not (integ.dt > 0):
            raise ValueError(f"dt={dt!r} must be positive")
        self.interval, self.step_in_interval = 0, 0
        self.outputs = []
        self.run_seconds = 0.0
        self.bounds = temperature_bounds(problem)
        integ.validator = self._check_bounds

    def _check_bounds(self, y, t, step):
        """Stop at the first step that leaves the maximum-principle bounds (see :func:`temperature_bounds`)."""
        if self.bounds is None:
            return
        lo, hi = self.bounds
        outside = np.maximum(lo - y, y - hi)
        k = int(np.argmax(outside))
        if outside[k] > 0:
            i = int(self.system.interior[k])
            raise StabilityError(
                f"{self.integrator.name}: T = {y[k]:.6g} at particle {i} (x = {self.problem.particles.x[i]}) at step "
                f"{step}, t = {t:.6g}, leaves [{lo:.6g}, {hi:.6g}], the range of the initial, boundary and ambient "
                f"temperatures (plus 5 %); likely causes: dt too large, too few neighbours (increase hdx) or a wrong "
                f"boundary normal")

    def schedule(self, k):
        """(number of steps, step size) of output interval k."""
        start = self.times[k - 1] if k else 0.0
        length = self.times[k] - start
        if length <= 1e-14 * self.t_end:
            return 0, 0.0
        steps = max(1, math.ceil(length / self.integrator.dt - 1e-9))
        return steps, length / steps

    @property
    def total_steps(self):
        return sum(self.schedule(k)[0] for k in range(len(self.times)))

    @property
    def done(self):
        return self.interval == len(self.times)

    def advance(self, max_steps=None, on_step=None):
        """Step until the end (or ``max_steps`` more steps); ``on_step(simulation)`` after each step.

        Returns True when the run is complete.
        """
        integ, taken = self.integrator, 0
        start = time.perf_counter()
        try:
            while not self.done:
                steps, size = self.schedule(self.interval)
                while self.step_in_interval < steps:
                    if max_steps is not None and taken >= max_steps:
                        return False
                    integ.step(size)
                    self.step_in_interval += 1
                    taken += 1
                    if on_step is not None:
                        on_step(self)
                integ.t = float(self.times[self.interval])
                self.outputs.append(self.system.expand(integ.y, integ.t))
                self.interval, self.step_in_interval = self.interval + 1, 0
            return True
        finally:
            self.run_seconds += time.perf_counter() - start

    def result(self):
        """The :class:`Result` of the outputs reached so far."""
        stats = dict(setup_seconds=self.system.setup_seconds, run_seconds=self.run_seconds,
                     steps=self.integrator.n_steps, dt=self.integrator.dt, integrator=self.integrator.name)
        return Result(self.times[:len(self.outputs)], np.array(self.outputs).reshape(-1, self.system.n),
                      self.problem.particles, self.problem, stats)

    def state(self):
        """The run's state as a dict of numpy arrays (for checkpoints)."""
        out = {f"integrator_{k}": np.asarray(v) for k, v in self.integrator.state().items()}
        out.update(interval=np.asarray(self.interval), step_in_interval=np.asarray(self.step_in_interval),
                   outputs=np.array(self.outputs).reshape(-1, self.system.n), times=self.times,
                   n_particles=np.asarray(self.system.n), integrator=np.asarray(self.integrator.name),
                   run_seconds=np.asarray(self.run_seconds))
        return out

    def restore(self, state):
        """Continue from a :meth:`state` of the same problem and schedule."""
        if (str(state["integrator"]) != self.integrator.name or int(state["n_particles"]) != self.system.n
                or not np.array_equal(state["times"], self.times)):
            raise ValueError("the checkpoint belongs to another run (integrator, particles or output times differ)")
        self.integrator.restore({k[len("integrator_"):]: v for k, v in state.items() if k.startswith("integrator_")})
        self.interval, self.step_in_interval = int(state["interval"]), int(state["step_in_interval"])
        self.outputs = list(state["outputs"])
        self.run_seconds = float(state["run_seconds"])


def temperature_bounds(problem, margin=0.05):
    """(lo, hi) that a source-free solution must stay within, or None where no such bound holds.

    With no source, insulated or convective (Robin) flux conditions, Dirichlet values and time-independent
    data, the maximum principle keeps T within the range of the initial, boundary and ambient
    temperatures. The bound is widened by ``margin`` times that range: the corrected operators are not
    monotone and may overshoot slightly, a blow-up grows far beyond it.
    """
    pb = problem
    if pb.source is not None or any(bc.time_dependent or bc.time_dependent_data for bc in pb.boundary.values()):
        return None
    alpha, _, gamma = pb.system().condition_coefficients(0.0)
    fixed = alpha != 0
    if np.any(~fixed & (gamma != 0)):
        return None                        # a prescribed non-zero flux adds or removes heat: no bound
    values = np.concatenate([pb.initial[pb.particles.interior], gamma[fixed] / alpha[fixed]])
    lo, hi = values.min(), values.max()
    pad = margin * max(hi - lo, 1e-12 * max(abs(lo), abs(hi), 1.0))
    return lo - pad, hi + pad


def solve(problem, t_end, integrator="backward_euler", dt=None, output_times=None):
    """Integrate ``problem`` from t = 0 to ``t_end``; returns a :class:`Result` (see :class:`Simulation`)."""
    run = Simulation(problem, t_end, integrator, dt, output_times)
    run.advance()
    return run.result()


def solve_steady(problem, t=0.0):
    """Steady state K T = -f with the data frozen at time ``t``; a :class:`Result` with one time."""
    system = problem.system()
    y = spsolve(sparse.csc_matrix(system.matrix(t)), -system.forcing(t))
    if not np.isfinite(y).all():
        raise ValueError("the steady problem is singular (e.g. insulated everywhere with no fixed temperature); "
                         "add a Dirichlet or Robin condition")
    return Result(np.array([t]), system.expand(y, t)[None, :], problem.particles, problem)

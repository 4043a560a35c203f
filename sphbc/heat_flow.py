r"""Heat flux, the heat that leaves through each boundary tag, and the stored heat.

* heat flux :math:`q = -k\nabla T` at every particle, boundary particles included, with the gradient
  of the least-squares polynomial of the problem's order (:func:`sphbc.operators.gradient`: exact for
  quadratics with order 2);
* heat rate out through a tag, :math:`\sum_f A_f\, q_f`, the face areas :math:`A_f` of the face
  table, :math:`q_f` from the condition's own data where it has them,
  :math:`q_f = -k\,\partial_n T = -k (\gamma - \alpha T_b)/\beta` (Neumann q, Robin
  :math:`h (T - T_\infty)`, radiation), and from the consistent flux :math:`-k\nabla T_b\cdot n_f` on
  Dirichlet faces; W in 3D, W/m in 2D (per unit depth), W/m^2 in 1D; across an interface "a|b" the
  heat from a to b, from the consistent flux of the a side (gradients use one material's particles);
* stored heat :math:`E = \sum_i V_i \rho_i c_i T_i`; where :math:`\rho c` depends on T, its value at the
  initial temperatures :math:`T^0` plus the enthalpy gained since,
  :math:`E = \sum_i V_i (\rho c(T^0_i)\, T^0_i + \int_{T^0_i}^{T_i} \rho c(\tau)\, d\tau)` (the same
  formula for a constant :math:`\rho c`, and :math:`\rho c` is asked only between temperatures the run
  reaches), and heat released by the source :math:`\sum_i V_i Q_i`.
"""
import numpy as np

from . import operators
from .materials import times

ENTHALPY_NODES = 16


class HeatMeter:
    """Heat flux, heat rates and stored heat of the fields of a :class:`HeatProblem` under a
    :class:`~sphbc.discretisation.Discretisation` (its kernel, smoothing length and order make the gradients)."""

    def __init__(self, problem, discretisation):
        self.problem = pb = problem
        self.discretisation = discretisation
        ps = pb.particles
        self.tags, self.interfaces = ps.tag_names, tuple(pb.interfaces)
        self.volume = ps.volume              # of the particles (of the control volumes: sphbc.control_volume)
        beta = pb.condition_coefficients(0.0)[1]
        self.gradient_faces = np.flatnonzero((beta == 0) | np.isin(ps.face_tag, self.interfaces))
        self._gradient_rows = np.unique(ps.face_particle[self.gradient_faces])
        index = {name: k for k, name in enumerate(self.tags + self.interfaces)}
        self._tag_of_row = np.array([index[tag] for tag in ps.face_tag], dtype=int)
        # an interface counts on the side of its first material only
        self._counted = np.array([not (tag in self.interfaces and not tag.startswith(m + ps.INTERFACE))
                                  for tag, m in zip(ps.face_tag, ps.material[ps.face_particle])], dtype=bool)
        self._gradients = {}

    def _gradient(self, rows):
        """The gradient operators of the particles ``rows`` (built once per set of rows)."""
        key = rows.tobytes()
        if key not in self._gradients:
            ps, d = self.problem.particles, self.discretisation
            self._gradients[key] = operators.gradient(ps.x, d.smoothing_length(ps), d.kernel_for(ps.dim), rows,
                                                      degree=d.order, n_threads=d.n_threads, group=ps.material_group)
        return self._gradients[key]

    def heat_flux(self, T, t):
        """-k grad T (N, d) of the field T (N,) at time t."""
        rows = np.arange(self.problem.particles.n)
        k = self.problem.properties["conductivity"](t, T)
        return -times(k, np.stack([G @ T for G in self._gradient(rows)], axis=1))

    def face_flux(self, T, t):
        """Outward heat flux q_f (W/m^2) of every row of the face table."""
        ps, pb = self.problem.particles, self.problem
        alpha, beta, gamma = pb.condition_coefficients(t, T)
        k = pb.face_conductivity(t, T)[0]
        Tb = T[ps.face_particle]
        flux = np.empty(len(Tb))
        condition = beta != 0
        flux[condition] = -k[condition] * (gamma[condition] - alpha[condition] * Tb[condition]) / beta[condition]
        if len(self.gradient_faces):
            grad = np.stack([G @ T for G in self._gradient(self._gradient_rows)], axis=1)
            at = np.searchsorted(self._gradient_rows, ps.face_particle[self.gradient_faces])
            faces = self.gradient_faces
            K = pb.properties["conductivity"](t, T)[ps.face_particle[faces]]
            flux[faces] = -np.einsum("fd,fd->f", times(K, grad[at]), ps.face_normal[faces])
        return flux

    def face_heat(self, T, t):
        """Heat leaving through every row of the face table, A_f q_f, of the field T (N,) at time t."""
        return self.problem.particles.face_area * self.face_flux(T, t)

    def heat_rates(self, T, t, interfaces=False):
        """{tag: heat leaving through the faces of the tag} of the field T (N,) at time t; with
        ``interfaces`` also {"a|b": heat from a to b}."""
        names = self.tags + self.interfaces
        weight = np.where(self._counted, self.face_heat(T, t), 0.0)
        rates = dict(zip(names, np.bincount(self._tag_of_row, weights=weight, minlength=len(names)).tolist()))
        return rates if interfaces else {tag: rates[tag] for tag in self.tags}

    def energy(self, T, t):
        r"""Stored heat of the field T (N,) at time t, :math:`\sum_i V_i \rho_i c_i T_i`; where :math:`\rho c`
        depends on T, :math:`\sum_i V_i (\rho c(T^0_i) T^0_i + \int_{T^0_i}^{T_i} \rho c\, d\tau)` from the
        initial field :math:`T^0`, by Gauss-Legendre quadrature in :math:`\tau` (exact for polynomials of degree
        < 2 * ENTHALPY_NODES)."""
        pb = self.problem
        if not any(pb.properties[name].temperature_dependent for name in ("density", "heat_capacity")):
            return float(np.sum(self.volume * pb.heat_capacity_per_volume(t, T) * T))
        T0 = pb.initial
        nodes, weights = np.polynomial.legendre.leggauss(ENTHALPY_NODES)
        gained = sum(w * pb.heat_capacity_per_volume(t, T0 + (T - T0) * (1 + s) / 2)
                     for s, w in zip(nodes, weights)) * (T - T0) / 2
        return float(np.sum(self.volume * (pb.heat_capacity_per_volume(t, T0) * T0 + gained)))

    def source_rate(self, T, t):
        """Heat released per unit time by the source, sum_i V_i Q_i (0 without a source)."""
        pb = self.problem
        return 0.0 if pb.source is None else float(self.volume @ pb.source(t, T))

    def check_tag(self, tag):
        if tag not in self.tags + self.interfaces:
            raise ValueError(f"no boundary tag or interface {tag!r}; the tags are {list(self.tags)}"
                             + (f", the interfaces {list(self.interfaces)}" if self.interfaces else ""))
        return tag


def balance(times, energy, rates, source):
    """The heat balance of a run from the stored heat and the rates at the given times:
    {"stored": E(end) - E(0), "source": int Q, "out": {tag: int rate}, "imbalance": stored - (source - out),
    "imbalance_percent": of the largest term}.

    The rates are integrated by the trapezoidal rule, the first interval by its end value: a start
    that does not meet the boundary conditions (a wall suddenly heated) has an unbounded flux at t = 0,
    and the rule stays second order for smooth starts (one interval of local error O(dt^2)).
    """
    times = np.asarray(times, dtype=float)

    def integral(values):
        values = np.asarray(values, dtype=float)
        ends = np.concatenate([values[1:2], values[1:-1]])
        return float(np.sum(0.5 * (values[1:] + ends) * np.diff(times)))

    out = {tag: integral([r[tag] for r in rates]) for tag in rates[0]}
    stored, released = float(energy[-1] - energy[0]), integral(source)
    imbalance = stored - (released - sum(out.values()))
    largest = max([abs(stored), abs(released)] + [abs(v) for v in out.values()])
    return {"stored": stored, "source": released, "out": out, "imbalance": imbalance,
            "imbalance_percent": 100.0 * abs(imbalance) / largest if largest > 0 else 0.0}

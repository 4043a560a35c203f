"""The result of a run: the temperatures at the output times, and the heat flows they carry
(:mod:`sphbc.heat_flow`)."""
from dataclasses import dataclass, field

import numpy as np

from .communicator import SERIAL
from .discretisation import Discretisation
from .control_volume import heat_meter
from .particles import ParticleSet


@dataclass(frozen=True)
class Result:
    """Temperatures ``T`` (n_out, N) of all particles at ``times`` of ``problem`` solved under ``discretisation``
    (default the problem's), and the heat flows they carry (:mod:`sphbc.heat_flow`). Frozen: its heat meter is
    made once for the problem and discretisation it holds."""
    times: np.ndarray
    T: np.ndarray
    particles: ParticleSet
    problem: object
    stats: dict = field(default_factory=dict)
    index: np.ndarray = None      # the particles T holds, in a run on several ranks (None: all)
    comm: object = SERIAL         # the communicator of the run (:mod:`sphbc.communicator`)
    discretisation: Discretisation = None

    def __post_init__(self):
        if self.discretisation is None:
            object.__setattr__(self, "discretisation", self.problem.discretisation)
        object.__setattr__(self, "_meter", None)

    def gather(self):
        """On rank 0 of a run on several ranks, the Result of all particles in their order; None on the other
        ranks (collective). A serial run's Result is returned as it is."""
        if self.comm.size == 1:
            return self
        T = self.comm.gather(self.index, self.T)
        return None if T is None else Result(self.times, T, self.particles, self.problem, self.stats,
                                             discretisation=self.discretisation)

    def meter(self):
        """The :class:`~sphbc.heat_flow.HeatMeter` of the problem under the discretisation (made once)."""
        if self.comm.size > 1:
            raise ValueError("this Result holds one rank's particles; call gather() and use the Result it returns "
                             "on rank 0")
        if self._meter is None:
            object.__setattr__(self, "_meter", heat_meter(self.problem, self.discretisation))
        return self._meter

    def heat_flux(self):
        """-k grad T (n_out, N, d) at every particle and output time."""
        meter = self.meter()
        return np.array([meter.heat_flux(T, t) for t, T in zip(self.times, self.T)]).reshape(
            len(self.times), self.particles.n, self.particles.dim)

    def heat_rate(self, tag):
        """Heat leaving through the faces of ``tag`` (n_out,), positive outward: W in 3D, W/m in 2D; for an
        interface "a|b" the heat from a to b."""
        self.meter().check_tag(tag)
        return self.heat_rates()[tag]

    def heat_rates(self):
        """{tag or interface: :meth:`heat_rate`} of every boundary tag and interface, in one pass."""
        meter = self.meter()
        rows = [meter.heat_rates(T, t, interfaces=True) for t, T in zip(self.times, self.T)]
        return {name: np.array([row[name] for row in rows]) for name in meter.tags + meter.interfaces}

    def energy(self):
        """Stored heat (n_out,): sum V rho c T; where rho c depends on T, its value at the initial field plus the
        enthalpy gained since (:meth:`sphbc.heat_flow.HeatMeter.energy`)."""
        meter = self.meter()
        return np.array([meter.energy(T, t) for t, T in zip(self.times, self.T)])

"""Write your own boundary condition in a few lines: subclass sphbc.BoundaryCondition.

A condition is alpha T + beta dT/dn = gamma; ``coefficients`` returns (alpha, beta, gamma) at the
boundary particles. Two examples:

* a linearised radiation condition -k dT/dn = eps sigma (T^4 - T_env^4) ~ h_r (T - T_env),
  h_r = 4 eps sigma T_ref^3, checked against the analytical Robin slab solution (the full nonlinear
  condition is built in: sphbc.Radiation; see examples/radiating_fin.py);
* a flux switched on for a while, checked with the heat balance (heat removed = q t_on).

Run: python examples/custom_bc.py
"""
import numpy as np

import sphbc
from sphbc.conditions import STEFAN_BOLTZMANN


@sphbc.register("boundary_condition")
class LinearisedRadiation(sphbc.BoundaryCondition):
    """-k dT/dn = h_r (T - T_env), h_r = 4 emissivity sigma T_ref^3."""

    name = "linearised_radiation"
    time_dependent = time_dependent_data = False   # constant: the exponential integrator may be used

    def __init__(self, emissivity, T_ref, T_env, closure=None):
        super().__init__(closure)
        self.emissivity, self.T_ref, self.T_env = emissivity, T_ref, T_env

    def coefficients(self, x, t, conductivity, index):
        h = 4 * self.emissivity * STEFAN_BOLTZMANN * self.T_ref**3
        return h, conductivity, h * self.T_env


@sphbc.register("boundary_condition")
class PulsedFlux(sphbc.BoundaryCondition):
    """-k dT/dn = q until t_off, insulated afterwards (time-dependent data: the base class default, kept)."""

    name = "pulsed_flux"
    time_dependent = False               # alpha = 0 and beta = k at all times; only gamma changes

    def __init__(self, q, t_off, closure=None):
        super().__init__(closure)
        self.q, self.t_off = q, t_off

    def coefficients(self, x, t, conductivity, index):
        return 0.0, conductivity, -(self.q if t <= self.t_off else 0.0)


def main(quick=False):
    n = 20 if quick else 80
    ps = sphbc.geometry.line(0.0, 1.0, 1.0 / n)
    k, emissivity, T_ref, T_env = 5.0, 0.9, 900.0, 300.0
    radiation = sphbc.get("boundary_condition", "linearised_radiation", emissivity=emissivity, T_ref=T_ref,
                          T_env=T_env)
    problem = sphbc.HeatProblem(ps, conductivity=k, initial=T_ref, closure="lsq2",
                                boundary={"xmin": sphbc.Neumann(q=0.0), "xmax": radiation})
    res = sphbc.solve(problem, 0.1, integrator="exponential")
    h = 4 * emissivity * STEFAN_BOLTZMANN * T_ref**3
    exact = T_env + (T_ref - T_env) * sphbc.analytic.slab_robin(ps.x[:, 0], 0.1, alpha=k, Bi=h / k)
    radiation_error = np.abs(res.T[-1] - exact).max() / (T_ref - T_env)

    pulse = sphbc.HeatProblem(ps, initial=0.0, closure="lsq2",
                              boundary={"xmin": sphbc.Neumann(q=0.0), "xmax": PulsedFlux(q=2.0, t_off=0.05)})
    # the flux jumps on at t = 0 and off at t_off: small steps resolve the jumps (the error is in time)
    out = sphbc.solve(pulse, 0.1, integrator="bdf2", dt=1e-4 if quick else 1e-5, output_times=[0.0, 0.1])
    removed = -(out.T[1] - out.T[0]) @ ps.volume
    balance_error = abs(removed - 2.0 * 0.05) / (2.0 * 0.05)
    print(f"linearised radiation (Bi = {h / k:.3f}), dx = 1/{n}: max relative error {radiation_error:.2e}")
    print(f"pulsed flux: heat removed {removed:.6f}, expected {2.0 * 0.05:.6f} (relative error {balance_error:.2e})")
    return {"radiation_error": radiation_error, "balance_error": balance_error}


if __name__ == "__main__":
    main()

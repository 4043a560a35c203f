"""An aluminium fin that loses heat by convection and radiation, with a conductivity that falls with T.

A 50 x 4 mm fin (per metre of depth) held at 500 K at its base (x = 0) loses heat to air and
surroundings at 300 K through its other faces: -k dT/dn = h (T - T_inf) + eps sigma (T^4 - T_env^4),
with k(T) = 200 (1 - 2e-4 (T - 300)) W/(m K). The steady state is solved by Newton's method. Prints
the heat through the base (W/m, from the consistent gradient at the Dirichlet face), the heat leaving
each face (from the conditions' data; at steady state their sum is the base's) and the fin
efficiency: the heat the fin dissipates over that of an ideal fin at the base temperature
everywhere. For comparison, the efficiency of the classical straight fin, tanh(m L_c) / (m L_c) with m = sqrt(2 h_eff / (k t)) and L_c = L + t/2, where
h_eff linearises the radiation at the base temperature (Incropera, Fundamentals of Heat and Mass
Transfer, section 3.6).
Run: python examples/radiating_fin.py [--dx 0.00025]
"""
import argparse

import numpy as np

import sphbc
from sphbc.conditions import STEFAN_BOLTZMANN

LENGTH, THICKNESS = 0.05, 0.004          # m
T_BASE, T_AIR = 500.0, 300.0             # K
H, EMISSIVITY = 15.0, 0.85               # W/(m^2 K), -


def conductivity(x, t, T):
    return 200.0 * (1 - 2e-4 * (T - 300.0))


def main(dx=0.0005, quick=False):
    dx = 0.001 if quick else dx
    ps = sphbc.geometry.box([0.0, 0.0], [LENGTH, THICKNESS], dx)
    surface = sphbc.Radiation(EMISSIVITY, T_AIR, h=H)
    problem = sphbc.HeatProblem(ps, conductivity=conductivity, initial=T_BASE, closure="lsq2",
                                boundary={"xmin": sphbc.Dirichlet(T_BASE), "xmax": surface, "ymin": surface,
                                          "ymax": surface})
    steady = sphbc.solve_steady(problem)
    rates = {tag: steady.heat_rate(tag)[0] for tag in ps.tag_names}
    base = -rates["xmin"]
    faces = ("xmax", "ymin", "ymax")
    area = sum(ps.face_area[ps.face_tag == tag].sum() for tag in faces)
    ideal = area * (H * (T_BASE - T_AIR) + EMISSIVITY * STEFAN_BOLTZMANN * (T_BASE**4 - T_AIR**4))
    h_eff = H + EMISSIVITY * STEFAN_BOLTZMANN * (T_BASE**2 + T_AIR**2) * (T_BASE + T_AIR)
    mL = np.sqrt(2 * h_eff / (conductivity(None, 0.0, T_BASE) * THICKNESS)) * (LENGTH + THICKNESS / 2)
    dissipated = sum(rates[tag] for tag in faces)
    out = {"base": base, "out": dissipated, "efficiency": dissipated / ideal,
           "classical": np.tanh(mL) / mL, "tip": float(steady.T[-1][np.argmax(ps.x[:, 0])])}
    print(f"{ps.n} particles, dx = {dx * 1e3:g} mm; steady state by Newton's method")
    print(f"heat through the base {base:.3f} W/m; out through " +
          ", ".join(f"{tag} {rates[tag]:.3f}" for tag in faces) + f" W/m (sum {out['out']:.3f})")
    print(f"tip temperature {out['tip']:.2f} K; fin efficiency {out['efficiency']:.4f} "
          f"(classical straight fin with linearised radiation: {out['classical']:.4f})")
    return out


if __name__ == "__main__":
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--dx", type=float, default=0.0005, help="particle spacing in m")
    main(parser.parse_args().dx)

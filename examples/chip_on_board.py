"""A copper chip on an FR4 board: several materials, an anisotropic one, a heat source, convection.

A cross-section (per metre of depth): a 10 x 2 mm copper chip (k = 400 W/(m K)) dissipating 1e6 W/m^3
sits on a 40 x 1.6 mm FR4 board whose glass-fibre layers conduct 0.8 W/(m K) in plane and 0.3 through
the plane (a conductivity tensor). Every outer face loses heat by convection to 25 C air (h = 20
W/(m^2 K)). The steady state by the consistent operator and the lsq2 closures, perfect contact between
chip and board. Prints the hottest temperature, the heat through the interface and each face, and
the balance: at steady state the faces carry away what the chip releases.
Run: python examples/chip_on_board.py [--dx 0.00005]
"""
import argparse

import numpy as np

import sphbc

BOARD, CHIP = ((0.0, 0.0), (0.040, 0.0016)), ((0.015, 0.0016), (0.025, 0.0036))    # m
K = {"fr4": np.diag([0.8, 0.3]), "copper": 400.0}
Q, H, T_AIR = 1e6, 20.0, 25.0


def main(dx=0.0001, quick=False):
    dx = 0.00025 if quick else dx
    board = sphbc.geometry.box(*BOARD, dx, material="fr4")
    chip = sphbc.geometry.box(*CHIP, dx, material="copper")
    ps = sphbc.geometry.bodies(board, chip)
    air = sphbc.Robin(H, T_AIR)
    problem = sphbc.HeatProblem(ps, conductivity=K, source={"copper": Q, "fr4": 0.0}, closure="lsq2",
                                initial=T_AIR, boundary={tag: air for tag in ps.tag_names})
    steady = sphbc.solve_steady(problem)
    T = steady.T[-1]
    released = Q * (CHIP[1][0] - CHIP[0][0]) * (CHIP[1][1] - CHIP[0][1])
    rates = {tag: steady.heat_rate(tag)[0] for tag in ps.tag_names}
    through = steady.heat_rate("copper|fr4")[0]
    print(f"{ps.n} particles ({np.sum(ps.material == 'copper')} copper), dx = {dx * 1e3:g} mm, interfaces "
          f"{ps.interfaces}")
    print(f"hottest {T.max():.2f} C (in the {ps.material[np.argmax(T)]}); chip releases {released:.3f} W/m, "
          f"{through:.3f} W/m of it into the board")
    print("out through " + ", ".join(f"{tag} {rate:.3f}" for tag, rate in rates.items())
          + f" W/m: sum {sum(rates.values()):.3f} W/m ({100 * (sum(rates.values()) / released - 1):+.2f} %)")
    return {"released": released, "out": sum(rates.values()), "into_board": through, "hottest": float(T.max())}


if __name__ == "__main__":
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--dx", type=float, default=0.0001, help="particle spacing in m")
    main(parser.parse_args().dx)

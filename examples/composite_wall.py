"""A composite wall: brick and insulation with a contact resistance, convection on both sides.

10 cm of brick (k = 0.7 W/(m K)) and 5 cm of insulation (k = 0.04), a contact resistance R between
them, the room (20 C, h = 8 W/(m^2 K)) on the brick side and the outside air (0 C, h = 25) on the
other, insulated above and below. The steady state is piecewise linear: the heat flux is
q = (T_room - T_out) / (1/h_in + L_b/k_b + R + L_i/k_i), and the lsq2 closures with the consistent
operator reproduce it to round-off (also with 20 % disorder). Prints the heat flux, the surface and
contact temperatures with the jump R q, and the same for perfect contact (R = 0).
Run: python examples/composite_wall.py
"""
import numpy as np

import sphbc

L_BRICK, L_INSULATION, HEIGHT = 0.10, 0.05, 0.05      # m
K = {"brick": 0.7, "insulation": 0.04}                 # W/(m K)
H_IN, T_ROOM, H_OUT, T_OUT = 8.0, 20.0, 25.0, 0.0


def wall(dx):
    brick = sphbc.geometry.box([0.0, 0.0], [L_BRICK, HEIGHT], dx, material="brick")
    insulation = sphbc.geometry.box([L_BRICK, 0.0], [L_BRICK + L_INSULATION, HEIGHT], dx, material="insulation")
    return sphbc.geometry.bodies(brick, insulation)


def main(quick=False, R=0.05):
    ps = wall(0.005 if quick else 0.0025).perturbed(0.2, seed=1)
    out = {}
    for resistance in (R, 0.0):
        interfaces = {("brick", "insulation"): sphbc.ContactResistance(resistance)}
        problem = sphbc.HeatProblem(
            ps, conductivity=K, closure="lsq2", interfaces=interfaces,
            boundary={"xmin": sphbc.Robin(H_IN, T_ROOM), "xmax": sphbc.Robin(H_OUT, T_OUT),
                      "ymin": sphbc.Neumann(0.0), "ymax": sphbc.Neumann(0.0)})
        steady = sphbc.solve_steady(problem)
        T = steady.T[-1]
        total = 1 / H_IN + L_BRICK / K["brick"] + resistance + L_INSULATION / K["insulation"] + 1 / H_OUT
        q = (T_ROOM - T_OUT) / total
        x = ps.x[:, 0]
        T_in = T_ROOM - q / H_IN
        contact = T_in - q * L_BRICK / K["brick"]
        exact = np.where(ps.material == "brick", T_in - q * x / K["brick"],
                         contact - q * resistance - q * (x - L_BRICK) / K["insulation"])
        rate = steady.heat_rate("xmax")[0] / HEIGHT
        i, j = ps.interface_pairs[0]
        out[resistance] = {"flux": rate, "exact_flux": q, "error": float(np.abs(T - exact).max()),
                           "jump": float(T[i] - T[j])}
        print(f"R = {resistance:g} m^2 K/W: heat flux {rate:.4f} W/m^2 (closed form {q:.4f}); brick surface "
              f"{T[np.argmin(x)]:.3f} C, contact {T[i]:.3f} | {T[j]:.3f} C (jump {T[i] - T[j]:.4f} = R q "
              f"{resistance * q:.4f}); max error {out[resistance]['error']:.1e} C")
    return out


if __name__ == "__main__":
    main()

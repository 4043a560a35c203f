"""Aluminium heat sink from an STL part: 1 W/cm^2 into the base, convection to air at 20 C everywhere else.

The part (examples/data/heat_sink.stl, made by examples/data/make_heat_sink.py) is a 40 x 6 mm base with
four 4 x 14 mm fins, 20 mm deep. Its bottom face (y = 0) is tagged "base" by a callable of the triangle
centroids and normals; the rest is "fins". Prints the maximum temperature of the steady state and writes
it as VTU.
Run: python examples/heat_sink.py [--dx 0.001] [-o sphbc-output] [--png docs/heat_sink.png]
"""
import argparse
import pathlib

import numpy as np

import sphbc

STL = pathlib.Path(__file__).with_name("data") / "heat_sink.stl"
K, Q, H, T_AIR = 200.0, 1e4, 25.0, 20.0        # W/(m K), W/m^2 into the base, W/(m^2 K), C


def base_or_fins(centroids, normals):
    return np.where((normals[:, 1] < -0.99) & (centroids[:, 1] < 1e-6), "base", "fins")


def picture(ps, T, path):
    """The boundary particles coloured by temperature (the README's figure)."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    b = ps.boundary
    fig = plt.figure(figsize=(7, 4.2))
    ax = fig.add_subplot(projection="3d")
    dots = ax.scatter(*(ps.x[b] * 1e3).T, c=T[b], s=2, cmap="inferno")
    ax.set(xlabel="x (mm)", ylabel="y (mm)", zlabel="z (mm)", title="heat sink from an STL: steady T (C)")
    ax.set_box_aspect(np.ptp(ps.x, axis=0))
    ax.view_init(elev=20, azim=-120, vertical_axis="y")
    fig.colorbar(dots, shrink=0.6, pad=0.12)
    fig.savefig(path, dpi=110, bbox_inches="tight")


def main(dx=0.001, folder=None, png=None):
    ps = sphbc.geometry.from_mesh(STL, dx, tags=base_or_fins)
    problem = sphbc.HeatProblem(ps, conductivity=K, closure="lsq2",
                                boundary={"base": sphbc.Neumann(q=-Q), "fins": sphbc.Robin(h=H, T_inf=T_AIR)})
    steady = sphbc.solve_steady(problem)
    T = steady.T[-1]
    on = {tag: ps.face_particle[ps.face_tag == tag] for tag in ("base", "fins")}
    print(f"{ps.n} particles ({ps.is_boundary.sum()} on the boundary), dx = {ps.dx * 1e3:g} mm; "
          f"{Q * 0.040 * 0.020:.0f} W into the 40 x 20 mm base")
    print(f"maximum temperature {T.max():.2f} C; mean over the base {T[on['base']].mean():.2f} C, "
          f"over the fins' surface {T[on['fins']].mean():.2f} C")
    if folder is not None:
        from sphbc import io
        out = pathlib.Path(folder)
        io.prepare_folder(out)
        print("wrote", io.write_vtu_series(out, "heat_sink", steady, {}))
    if png is not None:
        picture(ps, T, png)
    return T.max()


if __name__ == "__main__":
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--dx", type=float, default=0.001)
    parser.add_argument("-o", "--output", default="sphbc-output")
    parser.add_argument("--png", help="also draw the boundary particles coloured by T into this file")
    args = parser.parse_args()
    main(args.dx, args.output, args.png)

"""Shapes to particles: set-up time at about 1e6 particles, and what relaxation does to the layout and the error.

Prints two tables. Times are against building the same number of particles with geometry.box in the same
run (the baseline): a polygon with two holes and two STL parts (the 12-triangle cube, written here, and
examples/data/heat_sink.stl).
Relaxation: near-wall spread of the nearest-neighbour distance (std / mean) and the max error of a smooth
manufactured steady solution (consistent + lsq2, Robin h = 2 outside, Dirichlet on the holes) on
a plate with two disc holes, with and without relax=True, at one dx and graded (dx (1 + x): 1 to 3 times dx
across the plate).
Run: python benchmarks/bench_geometry.py [--particles 1e6]
"""
import argparse
import pathlib
import sys
import tempfile
import time

import numpy as np
import trimesh

from sphbc import geometry as G

ROOT = pathlib.Path(__file__).resolve().parents[1]
SINK = ROOT / "examples" / "data" / "heat_sink.stl"
sys.path.insert(0, str(ROOT / "tests"))
from manufactured import near_wall_spread, steady_error  # noqa: E402


def timed(make):
    start = time.perf_counter()
    ps = make()
    return ps, time.perf_counter() - start


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--particles", type=float, default=1e6)
    args = parser.parse_args()
    print(f"{'shape':<34} {'particles':>10} {'time s':>8} {'box time s':>10} {'ratio':>6}")
    outer, holes = [[0, 0], [2, 0], [2, 1], [0, 1]], [[[0.5, 0.3], [0.8, 0.3], [0.8, 0.6], [0.5, 0.6]],
                                                      [[1.2, 0.5], [1.6, 0.2], [1.5, 0.7]]]
    dx2 = np.sqrt(1.9 / args.particles)
    dx3 = args.particles ** (-1 / 3)
    sink_dx = (9.28e-6 / args.particles) ** (1 / 3)
    with tempfile.TemporaryDirectory() as folder:
        cube = pathlib.Path(folder) / "cube.stl"
        trimesh.creation.box(bounds=[[0, 0, 0], [1, 1, 1]]).export(cube)
        for name, make, box in [
                ("polygon with two holes (2D)", lambda: G.polygon(outer, dx2, holes=holes),
                 lambda: G.box([0, 0], [2, 1], dx2)),
                ("STL cube, 12 triangles (3D)", lambda: G.from_mesh(cube, dx3), lambda: G.box([0] * 3, [1] * 3, dx3)),
                ("heat-sink STL, 60 triangles (3D)", lambda: G.from_mesh(SINK, sink_dx),
                 lambda: G.box([0] * 3, [1] * 3, dx3))]:
            ps, t = timed(make)
            _, t_box = timed(box)
            print(f"{name:<34} {ps.n:>10} {t:>8.2f} {t_box:>10.2f} {t / t_box:>6.1f}")
    print()
    print(f"{'plate with two disc holes':<26} {'dx':>6} {'spread':>8} {'max error':>10} {'set-up s':>9}")
    shape = G.Box([0, 0], [2, 1]) - G.Disc([0.7, 0.5], 0.3, tag="hole") - G.Disc([1.4, 0.5], 0.25, tag="hole")
    for graded in (False, True):
        for dx in (0.05, 0.025, 0.0125):
            for relax in (False, True):
                size = (lambda p, s=dx: s * (1 + p[:, 0])) if graded else dx
                ps, t = timed(lambda: shape.particles(size, relax=relax))
                label = ("graded, " if graded else "") + ("relax" if relax else "lattice")
                print(f"{label:<26} {dx:>6} {near_wall_spread(ps):>8.4f} "
                      f"{steady_error(ps, 'smooth', dirichlet=('hole',)):>10.3e} {t:>9.2f}")


if __name__ == "__main__":
    main()

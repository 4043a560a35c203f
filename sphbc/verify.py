"""Quick verification cases (METHOD.md section 7) with error bounds, for ``sphbc verify``, and the standards'
validation cases (``sphbc verify --suite iso10211``).

Each analytical case builds a problem with the public API, solves it exactly in time and compares the result
with the analytical solution; the bounds are about 1.5x the errors measured at these resolutions. The standards'
cases (:mod:`sphbc.standards`) are solved steady and compared with the standards' tables and tolerances.
"""
import time

import numpy as np

from . import analytic, geometry, standards
from .conditions import Dirichlet, Neumann, Robin
from .problem import HeatProblem
from .simulation import solve
from .steady import solve_steady


def _slab(n, closure, condition, exact):
    ps = geometry.line(0.0, 1.0, 1.0 / n)
    pb = HeatProblem(ps, initial=0.0 if isinstance(condition, Neumann) else 1.0, closure=closure,
                     boundary={"xmin": Neumann(0.0), "xmax": condition})
    return pb, lambda x, t: exact(x[:, 0], t)


def _square(n, closure):
    ps = geometry.box([0, 0], [1, 1], 1.0 / n)
    return (HeatProblem(ps, initial=1.0, closure=closure, boundary={t: Robin(h=2.0, T_inf=0.0) for t in ps.tag_names}),
            lambda x, t: analytic.box_robin(x, t, [0, 0], [1, 1], h=2.0))


def _cube(n, closure):
    ps = geometry.box([0, 0, 0], [1, 1, 1], 1.0 / n)
    return (HeatProblem(ps, initial=1.0, closure=closure, boundary={t: Robin(h=2.0, T_inf=0.0) for t in ps.tag_names}),
            lambda x, t: analytic.box_robin(x, t, [0] * 3, [1] * 3, h=2.0))


def _dirichlet_slab(n, closure):
    ps = geometry.line(0.0, 1.0, 1.0 / n)
    return (HeatProblem(ps, initial=1.0, boundary={"xmin": Dirichlet(0.0), "xmax": Dirichlet(0.0)}),
            lambda x, t: analytic.slab_dirichlet(x[:, 0], t))


def _insulated(n, closure):
    ps = geometry.box([0, 0], [1, 1], 1.0 / n)
    mode = lambda x, t: analytic.insulated_square(x[:, 0], x[:, 1], t)   # noqa: E731
    return (HeatProblem(ps, initial=lambda x: mode(x, 0.0), closure=closure,
                        boundary={t: Neumann(0.0) for t in ps.tag_names}), mode)


def _disc(n, closure):
    ps = geometry.disc([0, 0], 1.0, 1.0 / n)
    return (HeatProblem(ps, initial=1.0, closure=closure, boundary={"outer": Robin(h=1.0, T_inf=0.0)}),
            lambda x, t: analytic.disc_robin(np.linalg.norm(x, axis=1), t, Bi=1.0))


# (name, description, builder(n, closure) -> (problem, exact), n, closure, t_end, bound)
CASES = [
    ("slab_dirichlet", "1D slab, T = 0 at both ends (case 2)", _dirichlet_slab, 40, "-", 0.1, 7.6e-5),
    ("slab_robin", "1D slab, insulated + Robin Bi = 1 (case 1)",
     lambda n, c: _slab(n, c, Robin(h=1.0, T_inf=0.0), lambda x, t: analytic.slab_robin(x, t, Bi=1.0)), 40, "esmaili", 0.1, 1.1e-2),
    ("slab_robin", "1D slab, insulated + Robin Bi = 1 (case 1)",
     lambda n, c: _slab(n, c, Robin(h=1.0, T_inf=0.0), lambda x, t: analytic.slab_robin(x, t, Bi=1.0)), 40, "lsq2", 0.1, 1.5e-4),
    ("slab_flux", "1D slab, insulated + flux q = 1 (case 3)",
     lambda n, c: _slab(n, c, Neumann(q=1.0), lambda x, t: analytic.slab_flux(x, t, q=1.0)), 40, "esmaili", 0.1, 2.2e-2),
    ("slab_flux", "1D slab, insulated + flux q = 1 (case 3)",
     lambda n, c: _slab(n, c, Neumann(q=1.0), lambda x, t: analytic.slab_flux(x, t, q=1.0)), 40, "lsq2", 0.1, 2.4e-4),
    ("square_robin", "unit square, Robin Bi = 1 on all edges (case 4)", _square, 20, "esmaili", 0.1, 3.7e-2),
    ("square_robin", "unit square, Robin Bi = 1 on all edges (case 4)", _square, 20, "lsq2", 0.1, 2.3e-3),
    ("insulated_square", "insulated unit square, cos-cos mode (case 5)", _insulated, 20, "lsq2", 0.05, 3.4e-3),
    ("disc_robin", "disc R = 1, Robin Bi = 1 (case 6)", _disc, 20, "lsq2", 0.1, 1.3e-3),
    ("cube_robin", "unit cube, Robin on all faces", _cube, 8, "lsq2", 0.05, 3.4e-2),
]


def run_all():
    """Rows (name, description, closure, dx, max error, bound, seconds)."""
    rows = []
    for name, description, build, n, closure, t_end, bound in CASES:
        start = time.perf_counter()
        problem, exact = build(n, None if closure == "-" else closure)
        res = solve(problem, t_end, integrator="exponential")
        error = float(np.abs(res.T[-1] - exact(problem.particles.x, t_end)).max())
        rows.append((name, description, closure, 1.0 / n, error, bound, time.perf_counter() - start))
    return rows


def solve_section(build, dx, **numerics):
    """(particles, steady Result, seconds) of a section of :mod:`sphbc.standards` built at spacing dx, under the
    discretisation keywords ``numerics``."""
    start = time.perf_counter()
    ps, boundary, conductivity = build(dx)
    res = solve_steady(HeatProblem(ps, conductivity=conductivity, boundary=boundary, **numerics))
    return ps, res, time.perf_counter() - start


def _balance_row(case, res, inside, outside, seconds):
    heat_in, heat_out = -float(res.heat_rate(inside)[0]), float(res.heat_rate(outside)[0])
    return (case, "|heat in - heat out| / heat in", abs(heat_in - heat_out) / heat_in, 0.0, 1e-10, seconds)


def iso10211_suite():
    """Rows (case, quantity, value, reference, tolerance, seconds) of the standards' validation cases at a
    default resolution: ISO 10211 case 1 (the default discretisation, dx = AB / 8: the largest of the 28
    temperature differences from the table), case 2 (``laplacian="voronoi"``, dx = 0.5 mm and graded,
    :data:`sphbc.standards.GRADED`: the nine temperatures and the heat flow) and ISO 10077-2 D.4 (voronoi,
    dx = 1 mm: the heat flow against a finite-element reference, 0.3 %), with the heat balance of the last two. A row passes where |value - reference| <= tolerance."""
    rows = []
    one, two, d4 = standards.iso10211_case1, standards.iso10211_case2, standards.iso10077_d4
    ps, res, seconds = solve_section(standards.column, one.AB / 8)
    table = np.array(one.T_ref_standard)
    computed = np.array([[standards.temperature_at(ps, res.T[0], (x, y)) for x in one.grid_x]
                         for y in one.grid_y])
    rows.append(("ISO 10211 case 1", "max |T - T_table| over 28 points, K", float(np.abs(computed - table).max()),
                 0.0, one.tolerance_K, seconds))
    for case, dx in (("ISO 10211 case 2", 0.5e-3), ("ISO 10211 case 2, graded", standards.GRADED)):
        ps, res, seconds = solve_section(standards.aluminium_profile, dx, laplacian="voronoi")
        for name, point in two.points.items():
            rows.append((case, f"T at {name}, C", standards.temperature_at(ps, res.T[0], point), two.T_ref[name],
                         two.tolerance["T_K"], seconds))
        rows.append((case, "heat flow, W/m", -float(res.heat_rate("inside")[0]), two.heat_flow_ref_W_per_m,
                     two.tolerance["heat_flow_W_per_m"], seconds))
        rows.append(_balance_row(case, res, "inside", "outside", seconds))
    ps, res, seconds = solve_section(standards.window_frame, 1e-3, laplacian="voronoi")
    reference = d4.reference_heat_flow_W_per_m
    rows.append(("ISO 10077-2 D.4", "heat flow, W/m (FEM reference)", -float(res.heat_rate("internal")[0]),
                 reference, 3e-3 * reference, seconds))
    rows.append(_balance_row("ISO 10077-2 D.4", res, "internal", "external", seconds))
    return rows

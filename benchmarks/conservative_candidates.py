"""Candidates for a conservative operator (issue: heat in equals heat out), side by side with today's default.

Two-point fluxes on the particles' Voronoi cells clipped to the shape ("voronoi"): particle i is a control volume
(its clipped cell, area V_i), the flux between neighbours i and j is k A_ij (T_j - T_i) / |x_j - x_i| with A_ij the
length of their shared cell edge (perpendicular to x_j - x_i and halving it), and the cell edges on the walls carry
the conditions: q A (Neumann), h (T_inf - T_i) A (Robin); Dirichlet particles keep their value. The weights are
positive and symmetric, so the matrix is an M-matrix (maximum principle, real negative eigenvalues, CG + AMG), and
every pair's flux cancels in the sum over particles: heat in equals heat out to round-off. Today's default is the
consistent Laplacian with the lsq2 closures (``sphbc.solve_steady``).

Case: the unit square, 20 % disorder, k = 1, T = sin(pi x) sin(pi y) + x^2 with its source; "dirichlet" on all
walls, or "mixed" (xmin Dirichlet, xmax and ymax Robin h = 2, ymin Neumann, data from T). Printed per size: max
error of T and its observed order, the heat rate through xmin against the exact integral (relative error), the
heat balance (|out - released| / released), the build and solve times, CG iterations with smoothed-aggregation
AMG, the share of negative weights, and the largest real part and imaginary part of the eigenvalues (n = 20).
Only boxes here: the clipping is by the box's walls (a prototype of the candidate, not a general builder).

Run: python benchmarks/conservative_candidates.py [--sizes 20 40 80 160] [--scale 100 316 1000]
"""
import argparse
import math
import time

import numpy as np
from scipy import sparse
from scipy.integrate import quad
from scipy.sparse.linalg import spsolve
from scipy.spatial import Voronoi

import sphbc

PI = math.pi
SIDES = ("xmin", "xmax", "ymin", "ymax")


def exact(x):
    return np.sin(PI * x[:, 0]) * np.sin(PI * x[:, 1]) + x[:, 0] ** 2


def gradient(x):
    return np.stack([PI * np.cos(PI * x[:, 0]) * np.sin(PI * x[:, 1]) + 2 * x[:, 0],
                     PI * np.sin(PI * x[:, 0]) * np.cos(PI * x[:, 1])], axis=1)


def source(x):
    return 2 * PI ** 2 * np.sin(PI * x[:, 0]) * np.sin(PI * x[:, 1]) - 2.0


NORMALS = {"xmin": (-1.0, 0.0), "xmax": (1.0, 0.0), "ymin": (0.0, -1.0), "ymax": (0.0, 1.0)}
KINDS = {"dirichlet": dict.fromkeys(SIDES, "dirichlet"),
         "mixed": {"xmin": "dirichlet", "xmax": "robin", "ymin": "neumann", "ymax": "robin"}}
H = 2.0


def outflux(x, side):
    """-k grad T . n on a side (W/m^2), from the exact field."""
    return -gradient(x) @ np.array(NORMALS[side])


def t_inf(x, side):
    """T_inf of a Robin side such that -dT/dn = H (T - T_inf) holds for the exact field."""
    return exact(x) - outflux(x, side) / H


def exact_rate(side):
    """Heat leaving through ``side`` (W/m), the integral of -k dT/dn along it."""
    def point(s):
        return {"xmin": (0.0, s), "xmax": (1.0, s), "ymin": (s, 0.0), "ymax": (s, 1.0)}[side]
    return quad(lambda s: float(outflux(np.array([point(s)]), side)[0]), 0.0, 1.0, epsabs=1e-13)[0]


def particles(n):
    return sphbc.geometry.box([0.0, 0.0], [1.0, 1.0], 1.0 / n).perturbed(eps=0.2, seed=1)


def clip(polygon, lower, upper):
    """Sutherland-Hodgman: the convex ``polygon`` (m, 2), counter-clockwise, clipped to the box."""
    for axis in (0, 1):
        for bound, sign in ((lower[axis], 1.0), (upper[axis], -1.0)):
            inside = sign * (polygon[:, axis] - bound) >= -1e-15
            out = []
            for k in range(len(polygon)):
                p, q = polygon[k], polygon[(k + 1) % len(polygon)]
                if inside[k]:
                    out.append(p)
                if inside[k] != inside[(k + 1) % len(polygon)]:
                    s = (bound - p[axis]) / (q[axis] - p[axis])
                    out.append(p + s * (q - p))
            polygon = np.array(out)
    return polygon


def area(polygon):
    x, y = polygon[:, 0], polygon[:, 1]
    return 0.5 * float(np.dot(x, np.roll(y, -1)) - np.dot(y, np.roll(x, -1)))


def voronoi_cells(x, lower=(0.0, 0.0), upper=(1.0, 1.0)):
    """(pairs (M, 2), A (M,), V (N,), walls (N, 4) edge lengths on xmin, xmax, ymin, ymax) of the Voronoi cells of
    the points x clipped to the box."""
    lower, upper = np.asarray(lower, float), np.asarray(upper, float)
    n = len(x)
    centre, size = (lower + upper) / 2, float((upper - lower).max())
    far = centre + 10 * size * np.array([[1, 1], [-1, 1], [-1, -1], [1, -1]], float)
    vor = Voronoi(np.vstack([x, far]))
    verts = vor.vertices
    outside_vertex = ((verts < lower - 1e-12) | (verts > upper + 1e-12)).any(axis=1)
    regions = [vor.regions[r] for r in vor.point_region[:n]]
    counts = np.array([len(r) for r in regions])
    flat = np.concatenate(regions)
    cell = np.repeat(np.arange(n), counts)
    angle = np.arctan2(verts[flat, 1] - x[cell, 1], verts[flat, 0] - x[cell, 0])
    order = np.lexsort((angle, cell))
    flat, cell = flat[order], cell[order]
    starts = np.concatenate([[0], np.cumsum(counts)[:-1]])
    following = np.arange(len(flat)) + 1
    following[np.cumsum(counts) - 1] = starts
    p, q = verts[flat], verts[flat[following]]
    V = 0.5 * np.bincount(cell, weights=p[:, 0] * q[:, 1] - p[:, 1] * q[:, 0], minlength=n)
    walls = np.zeros((n, 4))
    cut = np.unique(cell[outside_vertex[flat]])
    for i in cut:
        polygon = clip(verts[flat[cell == i]], lower, upper)
        V[i] = area(polygon)
        for k in range(len(polygon)):
            a, b = polygon[k], polygon[(k + 1) % len(polygon)]
            for side, (axis, bound) in enumerate(((0, lower[0]), (0, upper[0]), (1, lower[1]), (1, upper[1]))):
                if abs(a[axis] - bound) < 1e-12 and abs(b[axis] - bound) < 1e-12:
                    walls[i, side] += float(np.linalg.norm(b - a))
    keep = (vor.ridge_points < n).all(axis=1)
    pairs = vor.ridge_points[keep]
    ends = np.array([vor.ridge_vertices[k] for k in np.flatnonzero(keep)])
    a, b = verts[ends[:, 0]], verts[ends[:, 1]]
    A = np.linalg.norm(b - a, axis=1)
    crossing = np.flatnonzero(outside_vertex[ends].any(axis=1))
    for k in crossing:                                   # Liang-Barsky on the box
        d, t0, t1 = b[k] - a[k], 0.0, 1.0
        for axis in (0, 1):
            for bound, sign in ((lower[axis], -1.0), (upper[axis], 1.0)):
                p_, q_ = sign * d[axis], sign * (bound - a[k, axis])
                if abs(p_) < 1e-300:
                    t0, t1 = (t0, t1) if q_ >= 0 else (1.0, 0.0)
                elif p_ < 0:
                    t0 = max(t0, q_ / p_)
                else:
                    t1 = min(t1, q_ / p_)
        A[k] = max(t1 - t0, 0.0) * float(np.linalg.norm(d))
    return pairs[A > 0], A[A > 0], V, walls


def solve_voronoi(ps, kind, amg=False):
    """The two-point-flux steady state: T (N,), the heat rates per side, the balance, seconds and iterations."""
    x = ps.x
    start = time.perf_counter()
    pairs, A, V, walls = voronoi_cells(x)
    built = time.perf_counter() - start
    i, j = pairs[:, 0], pairs[:, 1]
    w = A / np.linalg.norm(x[j] - x[i], axis=1)
    n = len(x)
    L = sparse.csr_array((np.concatenate([w, w]), (np.concatenate([i, j]), np.concatenate([j, i]))), shape=(n, n))
    L = L - sparse.diags_array(L.sum(axis=1))            # sum_j w_ij (T_j - T_i)
    sides = KINDS[kind]
    fixed = np.zeros(n, bool)
    rhs = V * source(x)                                   # released in the cell
    robin = np.zeros(n)
    for s, side in enumerate(SIDES):
        on = walls[:, s] > 0
        if sides[side] == "dirichlet":
            fixed |= on
        elif sides[side] == "neumann":
            rhs[on] -= walls[on, s] * outflux(x[on], side)
        else:
            robin[on] += H * walls[on, s]
            rhs[on] += H * walls[on, s] * t_inf(x[on], side)
    T = np.where(fixed, exact(x), 0.0)
    free = ~fixed
    K = (-L + sparse.diags_array(robin)).tocsr()
    b = rhs[free] - K[free][:, fixed] @ T[fixed]
    M = K[free][:, free].tocsr()
    start = time.perf_counter()
    iterations = None
    if amg:
        import pyamg
        residuals = []
        T[free] = pyamg.smoothed_aggregation_solver(M).solve(b, tol=1e-10, accel="cg", residuals=residuals)
        iterations = len(residuals) - 1
    else:
        T[free] = spsolve(M.tocsc(), b)
    solved = time.perf_counter() - start
    out = L @ T + V * source(x)                          # heat leaving each cell through its wall edges
    rates = {}
    for s, side in enumerate(SIDES):                      # a corner's heat shared by its sides by edge length
        share = np.divide(walls[:, s], walls.sum(axis=1), out=np.zeros(n), where=walls.sum(axis=1) > 0)
        rates[side] = float(np.sum(out * share))
    released = float(np.sum(V * source(x)))
    balance = abs(sum(rates.values()) - released) / abs(released)
    return dict(T=T, rates=rates, balance=balance, built=built, solved=solved, iterations=iterations, L=L, V=V,
                fixed=fixed, negative=float(np.mean(w < 0)))


def solve_lsq2(ps, kind):
    """Today's default (consistent + lsq2) through sphbc: T, heat rates per side, balance, build and solve times."""
    sides = KINDS[kind]
    boundary = {}
    for side in SIDES:
        if sides[side] == "dirichlet":
            boundary[side] = sphbc.Dirichlet(lambda x: exact(x))
        elif sides[side] == "neumann":
            boundary[side] = sphbc.Neumann(q=lambda x, side=side: outflux(x, side))
        else:
            boundary[side] = sphbc.Robin(h=H, T_inf=lambda x, side=side: t_inf(x, side))
    problem = sphbc.HeatProblem(ps, source=lambda x: source(x), boundary=boundary)
    start = time.perf_counter()
    system = sphbc.assemble(problem)
    built = time.perf_counter() - start
    start = time.perf_counter()
    res = sphbc.solve_steady(problem)
    solved = time.perf_counter() - start - system.setup_seconds
    rates = {side: float(r[0]) for side, r in res.heat_rates().items()}
    released = float(ps.volume @ source(ps.x))
    return res.T[0], rates, abs(sum(rates.values()) - released) / abs(released), built, solved, system


def accuracy(sizes):
    for kind in KINDS:
        reference = exact_rate("xmin")
        print(f"\n{kind} walls: max |T - T_exact| (order), heat rate through xmin (exact {reference:.6f} W/m), "
              f"balance |out - released| / released")
        print(f"{'n':>5} {'N':>7} | {'voronoi err':>11} {'ord':>5} {'rate err':>9} {'balance':>8} {'neg w':>6} | "
              f"{'lsq2 err':>9} {'ord':>5} {'rate err':>9} {'balance':>8}")
        last = None
        for n in sizes:
            ps = particles(n)
            v = solve_voronoi(ps, kind)
            Tl, rl, bl, *_ = solve_lsq2(ps, kind)
            ev, el = np.abs(v["T"] - exact(ps.x)).max(), np.abs(Tl - exact(ps.x)).max()
            orders = ("", "") if last is None else tuple(f"{math.log(a / b, 2):.2f}" for a, b in zip(last, (ev, el)))
            last = (ev, el)
            rate_v = abs(v["rates"]["xmin"] - reference) / abs(reference)
            rate_l = abs(rl["xmin"] - reference) / abs(reference)
            print(f"{n:>5} {ps.n:>7} | {ev:>11.3e} {orders[0]:>5} {rate_v:>9.2e} {v['balance']:>8.1e} "
                  f"{v['negative']:>6.1%} | "
                  f"{el:>9.3e} {orders[1]:>5} {rate_l:>9.2e} {bl:>8.1e}")


def spectra():
    ps = particles(20)
    v = solve_voronoi(ps, "mixed")
    free = ~v["fixed"]
    K = (sparse.diags_array(1.0 / v["V"]) @ v["L"]).toarray()[np.ix_(free, free)]
    lam = np.linalg.eigvals(K)
    _, _, _, _, _, system = solve_lsq2(ps, "mixed")
    mu = np.linalg.eigvals(system.matrix(0.0).toarray())
    print(f"\neigenvalues (n = 20, mixed walls): voronoi max Re {lam.real.max():.3g}, max |Im| "
          f"{np.abs(lam.imag).max():.2g}; lsq2 max Re {mu.real.max():.3g}, max |Im| {np.abs(mu.imag).max():.3g}")


def scaling(sides):
    print("\nbuild and steady solve (mixed walls) against today's default in the same run; voronoi solved by CG + "
          "smoothed-aggregation AMG to 1e-10")
    print(f"{'N':>8} | {'voronoi build s':>15} {'AMG s':>7} {'CG it':>6} | {'lsq2 build s':>12} {'solve s':>8} | "
          f"{'build ratio':>11}")
    base = None
    for n in sides:
        ps = particles(n)
        v = solve_voronoi(ps, "mixed", amg=True)
        built_v, solved_v, iterations = v["built"], v["solved"], v["iterations"]
        if ps.n <= 2.6e5:
            _, _, _, built_l, solved_l, _ = solve_lsq2(ps, "mixed")
            lsq = f"{built_l:>12.2f} {solved_l:>8.2f} | {built_v / built_l:>11.2f}"
        else:
            lsq = f"{'-':>12} {'-':>8} | {'-':>11}"
        growth = "" if base is None else f"   N^{math.log(built_v / base[1], ps.n / base[0]):.2f}"
        base = base or (ps.n, built_v)
        print(f"{ps.n:>8} | {built_v:>15.2f} {solved_v:>7.2f} {iterations:>6} | {lsq}{growth}")


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--sizes", type=int, nargs="+", default=[20, 40, 80, 160])
    parser.add_argument("--scale", type=int, nargs="+", default=[100, 316, 1000])
    args = parser.parse_args()
    accuracy(args.sizes)
    spectra()
    scaling(args.scale)


if __name__ == "__main__":
    main()

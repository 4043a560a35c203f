"""Candidates for a conservative operator (issue: heat in equals heat out), side by side with today's default.

Two-point fluxes on the particles' Voronoi cells clipped to the shape ("voronoi"): particle i is a control volume
(its clipped cell, area V_i), the flux between neighbours i and j is k A_ij (T_j - T_i) / |x_j - x_i| with A_ij the
length of their shared cell edge (perpendicular to x_j - x_i and halving it), and the cell edges on the walls carry
the conditions: q A (Neumann), h (T_inf - T_i) A (Robin); Dirichlet particles keep their value. The weights are
positive and symmetric, so the matrix is an M-matrix (maximum principle, real negative eigenvalues, CG + AMG), and
every pair's flux cancels in the sum over particles: heat in equals heat out to round-off. Today's default is the
consistent Laplacian with the lsq2 closures (``sphbc.solve_steady``).

Cases, 20 % disorder, k = 1, T = prod_k sin(pi x_k) + x^2 with its source: the unit square and cube, all walls
Dirichlet or "mixed" (xmin Dirichlet, the other min walls Neumann, the max walls Robin h = 2, data from T); a disc
with Robin walls and an L (a reentrant corner); a ball with Robin walls and an L-block (a reentrant edge); three
materials meeting at a point (a T-junction, k 1 | 10 | 0.1) against an extrapolated finite-volume heat flow.
Printed per size: max error of T and its observed order, the heat rate through xmin against the exact integral
(relative), the heat balance |out - released| / released, the share of negative weights; the eigenvalues' largest
real and imaginary parts; build and solve seconds with CG iterations (smoothed-aggregation AMG) as N grows.
The cells are made three ways: clipped to boxes by mirror images across their walls (exact), clipped to a 2D shape
by shapely (exact), and from the particle set alone by mirror images across each boundary face's tangent plane
("mirrored": no shape needed, 2D and 3D). A prototype of the candidate, not yet a discretisation of sphbc.

Run: python benchmarks/conservative_candidates.py [--sizes 20 40 80 160] [--sizes3 8 12 16 24 32]
     [--shapes3 10 16 20 26] [--scale 100 316 1000] [--scale3 20 46]
"""
import argparse
import itertools
import math
import time

import numpy as np
from scipy import sparse
from scipy.sparse.linalg import spsolve
from scipy.spatial import Voronoi

import sphbc
from sphbc.voronoi import cell_faces

PI = math.pi


def exact(x):
    return np.prod(np.sin(PI * x), axis=1) + x[:, 0] ** 2


def gradient(x):
    s, c = np.sin(PI * x), np.cos(PI * x)
    g = np.stack([PI * c[:, k] * np.prod(np.delete(s, k, axis=1), axis=1) for k in range(x.shape[1])], axis=1)
    g[:, 0] += 2 * x[:, 0]
    return g


def source(x):
    return x.shape[1] * PI ** 2 * np.prod(np.sin(PI * x), axis=1) - 2.0


def sides(dim):
    return tuple(f"{axis}{end}" for axis in "xyz"[:dim] for end in ("min", "max"))


def normal(side, dim):
    out = np.zeros(dim)
    out["xyz".index(side[0])] = -1.0 if side.endswith("min") else 1.0
    return out


def kinds(dim):
    """The walls' conditions: all Dirichlet, or mixed (xmin Dirichlet, the other min walls Neumann, max walls Robin)."""
    mixed = {side: "robin" if side.endswith("max") else "neumann" for side in sides(dim)}
    return {"dirichlet": dict.fromkeys(sides(dim), "dirichlet"), "mixed": {**mixed, "xmin": "dirichlet"}}


H = 2.0


def outflux(x, side):
    """-k grad T . n on a wall (W/m^2), from the exact field."""
    return -gradient(x) @ normal(side, x.shape[1])


def t_inf(x, side):
    """T_inf of a Robin wall such that -dT/dn = H (T - T_inf) holds for the exact field."""
    return exact(x) - outflux(x, side) / H


def exact_rate(dim):
    """Heat leaving through xmin: the integral of dT/dx at x = 0, pi (2 / pi)^(dim - 1)."""
    return PI * (2 / PI) ** (dim - 1)


def particles(n, dim=2):
    return sphbc.geometry.box([0.0] * dim, [1.0] * dim, 1.0 / n).perturbed(eps=0.2, seed=1)


def cells_from_faces(x, pairs, A, faces):
    """(walls, V) of cells from their shared faces: a particle's wall faces by the closure of its cell,
    sum_j A_ij n_ij + sum_f A_f n_f = 0, over its face normals ``faces`` {particle: (F, d)} (least squares, F <= d),
    and its volume from the pyramids on the shared faces, V_i = (1/d) sum_j A_ij |x_j - x_i| / 2 (its walls pass
    through x_i)."""
    n, d = x.shape
    i, j = pairs[:, 0], pairs[:, 1]
    r = x[j] - x[i]
    dist = np.linalg.norm(r, axis=1)
    closure = np.zeros((n, d))
    np.add.at(closure, i, A[:, None] * r / dist[:, None])
    np.add.at(closure, j, -A[:, None] * r / dist[:, None])
    walls = {b: np.linalg.lstsq(normals.T, -closure[b], rcond=None)[0].clip(min=0) for b, normals in faces.items()}
    V = np.zeros(n)
    np.add.at(V, i, A * dist / (2 * d))
    np.add.at(V, j, A * dist / (2 * d))
    return walls, V


def voronoi_box(x, lower, upper, margin):
    """(pairs (M, 2), A (M,), V (N,), walls (N, 2d)) of the Voronoi cells of x clipped to the box [lower, upper]:
    the cells of x and its mirror images across the walls near it (within ``margin``), whose cells are symmetric
    about the walls; a face between two particles on k common walls is cut to 1/2^k of its area, and the walls and
    volumes follow from the shared faces (:func:`cells_from_faces`). Columns of walls: xmin, xmax, ymin, ...."""
    n, d = x.shape
    lower, upper = np.asarray(lower, float), np.asarray(upper, float)
    tol = 1e-12 * float((upper - lower).max())
    on_low, on_high = np.abs(x - lower) < tol, np.abs(x - upper) < tol
    near_low, near_high = (x - lower < margin) & ~on_low, (upper - x < margin) & ~on_high
    images = []
    for choice in itertools.product((0, 1, 2), repeat=d):           # per axis: no mirror, the lower, the upper wall
        if not any(choice):
            continue
        take, y = np.ones(n, bool), x.copy()
        for axis, c in enumerate(choice):
            if c:
                take &= (near_low if c == 1 else near_high)[:, axis]
                y[:, axis] = 2 * (lower if c == 1 else upper)[axis] - y[:, axis]
        images.append(y[take])
    pairs, A = cell_faces(np.vstack([x] + images), n)
    on = np.stack([on_low, on_high], axis=2).reshape(n, 2 * d)       # the walls a particle lies on, as the columns
    A = A / 2.0 ** (on[pairs[:, 0]] & on[pairs[:, 1]]).sum(axis=1)
    axes = np.repeat(np.eye(d), 2, axis=0) * np.tile([-1.0, 1.0], d)[:, None]     # the walls' outward normals
    faces = {b: axes[on[b]] for b in np.flatnonzero(on.any(axis=1))}
    areas, V = cells_from_faces(x, pairs, A, faces)
    walls = np.zeros((n, 2 * d))
    for b, a in areas.items():
        walls[b, on[b]] = a
    return pairs, A, V, walls


def voronoi_shape(x, shape):
    """(pairs (M, 2), A (M,), V (N,), walls (N,)) of the Voronoi cells of the 2D points x clipped to the shapely
    geometry ``shape`` (any polygon, holes included): cells and their shared edges cut by the shape, a particle's
    wall length its clipped perimeter less its shared edges."""
    import shapely
    n = len(x)
    (x0, y0, x1, y1), centre = shape.bounds, x.mean(axis=0)
    far = centre + 10 * max(x1 - x0, y1 - y0) * np.array([[1, 1], [-1, 1], [-1, -1], [1, -1]], float)
    vor = Voronoi(np.vstack([x, far]))
    regions = [vor.regions[r] for r in vor.point_region[:n]]
    flat, cell = np.concatenate(regions), np.repeat(np.arange(n), [len(r) for r in regions])
    angle = np.arctan2(vor.vertices[flat, 1] - x[cell, 1], vor.vertices[flat, 0] - x[cell, 0])
    order = np.lexsort((angle, cell))
    cells = shapely.polygons(shapely.linearrings(vor.vertices[flat[order]], indices=cell[order]))
    clipped = shapely.intersection(cells, shape)
    V = shapely.area(clipped)
    keep = (vor.ridge_points < n).all(axis=1)
    pairs = vor.ridge_points[keep]
    ends = np.array([vor.ridge_vertices[k] for k in np.flatnonzero(keep)])
    segments = shapely.linestrings(vor.vertices[ends.ravel()], indices=np.repeat(np.arange(len(ends)), 2))
    A = shapely.length(shapely.intersection(segments, shape))
    shared = np.bincount(pairs[:, 0], weights=A, minlength=n) + np.bincount(pairs[:, 1], weights=A, minlength=n)
    walls = np.maximum(shapely.length(shapely.boundary(clipped)) - shared, 0.0)
    good = A > 1e-14 * np.sqrt(V.mean())
    return pairs[good], A[good], V, walls


def voronoi_mirrored(ps, depth=2.0, landed=0.75):
    """(pairs, A, V, walls) of Voronoi cells bounded by mirror images, from the particle set alone (no shape): the
    particles within ``depth`` dx of each boundary face are mirrored across the face's tangent plane, except
    images that land within ``landed`` dx of a particle (inside the body, beside a reentrant corner); a shared
    face of two particles on one wall counts half (the images make the diagram symmetric about the wall), and the
    walls and volumes follow from the shared faces (:func:`cells_from_faces`)."""
    from scipy.spatial import cKDTree
    x, n, dx = ps.x, ps.n, ps.dx
    tree = cKDTree(x)
    images = []
    for b, normal in zip(ps.face_particle, ps.face_normal):
        near = np.array(tree.query_ball_point(x[b], depth * dx), dtype=int)
        near = near[(x[near] - x[b]) @ normal < -1e-9 * dx]
        images.append(x[near] - 2 * np.outer((x[near] - x[b]) @ normal, normal))
    images = np.unique(np.round(np.concatenate(images) / (1e-9 * dx)), axis=0) * (1e-9 * dx)
    images = images[tree.query(images)[0] > landed * dx]
    pairs, A = cell_faces(np.vstack([x, images]), n)
    tags = [set() for _ in range(n)]
    for b, tag in zip(ps.face_particle.tolist(), ps.face_tag.tolist()):
        tags[b].add(tag)
    A = np.where([bool(tags[a] & tags[c]) for a, c in pairs.tolist()], A / 2, A)
    faces = {b: ps.face_normal[ps.face_particle == b] for b in np.unique(ps.face_particle)}
    areas, V = cells_from_faces(x, pairs, A, faces)
    walls = np.zeros(n)
    for b, a in areas.items():
        walls[b] = a.sum()
    return pairs, A, V, walls


def solve_on_shape(ps, shape, condition):
    """Voronoi two-point fluxes with one condition on the whole boundary: "dirichlet", or "robin" (H, T_inf from the
    exact field with the particles' own face normals); cells clipped to the shapely ``shape``, or bounded by mirror
    images (``shape`` None, :func:`voronoi_mirrored`)."""
    x, n = ps.x, ps.n
    pairs, A, V, walls = voronoi_mirrored(ps) if shape is None else voronoi_shape(x, shape)
    w = A / np.linalg.norm(x[pairs[:, 1]] - x[pairs[:, 0]], axis=1)
    i, j = pairs[:, 0], pairs[:, 1]
    L = sparse.csr_array((np.concatenate([w, w]), (np.concatenate([i, j]), np.concatenate([j, i]))), shape=(n, n))
    L = L - sparse.diags_array(L.sum(axis=1))
    rhs, robin = V * source(x), np.zeros(n)
    fixed = (walls > 0) if condition == "dirichlet" else np.zeros(n, bool)
    if condition == "robin":
        normal = np.zeros((n, ps.dim))
        np.add.at(normal, ps.face_particle, ps.face_normal)
        normal /= np.maximum(np.linalg.norm(normal, axis=1), 1e-300)[:, None]
        ambient = exact(x) + np.einsum("nd,nd->n", gradient(x), normal) / H
        robin, rhs = H * walls, rhs + H * walls * ambient
    T = np.where(fixed, exact(x), 0.0)
    K = (-L + sparse.diags_array(robin)).tocsr()
    free = ~fixed
    T[free] = spsolve(K[free][:, free].tocsc(), rhs[free] - K[free][:, fixed] @ T[fixed])
    released = float(np.sum(V * source(x)))
    out = float(np.sum(L @ T + V * source(x)))
    return T, abs(out - released) / abs(released)


def lsq2_on_shape(ps, condition):
    if condition == "dirichlet":
        bc = sphbc.Dirichlet(lambda x: exact(x))
    else:
        bc = sphbc.Robin(h=H, T_inf=lambda x: exact(x) + np.einsum("nd,nd->n", gradient(x), x - 0.5)
                         / np.linalg.norm(x - 0.5, axis=1) / H)          # a sphere about 0.5: radial normals
    res = sphbc.solve_steady(sphbc.HeatProblem(ps, source=lambda x: source(x),
                                               boundary=dict.fromkeys(ps.tag_names, bc)))
    released = float(ps.volume @ source(ps.x))
    return res.T[0], abs(sum(float(r[0]) for r in res.heat_rates().values()) - released) / abs(released)


def orders(last, n, errors):
    """Observed orders from the errors at the last size (``last`` = (n, *errors), or None) to these at n."""
    if last is None:
        return ("",) * len(errors)
    return tuple(f"{math.log(a / b) / math.log(n / last[0]):.2f}" for a, b in zip(last[1:], errors))


def compare(title, make, solvers, sizes):
    """Max error of T (order) and balance of each of ``solvers`` {label: solve(ps) -> (T, balance)} on the sets
    ``make(dx)`` with 20 % disorder."""
    print(f"\n{title}, 20 % disorder: max |T - T_exact| (order) and balance")
    print(f"{'n':>5} {'N':>7} | " + " | ".join(f"{label + ' err':>12} {'ord':>5} {'balance':>8}" for label in solvers))
    last = None
    for n in sizes:
        ps = make(1.0 / n).perturbed(eps=0.2, seed=1)
        results = [solve(ps) for solve in solvers.values()]
        errors = [np.abs(T - exact(ps.x)).max() for T, _ in results]
        order = orders(last, n, errors)
        last = (n, *errors)
        print(f"{n:>5} {ps.n:>7} | " + " | ".join(f"{e:>12.3e} {o:>5} {b:>8.1e}"
                                                  for e, o, (_, b) in zip(errors, order, results)))


def shapes(sizes):
    """A disc of radius 0.4 about (0.5, 0.5) with Robin walls (curved), and an L (reentrant corner, Dirichlet)."""
    import shapely
    disc = shapely.Point(0.5, 0.5).buffer(0.4, quad_segs=4096)
    corners = [(0, 0), (1, 0), (1, 0.5), (0.5, 0.5), (0.5, 1), (0, 1)]
    for title, make, shape, condition in (
            ("disc, Robin", lambda dx: sphbc.geometry.disc((0.5, 0.5), 0.4, dx), disc, "robin"),
            ("L-shape, Dirichlet", lambda dx: sphbc.geometry.polygon(corners, dx), shapely.Polygon(corners),
             "dirichlet")):
        compare(title, make, {"clipped": lambda ps: solve_on_shape(ps, shape, condition),
                              "mirrored": lambda ps: solve_on_shape(ps, None, condition),
                              "lsq2": lambda ps: lsq2_on_shape(ps, condition)}, sizes)


def shapes3(sizes):
    """3D, shape-free cells only (mirror images): a ball of radius 0.4 about (0.5, 0.5, 0.5) with Robin walls, and
    an L-block (the unit cube less a quarter: reentrant edge), Dirichlet."""
    from sphbc.geometry import csg
    block = csg.Box([0, 0, 0], [1, 1, 1]) - csg.Box([0.5, 0.5, -1], [2, 2, 2])
    for title, make, condition in (
            ("3D ball, Robin", lambda dx: sphbc.geometry.ball((0.5, 0.5, 0.5), 0.4, dx), "robin"),
            ("3D L-block, Dirichlet", lambda dx: block.particles(dx), "dirichlet")):
        compare(title, make, {"mirrored": lambda ps: solve_on_shape(ps, None, condition),
                              "lsq2": lambda ps: lsq2_on_shape(ps, condition)}, sizes)


K_T = {"a": 1.0, "b": 10.0, "c": 0.1}         # the T-junction: a below y = 1/2, b (x < 1/2) and c above


def t_materials(x, tol):
    """The materials each point of the T-junction lies in (two or three on the interfaces)."""
    below, left = x[:, 1] <= 0.5 + tol, x[:, 0] <= 0.5 + tol
    above, right = x[:, 1] >= 0.5 - tol, x[:, 0] >= 0.5 - tol
    return [{m for m, inside in (("a", lo), ("b", hi and le), ("c", hi and ri)) if inside}
            for lo, hi, le, ri in zip(below, above, left, right)]


def tjunction_voronoi(n, seed=1):
    """Heat flow through the T-junction (T = 0 at y = 0, 1 at y = 1, insulated sides) by two-point fluxes on
    mirrored cells, with ONE particle at each interface point (its cell in parts of the materials there): a face to
    a particle of material m takes k_m, a face between two interface particles the mean k of the materials they
    share, a face between two materials (no interface particle between) the harmonic mean. Returns the heat in
    through y = 1, out through y = 0, and N."""
    from types import SimpleNamespace
    box = sphbc.geometry.box([0.0, 0.0], [1.0, 1.0], 1.0 / n)
    x, dx, tol = box.x.copy(), box.dx, 1e-9 * box.dx
    materials = t_materials(x, tol)
    jitter = ~box.is_boundary & np.array([len(m) == 1 for m in materials])
    x[jitter] += np.random.default_rng(seed).uniform(-0.2, 0.2, (jitter.sum(), 2)) * dx
    materials = t_materials(x, tol)
    ps = SimpleNamespace(x=x, n=len(x), dx=dx, face_particle=box.face_particle, face_normal=box.face_normal,
                         face_tag=box.face_tag)
    pairs, A, V, walls = voronoi_mirrored(ps)
    k = np.empty(len(pairs))
    for e, (i, j) in enumerate(pairs.tolist()):
        mi, mj = materials[i], materials[j]
        shared = mi & mj
        if len(mi) == 1 or len(mj) == 1:
            k[e] = K_T[next(iter(shared))] if shared else 2 / sum(1 / K_T[m] for m in mi | mj)
        else:
            k[e] = np.mean([K_T[m] for m in shared])
    i, j = pairs[:, 0], pairs[:, 1]
    w = k * A / np.linalg.norm(x[j] - x[i], axis=1)
    L = sparse.csr_array((np.concatenate([w, w]), (np.concatenate([i, j]), np.concatenate([j, i]))),
                         shape=(ps.n, ps.n))
    L = L - sparse.diags_array(L.sum(axis=1))
    top, bottom = np.abs(x[:, 1] - 1) < tol, np.abs(x[:, 1]) < tol
    fixed = top | bottom
    T = np.where(top, 1.0, 0.0)
    free = ~fixed
    A_free = (-L)[free][:, free].tocsc()
    T[free] = spsolve(A_free, -(-L)[free][:, fixed] @ T[fixed])
    out = L @ T                                              # heat leaving each Dirichlet particle's cell
    return -float(out[top].sum()), float(out[bottom].sum()), ps.n


def tjunction_reference(m):
    """Heat flow through the T-junction by cell-centred finite volumes on an m x m grid whose cell edges lie on
    the interfaces (harmonic face conductivities, the walls' values half a cell from the centres)."""
    import pyamg
    h = 1.0 / m
    c = (np.arange(m) + 0.5) * h
    X, Y = np.meshgrid(c, c, indexing="ij")
    kc = np.where(Y < 0.5, K_T["a"], np.where(X < 0.5, K_T["b"], K_T["c"]))
    index = np.arange(m * m).reshape(m, m)
    rows, cols, vals = [], [], []
    for axis in (0, 1):
        a = np.take(kc, range(m - 1), axis=axis)
        b = np.take(kc, range(1, m), axis=axis)
        g = (2 / (1 / a + 1 / b)).ravel()
        p, q = np.take(index, range(m - 1), axis=axis).ravel(), np.take(index, range(1, m), axis=axis).ravel()
        rows += [p, q, p, q]
        cols += [q, p, p, q]
        vals += [-g, -g, g, g]
    top, bottom = index[:, -1], index[:, 0]
    g_top, g_bottom = 2 * kc[:, -1], 2 * kc[:, 0]
    rows += [top, bottom]
    cols += [top, bottom]
    vals += [g_top, g_bottom]
    K = sparse.csr_array((np.concatenate(vals), (np.concatenate(rows), np.concatenate(cols))), shape=(m * m,) * 2)
    b = np.zeros(m * m)
    b[top] = g_top * 1.0
    T = pyamg.smoothed_aggregation_solver(K).solve(b, tol=1e-12, accel="cg")
    return float(np.sum(g_top * (1.0 - T[top])))


def tjunction(sizes, grids=(256, 512, 1024, 2048)):
    """Three materials meeting at a point (k 1 | 10 | 0.1): the heat flow by two-point fluxes against a finite-volume
    reference extrapolated from ``grids`` (its observed order printed); today's operator refuses this set."""
    flows = [tjunction_reference(m) for m in grids]
    p = math.log(abs(flows[-3] - flows[-2]) / abs(flows[-2] - flows[-1]), 2)
    reference = flows[-1] + (flows[-1] - flows[-2]) / (2 ** p - 1)
    print(f"\nT-junction (k = 1 below, 10 | 0.1 above; T = 0 at y = 0, 1 at y = 1): finite volumes on "
          f"{'/'.join(map(str, grids))}^2 cells {' / '.join(f'{q:.6f}' for q in flows)} W/m, order {p:.2f}, "
          f"extrapolated {reference:.6f} W/m")
    print(f"{'n':>5} {'N':>7} | {'heat in':>10} {'heat out':>10} {'in - out':>9} | {'error':>9} {'ord':>5}")
    last = None
    for n in sizes:
        heat_in, heat_out, N = tjunction_voronoi(n)
        error = abs(heat_in - reference) / reference
        order = orders(last, n, [error])[0]
        last = (n, error)
        print(f"{n:>5} {N:>7} | {heat_in:>10.6f} {heat_out:>10.6f} {heat_in - heat_out:>9.1e} | {error:>9.2e} "
              f"{order:>5}")


def solve_voronoi(ps, kind, amg=False):
    """The two-point-flux steady state: T (N,), the heat rates per side, the balance, seconds and iterations."""
    x, dim = ps.x, ps.dim
    start = time.perf_counter()
    pairs, A, V, walls = voronoi_box(x, [0.0] * dim, [1.0] * dim, 1.5 * ps.dx)   # mirrors 1.5 dx deep bound the cells
    built = time.perf_counter() - start
    i, j = pairs[:, 0], pairs[:, 1]
    w = A / np.linalg.norm(x[j] - x[i], axis=1)
    n = len(x)
    L = sparse.csr_array((np.concatenate([w, w]), (np.concatenate([i, j]), np.concatenate([j, i]))), shape=(n, n))
    L = L - sparse.diags_array(L.sum(axis=1))            # sum_j w_ij (T_j - T_i)
    conditions = kinds(dim)[kind]
    fixed = np.zeros(n, bool)
    rhs = V * source(x)                                   # released in the cell
    robin = np.zeros(n)
    for s, side in enumerate(sides(dim)):
        on = walls[:, s] > 0
        if conditions[side] == "dirichlet":
            fixed |= on
        elif conditions[side] == "neumann":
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
    for s, side in enumerate(sides(dim)):                 # a corner's heat shared by its walls by face area
        share = np.divide(walls[:, s], walls.sum(axis=1), out=np.zeros(n), where=walls.sum(axis=1) > 0)
        rates[side] = float(np.sum(out * share))
    released = float(np.sum(V * source(x)))
    balance = abs(sum(rates.values()) - released) / abs(released)
    return dict(T=T, rates=rates, balance=balance, built=built, solved=solved, iterations=iterations, L=L, V=V,
                fixed=fixed, negative=float(np.mean(w < 0)))


def solve_lsq2(ps, kind):
    """Today's default (consistent + lsq2) through sphbc: T, heat rates per side, balance, build and solve times."""
    conditions = kinds(ps.dim)[kind]
    boundary = {}
    for side in sides(ps.dim):
        if conditions[side] == "dirichlet":
            boundary[side] = sphbc.Dirichlet(lambda x: exact(x))
        elif conditions[side] == "neumann":
            boundary[side] = sphbc.Neumann(q=lambda x, side=side: outflux(x, side))
        else:
            boundary[side] = sphbc.Robin(h=H, T_inf=lambda x, side=side: t_inf(x, side))
    problem = sphbc.HeatProblem(ps, source=lambda x: source(x), boundary=boundary)
    start = time.perf_counter()
    system = sphbc.assemble(problem)
    built = time.perf_counter() - start
    start = time.perf_counter()
    res = sphbc.solve_steady(problem, system=system)
    solved = time.perf_counter() - start
    rates = {side: float(r[0]) for side, r in res.heat_rates().items()}
    released = float(ps.volume @ source(ps.x))
    return res.T[0], rates, abs(sum(rates.values()) - released) / abs(released), built, solved, system


def accuracy(sizes, dim):
    for kind in kinds(dim):
        reference = exact_rate(dim)
        print(f"\n{dim}D, {kind} walls: max |T - T_exact| (order), heat rate through xmin (exact {reference:.6f}), "
              f"balance |out - released| / released")
        print(f"{'n':>5} {'N':>7} | {'voronoi err':>11} {'ord':>5} {'rate err':>9} {'balance':>8} {'neg w':>6} | "
              f"{'lsq2 err':>9} {'ord':>5} {'rate err':>9} {'balance':>8}")
        last = None
        for n in sizes:
            ps = particles(n, dim)
            v = solve_voronoi(ps, kind)
            Tl, rl, bl, *_ = solve_lsq2(ps, kind)
            ev, el = np.abs(v["T"] - exact(ps.x)).max(), np.abs(Tl - exact(ps.x)).max()
            order = orders(last, n, (ev, el))
            last = (n, ev, el)
            rate_v = abs(v["rates"]["xmin"] - reference) / abs(reference)
            rate_l = abs(rl["xmin"] - reference) / abs(reference)
            print(f"{n:>5} {ps.n:>7} | {ev:>11.3e} {order[0]:>5} {rate_v:>9.2e} {v['balance']:>8.1e} "
                  f"{v['negative']:>6.1%} | {el:>9.3e} {order[1]:>5} {rate_l:>9.2e} {bl:>8.1e}")


def spectra(n, dim):
    ps = particles(n, dim)
    v = solve_voronoi(ps, "mixed")
    free = ~v["fixed"]
    K = (sparse.diags_array(1.0 / v["V"]) @ v["L"]).toarray()[np.ix_(free, free)]
    lam = np.linalg.eigvals(K)
    _, _, _, _, _, system = solve_lsq2(ps, "mixed")
    mu = np.linalg.eigvals(system.matrix(0.0).toarray())
    print(f"\neigenvalues ({dim}D, n = {n}, mixed walls): voronoi max Re {lam.real.max():.3g}, max |Im| "
          f"{np.abs(lam.imag).max():.2g}; lsq2 max Re {mu.real.max():.3g}, max |Im| {np.abs(mu.imag).max():.3g}")


def scaling(sizes, dim):
    print(f"\n{dim}D build and steady solve (mixed walls) against today's default in the same run; voronoi solved by "
          f"CG + smoothed-aggregation AMG to 1e-10")
    print(f"{'N':>8} | {'voronoi build s':>15} {'AMG s':>7} {'CG it':>6} | {'lsq2 build s':>12} {'solve s':>8} | "
          f"{'build ratio':>11}")
    base = None
    for n in sizes:
        ps = particles(n, dim)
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
    parser.add_argument("--sizes", type=int, nargs="+", default=[20, 40, 80, 160], help="n a side, 2D accuracy")
    parser.add_argument("--sizes3", type=int, nargs="+", default=[8, 12, 16, 24, 32], help="n a side, 3D accuracy")
    parser.add_argument("--shapes3", type=int, nargs="+", default=[10, 16, 20, 26], help="n a side, 3D shapes")
    parser.add_argument("--scale", type=int, nargs="+", default=[100, 316, 1000], help="n a side, 2D scaling")
    parser.add_argument("--scale3", type=int, nargs="+", default=[20, 46], help="n a side, 3D scaling")
    args = parser.parse_args()
    for dim, sizes in ((2, args.sizes), (3, args.sizes3)):
        accuracy(sizes, dim)
    shapes(args.sizes)
    shapes3(args.shapes3)
    tjunction(args.sizes)
    spectra(20, 2)
    spectra(8, 3)
    for dim, sizes in ((2, args.scale), (3, args.scale3)):
        scaling(sizes, dim)


if __name__ == "__main__":
    main()

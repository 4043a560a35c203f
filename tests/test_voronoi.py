"""The conservative discretisation (laplacian="voronoi"): exact for linear fields, second order on disordered
particles in 1D, 2D and 3D, heat in = heat out to round-off, an M-matrix, any number of materials meeting."""
import math

import numpy as np
import pytest
from numpy.testing import assert_allclose
from scipy import sparse
from scipy.sparse.linalg import eigsh
from scipy.spatial import ConvexHull, Voronoi, cKDTree

import sphbc
from sphbc import standards
from sphbc import geometry as G
from sphbc.voronoi import control_volumes

VORONOI = sphbc.Discretisation(laplacian="voronoi")
H = 2.0


def exact(x):
    return np.prod(np.sin(math.pi * x), axis=1) + x[:, 0] ** 2


def gradient(x):
    s, c = np.sin(math.pi * x), np.cos(math.pi * x)
    g = np.stack([math.pi * c[:, k] * np.prod(np.delete(s, k, axis=1), axis=1) for k in range(x.shape[1])], axis=1)
    g[:, 0] += 2 * x[:, 0]
    return g


def source(x):
    return x.shape[1] * math.pi ** 2 * np.prod(np.sin(math.pi * x), axis=1) - 2.0


def mixed(dim, field, grad, k=1.0):
    """xmin Dirichlet, the other min walls Neumann, the max walls Robin (h = H), all from the field."""
    out = {}
    for axis in "xyz"[:dim]:
        for end, sign in (("min", -1.0), ("max", 1.0)):
            normal = np.zeros(dim)
            normal["xyz".index(axis)] = sign
            q = (lambda x, n=normal: -k * grad(x) @ n)
            if axis + end == "xmin":
                out["xmin"] = sphbc.Dirichlet(lambda x: field(x))
            elif end == "min":
                out[axis + end] = sphbc.Neumann(q=q)
            else:
                out[axis + end] = sphbc.Robin(h=H, T_inf=lambda x, q=q: field(x) - q(x) / H)
    return out


def steady(ps, boundary, **options):
    return sphbc.solve_steady(sphbc.HeatProblem(ps, boundary=boundary, discretisation=VORONOI, **options))


@pytest.mark.parametrize("dim", [1, 2, 3])
def test_linear_fields_are_exact_on_disordered_particles(dim):
    g = np.array([0.7, -0.3, 0.4])[:dim]
    field = lambda x: 1.0 + x @ g
    ps = G.box([0.0] * dim, [1.0] * dim, 1 / 7).perturbed(0.3, seed=3)
    res = steady(ps, mixed(dim, field, lambda x: np.broadcast_to(g, x.shape), k=2.5), conductivity=2.5)
    assert_allclose(res.T[0], field(ps.x), atol=1e-11)
    rates = res.heat_rates()
    assert_allclose(rates["xmin"], 2.5 * g[0], rtol=1e-10)            # k dT/dx over the unit face


@pytest.mark.parametrize("dim,sizes", [(1, (20, 40, 80)), (2, (10, 20, 40)),
                                       pytest.param(3, (6, 12, 18), marks=pytest.mark.slow)])
def test_second_order_with_dirichlet_neumann_robin_and_balance_to_round_off(dim, sizes):
    errors = []
    for n in sizes:
        ps = G.box([0.0] * dim, [1.0] * dim, 1 / n).perturbed(0.2, seed=1)
        res = steady(ps, mixed(dim, exact, gradient), source=lambda x: source(x))
        errors.append(np.abs(res.T[0] - exact(ps.x)).max())
        balance = res.stats["heat_balance"]
        assert abs(balance["imbalance"]) <= 1e-12 * abs(balance["source"])
        released = float(control_volumes(ps).volume @ source(ps.x))
        assert sum(float(r[0]) for r in res.heat_rates().values()) == pytest.approx(released, rel=1e-12)
    orders = [math.log(a / b) / math.log(2 if dim < 3 else 1.5) for a, b in zip(errors, errors[1:])]
    orders[-1] = math.log(errors[-2] / errors[-1]) / math.log(sizes[-1] / sizes[-2])
    assert min(orders) > 1.75, orders


BLOCK = G.csg.Box([0, 0, 0], [1, 1, 1]) - G.csg.Box([0.5, 0.5, -1], [2, 2, 2])     # a reentrant edge
SHAPES = {"disc, Robin": (lambda dx: G.disc((0.5, 0.5), 0.4, dx), (20, 40, 80), "robin"),
          "L, Dirichlet": (lambda dx: G.polygon([(0, 0), (1, 0), (1, .5), (.5, .5), (.5, 1), (0, 1)], dx),
                           (10, 20, 40, 80), "dirichlet"),
          "ball, Robin": (lambda dx: G.ball((0.5, 0.5, 0.5), 0.4, dx), (8, 12, 24), "robin"),
          "L-block, Dirichlet": (lambda dx: BLOCK.particles(dx), (10, 16, 20), "dirichlet")}


@pytest.mark.parametrize("shape", [pytest.param(name, marks=[pytest.mark.slow] if "block" in name or "ball" in name
                                                 else []) for name in SHAPES])
def test_curved_and_reentrant_shapes_converge_at_second_order(shape):
    """Curved walls (Robin data from the field with the particles' own normals) and reentrant corners and edges:
    observed order above 1.7 over the sizes, balance to round-off."""
    make, sizes, kind = SHAPES[shape]
    errors = []
    for n in sizes:
        ps = make(1 / n).perturbed(0.2, seed=1)
        ambient = exact(ps.x) + np.einsum("nd,nd->n", gradient(ps.x), ps.normal) / H
        condition = sphbc.Robin(h=H, T_inf=ambient) if kind == "robin" else sphbc.Dirichlet(lambda x: exact(x))
        res = steady(ps, dict.fromkeys(ps.tag_names, condition), source=lambda x: source(x))
        errors.append(np.abs(res.T[0] - exact(ps.x)).max())
        assert abs(res.stats["heat_balance"]["imbalance_percent"]) < 1e-8
    order = math.log(errors[0] / errors[-1]) / math.log(sizes[-1] / sizes[0])
    assert order > 1.7, errors


def test_a_plate_with_a_hole_converges():
    """A concave curved wall (a hole, Robin) in a square with Dirichlet sides: interior particles whose cells reach
    the hole between its boundary particles carry a piece of its wall (contacts); observed order above 1.3."""
    errors = []
    for n in (20, 40, 80):
        ps = (G.csg.Box([0, 0], [1, 1]) - G.csg.Disc([0.5, 0.5], 0.25)).particles(1 / n).perturbed(0.2, seed=1)
        ambient = exact(ps.x) + np.einsum("nd,nd->n", gradient(ps.x), ps.normal) / H
        boundary = {tag: sphbc.Dirichlet(lambda x: exact(x)) for tag in ps.tag_names}
        boundary["disc"] = sphbc.Robin(h=H, T_inf=ambient)
        res = steady(ps, boundary, source=lambda x: source(x))
        errors.append(np.abs(res.T[0] - exact(ps.x)).max())
        assert abs(res.stats["heat_balance"]["imbalance_percent"]) < 1e-9
    assert math.log(errors[0] / errors[-1]) / math.log(4) > 1.3, errors


@pytest.mark.slow
def test_a_bracket_with_5_mm_walls_and_a_hole_balances_and_is_stable():
    """A CAD-like part at dx = 1 mm: an L of 5 mm plates with a 10 mm hole through the base held at 100 C, Robin
    elsewhere. Heat in = heat out to 1e-10; S symmetric with off-diagonal entries >= 0 and its eigenvalue nearest
    0 negative (so every eigenvalue of K = M^-1 S is real and negative)."""
    mm = 1e-3
    shape = ((G.csg.Box([0, 0, 0], [40 * mm, 30 * mm, 5 * mm]) | G.csg.Box([0, 0, 0], [5 * mm, 30 * mm, 40 * mm]))
             - G.csg.Cylinder([25 * mm, 15 * mm, -mm], [25 * mm, 15 * mm, 6 * mm], 5 * mm, tag="hole"))
    ps = shape.particles(mm)
    boundary = {tag: sphbc.Robin(h=10.0, T_inf=20.0) for tag in ps.tag_names}
    boundary["hole"] = sphbc.Dirichlet(100.0)
    pb = sphbc.HeatProblem(ps, conductivity=50.0, density=7800.0, heat_capacity=500.0, boundary=boundary,
                           discretisation=VORONOI)
    system = sphbc.assemble(pb)
    res = sphbc.solve_steady(pb, system=system)
    rates = res.heat_rates()
    assert abs(sum(float(r[0]) for r in rates.values())) <= 1e-10 * abs(float(rates["hole"][0]))
    M, S = system.symmetric_form(0.0)
    assert abs(S - S.T).max() == 0.0 and (S - sparse.diags_array(S.diagonal())).min() >= 0
    scale = sparse.diags_array(1 / np.sqrt(M))
    nearest = eigsh((scale @ S @ scale).tocsc(), k=1, sigma=0, which="LM", return_eigenvectors=False)
    assert nearest.max() < 0


@pytest.mark.slow
def test_an_stl_part_is_exact_for_a_linear_field():
    """The heat sink of examples/data (an STL, fins 1 mm thick, dx = 1 mm), Dirichlet data of a linear field."""
    from pathlib import Path
    path = Path(__file__).resolve().parents[1] / "examples" / "data" / "heat_sink.stl"
    sink = G.from_mesh(str(path), 0.001, feature_angle=30.0,
                       tags=lambda centroids, normals: np.where(normals[:, 1] < -0.99, "base", "fins"))
    field = lambda x: 1 + x @ np.array([10.0, 5.0, 3.0])
    res = steady(sink, {tag: sphbc.Dirichlet(lambda x: field(x)) for tag in sink.tag_names})
    assert_allclose(res.T[0], field(sink.x), atol=1e-12)


def test_a_point_cloud_converges_at_second_order():
    """geometry.from_points of a disturbed disc (its boundary and normals found from the cloud), Robin walls."""
    errors = []
    for n in (20, 40, 80):
        ps = G.from_points(G.disc([0.5, 0.5], 0.4, 1 / n).perturbed(0.2, seed=1).x)
        ambient = exact(ps.x) + np.einsum("nd,nd->n", gradient(ps.x), ps.normal) / H
        res = steady(ps, dict.fromkeys(ps.tag_names, sphbc.Robin(h=H, T_inf=ambient)), source=lambda x: source(x))
        errors.append(np.abs(res.T[0] - exact(ps.x)).max())
    assert math.log(errors[0] / errors[-1]) / math.log(4) > 1.8, errors


@pytest.mark.parametrize("lower, upper", [([0.04, 0.04, 0.04], [0.06, 0.06, 0.06]),
                                          ([0.04, 0.04, 0.0], [0.06, 0.06, 0.1])])
def test_3d_cells_tile_each_material_at_interface_edges(lower, upper):
    """A steel block in insulation (inside, or through from face to face): the cells on the block's convex edges
    (each particle's two interface faces, one row for the closures, two planes for the cells) and on the
    insulation's reentrant edges (three quarters of a face between two edge particles, both beside the other
    wall) sum to each material's volume to 1e-9, also where the reentrant edges meet the outer faces (0.14 % over
    while the three quarters were judged beside one particle of the pair)."""
    shape = G.csg.Box([0, 0, 0], [0.1, 0.1, 0.1]).of("insulation") | G.csg.Box(lower, upper).of("steel")
    ps = shape.particles(0.01)
    volume = control_volumes(ps).volume
    steel = np.prod(np.subtract(upper, lower))
    assert volume[ps.material == "steel"].sum() == pytest.approx(steel, rel=1e-9)
    assert volume[ps.material == "insulation"].sum() == pytest.approx(1e-3 - steel, rel=1e-9)


@pytest.mark.parametrize("dx", [0.1, 0.05])
def test_the_cells_of_an_l_block_tile_it(dx):
    """A reentrant edge from face to face: the cells sum to the block's 0.75 to 1e-12 (0.7502 and 0.7507 at 0.1,
    by the orientation of qhull's faces, while the three quarters on the edge were judged beside one particle)."""
    assert control_volumes(BLOCK.particles(dx)).volume.sum() == pytest.approx(0.75, rel=1e-12)


def scipy_faces(points, n):
    """{(i, j): area} of the bounded faces between the first n points from scipy's Voronoi diagram, a polygon's
    area by the shoelace formula over its vertices in angular order about their mean (the reference)."""
    vor = Voronoi(points)
    out = {}
    for (i, j), vertices in zip(vor.ridge_points.tolist(), vor.ridge_vertices):
        if i >= n or j >= n or -1 in vertices:
            continue
        v = vor.vertices[vertices]
        if points.shape[1] == 2:
            area = np.linalg.norm(v[1] - v[0])
        else:
            e = points[j] - points[i]
            e /= np.linalg.norm(e)
            u = np.cross(e, [1.0, 0, 0] if abs(e[0]) < 0.9 else [0, 1.0, 0])
            u /= np.linalg.norm(u)
            w = np.cross(e, u)
            p = np.stack([(v - v.mean(axis=0)) @ u, (v - v.mean(axis=0)) @ w], axis=1)
            p = p[np.argsort(np.arctan2(p[:, 1], p[:, 0]))]
            area = 0.5 * abs(np.sum(p[:, 0] * np.roll(p[:, 1], -1) - np.roll(p[:, 0], -1) * p[:, 1]))
        if area > 1e-12:
            out[min(i, j), max(i, j)] = area
    return out


@pytest.mark.parametrize("dim", [2, 3])
@pytest.mark.parametrize("layout", ["random", "lattice", "lattice, then random"])
def test_cell_faces_are_scipys_voronoi_faces(dim, layout):
    """The faces of the clipped cells equal scipy's Voronoi diagram's, on random points and on a lattice
    (cospherical points: no faces of zero area), on one thread and on two; the unbounded faces of the hull's points
    are left out."""
    from sphbc.voronoi import cell_faces
    rng = np.random.default_rng(4)
    lattice = np.stack(np.meshgrid(*[np.arange(9) * 0.1] * dim, indexing="ij"), -1).reshape(-1, dim) - 0.4
    random = rng.random((800, dim)) - 0.5
    points = {"random": random, "lattice": lattice, "lattice, then random": np.vstack([lattice, random])}[layout]
    n = len(points) * 2 // 3
    reference = scipy_faces(points, n)
    for threads in (1, 2):
        pairs, area = cell_faces(points, n, threads=threads)
        found = {p: a for p, a in zip(map(tuple, pairs.tolist()), area.tolist()) if a > 1e-12}
        assert found.keys() == reference.keys()
        assert_allclose([found[p] for p in reference], list(reference.values()), rtol=1e-10, atol=1e-13)


def mirrored(x, depth=0.3):
    """x (points in the unit box), then their mirror images across its walls within ``depth``."""
    out = [x]
    for axis in range(x.shape[1]):
        for wall, sign in ((0.0, 1), (1.0, -1)):
            near = x[sign * (x[:, axis] - wall) < depth].copy()
            near[:, axis] = 2 * wall - near[:, axis]
            out.append(near)
    return np.vstack(out)


def far_layout(dim, layout):
    """(points, n) whose cells reach beyond their nearest points."""
    if layout == "uniform random in mirrors":               # some cells far larger than others
        n = {2: 2000, 3: 800}[dim]
        return mirrored(np.random.default_rng({2: 6, 3: 0}[dim]).random((n, dim))), n
    grid = np.stack(np.meshgrid(np.arange(-1, 41) * 1.0, *[np.arange(-1, 6) * 0.1] * (dim - 1),   # columns far apart
                                indexing="ij"), -1).reshape(-1, dim)
    inner = (grid[:, 0] >= 0) & (grid[:, 0] <= 39) & (grid[:, 1:] >= 0).all(axis=1) & \
        (grid[:, 1:] <= 0.4 + 1e-9).all(axis=1)
    return np.vstack([grid[inner], grid[~inner]]), int(inner.sum())


@pytest.mark.parametrize("dim", [2, 3])
@pytest.mark.parametrize("layout", ["uniform random in mirrors", "columns far apart"])
def test_cells_beyond_their_nearest_points_are_scipys(dim, layout, monkeypatch):
    """Cells that their first candidates do not close (clipped again with more, here from 4 candidates on) equal
    scipy's: uniform random points in their mirror images, and lattice columns 10 spacings apart."""
    from sphbc import voronoi
    monkeypatch.setattr(voronoi, "NEIGHBOURS", {2: 4, 3: 4})
    points, n = far_layout(dim, layout)
    reference = scipy_faces(points, n)
    pairs, area = voronoi.cell_faces(points, n)
    found = {p: a for p, a in zip(map(tuple, pairs.tolist()), area.tolist()) if a > 1e-12}
    assert found.keys() == reference.keys()
    assert_allclose([found[p] for p in reference], list(reference.values()), rtol=1e-10, atol=1e-13)


@pytest.mark.parametrize("dim", [2, 3])
def test_cell_faces_do_not_depend_on_the_points_order(dim):
    """The faces of a disordered lattice inside a layer of its images, with the particles and the images each
    shuffled, are the same faces."""
    from sphbc.voronoi import cell_faces
    rng = np.random.default_rng(5)
    lattice = np.stack(np.meshgrid(*[np.arange(11) * 0.1] * dim, indexing="ij"), -1).reshape(-1, dim) - 0.5
    inner = np.abs(lattice).max(axis=1) < 0.45
    points = np.vstack([lattice[inner] + 0.02 * (rng.random((inner.sum(), dim)) - 0.5), lattice[~inner]])
    n = int(inner.sum())
    order = np.concatenate([rng.permutation(n), n + rng.permutation(len(points) - n)])
    pairs, area = cell_faces(points, n)
    shuffled, shuffled_area = cell_faces(points[order], n)
    mine = dict(zip(map(tuple, pairs.tolist()), area.tolist()))
    theirs = dict(zip(map(tuple, np.sort(order[shuffled], axis=1).tolist()), shuffled_area.tolist()))
    assert mine.keys() == theirs.keys()
    assert_allclose([theirs[p] for p in mine], list(mine.values()), rtol=1e-12, atol=1e-15)


def canonical(cells):
    """The faces of ``cells`` as {(i, j): area}, i < j."""
    return dict(zip(map(tuple, np.sort(cells.pairs, axis=1).tolist()), cells.area.tolist()))


def scipys_cell_faces(points, n, threads=None):
    """:func:`sphbc.voronoi.cell_faces` from scipy's Voronoi diagram (:func:`scipy_faces`)."""
    faces = scipy_faces(points, n)
    return np.array(list(faces), dtype=int).reshape(-1, 2), np.array(list(faces.values()))


@pytest.mark.parametrize("make", [lambda: (G.csg.Box([0, 0], [1, 1]) - G.csg.Disc([0.5, 0.5], 0.2)).particles(0.04),
                                  lambda: G.box([0, 0, 0], [1, 1, 0.5], 0.1).perturbed(eps=0.2, seed=3),
                                  lambda: (G.csg.Box([0, 0], [1, 0.5]).of("a")
                                           | G.csg.Box([0.45, 0], [0.55, 0.5]).of("b")).particles({"a": 0.04,
                                                                                                "b": 0.01}),
                                  lambda: (G.csg.Box([0, 0, 0], [1, 1, 1]) - G.csg.Sphere([0.5] * 3, 0.3)).particles(0.1),
                                  lambda: BLOCK.particles(0.1),
                                  lambda: (G.csg.Box([0, 0], [0.5, 1]).of("a") | G.csg.Box([0, 0.45], [0.5, 0.55])
                                           .of("b")).particles({"a": 0.08, "b": 0.005}, grading=3.0)],
                         ids=["lattice with a hole", "disordered 3D box", "graded, two materials",
                              "3D with a ball's hole", "L-block", "a thin strip, grading 3"])
def test_control_volumes_are_those_of_scipys_diagram(make, monkeypatch):
    """The control volumes (faces, areas, volumes, wall faces) made with the clipped cells equal those made with
    scipy's Voronoi diagram to 1e-10."""
    from sphbc import voronoi
    clipped = control_volumes(make())
    monkeypatch.setattr(voronoi, "cell_faces", scipys_cell_faces)
    reference = control_volumes(make())
    faces, expected = canonical(clipped), canonical(reference)
    assert faces.keys() == expected.keys()
    assert_allclose([faces[p] for p in expected], list(expected.values()), rtol=1e-10, atol=1e-14)
    assert_allclose(clipped.volume, reference.volume, rtol=1e-10)
    assert_allclose(clipped.face_area, reference.face_area, rtol=1e-10, atol=1e-14)


def test_cell_faces_refuse_repeated_points_and_keep_the_safe_faces_of_cells_on_the_hull(monkeypatch):
    """Two points at one place are refused with the place; a cell that LAST candidates do not make safe (here the
    hull cells of 400 random points, with LAST = 48) keeps only faces of scipy's diagram, and the inner cells all
    theirs."""
    from sphbc import voronoi
    points = np.random.default_rng(7).random((400, 2))
    with pytest.raises(ValueError, match=r"the point at \[.*\]: another point lies at the same place"):
        voronoi.cell_faces(np.vstack([points, points[5]]), 401)
    monkeypatch.setattr(voronoi, "LAST", 48)
    pairs, area = voronoi.cell_faces(points, len(points))
    found = {p: a for p, a in zip(map(tuple, pairs.tolist()), area.tolist()) if a > 1e-12}
    reference = scipy_faces(points, len(points))
    assert found.keys() <= reference.keys()
    assert_allclose([found[p] for p in found], [reference[p] for p in found], rtol=1e-10)
    hull = np.unique(ConvexHull(points).simplices)
    inner = {p for p in reference if not (set(p) & set(hull.tolist()))
             and np.linalg.norm(points[p[0]] - 0.5) < 0.3}
    assert inner <= found.keys()


def test_within_finds_what_a_kd_tree_finds():
    """The images' neighbours from the cell-list search by octaves of radii: those of scipy's k-d tree, the
    radius inclusive (points of a lattice at exactly the radius)."""
    from sphbc.voronoi import _within
    rng = np.random.default_rng(8)
    lattice = np.stack(np.meshgrid(np.arange(30.0), np.arange(30.0), indexing="ij"), -1).reshape(-1, 2)
    centres = lattice[rng.choice(len(lattice), 50, replace=False)]
    radius = rng.choice([1.0, 2.0, 3.0, 7.5], 50)
    row, index = _within(centres, radius, lattice)
    expected = cKDTree(lattice).query_ball_point(centres, radius)
    assert sorted(zip(row.tolist(), index.tolist())) == sorted((r, j) for r, f in enumerate(expected) for j in f)


def test_cells_that_do_not_close_are_refused():
    """A box whose xmax particles are not boundary particles (no faces bound the body there): an error names the
    particle."""
    box = G.box([0, 0], [1, 1], 0.1)
    keep = box.face_tag != "xmax"
    rows = np.flatnonzero(keep)
    owners = set(box.face_particle[rows].tolist())
    boundary = np.array([i in owners for i in range(box.n)])
    ps = sphbc.ParticleSet(box.x, box.volume, boundary, dx=box.dx,
                           faces=(box.face_particle[rows], box.face_tag[rows], box.face_normal[rows]))
    with pytest.raises(ValueError, match=r"the control volume of the particle at \[1.0, .*\] does not close"):
        control_volumes(ps)


def t_junction(dx, seed=2):
    """Three materials meeting at (0.5, 0.5): a (k = 1) below, b and c (k = 10) above, left and right."""
    a = G.box([0, 0], [1, .5], dx, material="a")
    b, c = G.box([0, .5], [.5, 1], dx, material="b"), G.box([.5, .5], [1, 1], dx, material="c")
    return G.bodies(a, b, c).perturbed(0.2, seed=seed)


def test_three_materials_meeting_at_a_point_are_exact_for_a_piecewise_linear_field():
    """T = 10 (y - 1/2) + 0.3 x below, (y - 1/2) + 0.3 x above: continuous, and its normal flux too across every
    interface (k 1 | 10 | 10), the triple point one particle of each material."""
    ps = t_junction(1 / 16)
    k = np.where(ps.material == "a", 1.0, 10.0)
    field = lambda x: np.where(x[:, 1] < 0.5, 10.0, 1.0) * (x[:, 1] - 0.5) + 0.3 * x[:, 0] + 2.0
    boundary = {"ymin": sphbc.Dirichlet(lambda x: field(x)), "ymax": sphbc.Dirichlet(lambda x: field(x)),
                "xmin": sphbc.Neumann(q=0.3 * k), "xmax": sphbc.Neumann(q=-0.3 * k)}
    res = steady(ps, boundary, conductivity={"a": 1.0, "b": 10.0, "c": 10.0})
    assert_allclose(res.T[0], field(ps.x), atol=1e-9)
    rates = res.heat_rates()
    assert_allclose([rates["ymin"][0], rates["ymax"][0], rates["xmin"][0]], [10.0, -10.0, 0.15 + 1.5], rtol=1e-10)
    assert rates["a|b"][0] + rates["a|c"][0] == pytest.approx(-10.0, rel=1e-10)   # all of it crosses y = 1/2


@pytest.mark.parametrize("dim,dx", [(2, 0.05), pytest.param(3, 0.1, marks=pytest.mark.slow)])
def test_overlapping_csg_parts_of_three_materials_build_and_are_exact_for_a_piecewise_linear_field(dim, dx):
    """(box a | box b | box c), later parts winning: three materials meet at x = 1/2, y = 1/2 and 0 (points in 2D,
    lines in 3D); T = 10 (x - 1/2) in a (k = 1), x - 1/2 in b and c (k = 10): the heat through every face exact
    (per unit depth in 2D, through a unit depth in z in 3D)."""
    depth = ([0.0], [1.0]) if dim == 3 else ([], [])
    shape = (G.csg.Box([0, 0] + depth[0], [1, 1] + depth[1]).of("a")
             | G.csg.Box([0.5, 0.5] + depth[0], [1.5, 1.5] + depth[1]).of("b")
             | G.csg.Box([0.5, -0.5] + depth[0], [1.5, 0.5] + depth[1]).of("c"))
    ps = shape.particles(dx).perturbed(0.2, seed=1)
    assert ps.interfaces == (("a", "b"), ("a", "c"), ("b", "c"))
    field = lambda x: np.where(x[:, 0] < 0.5, 10.0, 1.0) * (x[:, 0] - 0.5)
    boundary = {tag: sphbc.Neumann(q=0.0) for tag in ps.tag_names}
    boundary.update(xmin=sphbc.Dirichlet(lambda x: field(x)), xmax=sphbc.Dirichlet(lambda x: field(x)))
    res = steady(ps, boundary, conductivity={"a": 1.0, "b": 10.0, "c": 10.0})
    assert_allclose(res.T[0], field(ps.x), atol=1e-9)
    rates = {name: float(r[0]) for name, r in res.heat_rates().items()}
    expected = {**dict.fromkeys(ps.tag_names, 0.0), "xmin": 10.0 + 5.0 + 5.0, "xmax": -20.0, "a|b": -5.0,
                "a|c": -5.0, "b|c": 0.0}
    assert rates == pytest.approx(expected, abs=1e-9)


@pytest.mark.parametrize("centre, dx", [([0.02, 0.02], 1e-3), ([0.02, 0.02], 5e-4), ([0.021, 0.02], 1e-3),
                                        ([0.0205, 0.0193], 5e-4), ([0.0205, 0.0193], "graded")])
def test_a_disc_across_the_interface_of_two_parts_builds_joined(centre, dx):
    """A disc (.of("steel")) across the interface of two boxes, centred on it or not, at one dx or graded: each part's
    boundary is cut at every part's corners, placed where the curves cross (the circle and the interface), so the
    parts' particles meet on all three interfaces (before, 1 mm left the centred disc a wall of its own, 0.5 mm
    was refused); heat in = heat out to round-off with k 1 | 2 | 50; with one k a linear field is met within 3e-3
    of its range (curved interfaces are not exact for linear fields)."""
    shape = (G.csg.Box([0, 0], [0.04, 0.04]).of("alu") | G.csg.Box([0.02, 0], [0.04, 0.04]).of("pvc")
             | G.csg.Disc(centre, 0.008).of("steel"))
    ps = shape.particles({"alu": 1e-3, "pvc": 2e-3, "steel": 5e-4} if dx == "graded" else dx)
    assert ps.interfaces == (("alu", "pvc"), ("alu", "steel"), ("pvc", "steel"))
    assert set(ps.tag_names) == {"xmin", "xmax", "ymin", "ymax"}
    pairs = ps.interface_pairs
    assert_allclose(ps.x[pairs[:, 0]], ps.x[pairs[:, 1]], atol=1e-15)
    on_circle = np.isin(ps.material[pairs], ["steel"]).any(axis=1)
    assert_allclose(np.linalg.norm(ps.x[pairs[on_circle, 0]] - centre, axis=1), 0.008, rtol=1e-9)
    field = lambda x: 1.0 + 30 * x[:, 0] - 10 * x[:, 1]
    boundary = {tag: sphbc.Dirichlet(lambda x: field(x)) for tag in ps.tag_names}
    res = steady(ps, boundary, conductivity={"alu": 1.0, "pvc": 2.0, "steel": 50.0})
    balance = res.stats["heat_balance"]
    assert abs(balance["imbalance"]) <= 1e-10 * sum(abs(v) for v in balance["out"].values())
    res = steady(ps, boundary, conductivity={"alu": 1.0, "pvc": 1.0, "steel": 1.0})
    assert np.abs(res.T[0] - field(ps.x)).max() < 3e-3 * np.ptp(field(ps.x))


def test_a_contact_resistance_gives_the_series_resistance():
    """Two layers k = 1 and 4 with R = 0.25 between them: q = dT / (1/2 / 1 + R + 1/2 / 4), exact."""
    dx = 1 / 10
    ps = G.bodies(G.box([0, 0], [0.5, 1], dx, material="a"), G.box([0.5, 0], [1, 1], dx, material="b"))
    ps = ps.perturbed(0.25, seed=4)
    boundary = {"xmin": sphbc.Dirichlet(1.0), "xmax": sphbc.Dirichlet(0.0), "ymin": sphbc.Neumann(q=0.0),
                "ymax": sphbc.Neumann(q=0.0)}
    res = steady(ps, boundary, conductivity={"a": 1.0, "b": 4.0},
                 interfaces={("a", "b"): sphbc.ContactResistance(0.25)})
    q = 1.0 / (0.5 + 0.25 + 0.125)
    rates = res.heat_rates()
    assert_allclose([rates["xmax"][0], -rates["xmin"][0], rates["a|b"][0]], [q, q, q], rtol=1e-10)


def test_the_operator_is_an_m_matrix_with_real_non_positive_eigenvalues():
    """S = M K symmetric, its off-diagonal entries >= 0: K's eigenvalues are real and <= 0 (checked densely)."""
    ps = t_junction(1 / 8)
    pb = sphbc.HeatProblem(ps, conductivity={"a": 1.0, "b": 10.0, "c": 0.1},
                           boundary={"ymin": sphbc.Dirichlet(0.0), "ymax": sphbc.Robin(h=3.0, T_inf=1.0),
                                     "xmin": sphbc.Neumann(q=0.0), "xmax": sphbc.Neumann(q=0.0)},
                           discretisation=VORONOI)
    system = sphbc.assemble(pb)
    M, S = system.symmetric_form(0.0)
    assert abs(S - S.T).max() <= 1e-14 * abs(S).max()
    off = S - sparse.diags_array(S.diagonal())
    assert off.min() >= 0
    eigenvalues = np.linalg.eigvals(system.matrix(0.0).toarray())
    assert np.abs(eigenvalues.imag).max() < 1e-9 * np.abs(eigenvalues).max() and eigenvalues.real.max() < 0


@pytest.mark.parametrize("integrator", ["backward_euler", "bdf2", "crank_nicolson"])
def test_a_transient_run_keeps_its_heat_in_each_schemes_own_quadrature(integrator):
    """Insulated walls, a source and a cold Robin wall: each step changes the stored heat E by exactly what the
    source released less what left (R), to round-off, in the scheme's own rule: backward Euler
    E1 - E0 = dt (Q - R1); Crank-Nicolson E1 - E0 = dt (2 Q - R0 - R1) / 2 (after its two Rannacher steps); bdf2
    (3 E2 - 4 E1 + E0) / 2 = dt (Q - R2) (after its backward-Euler start)."""
    ps = G.box([0, 0], [1, 1], 1 / 12).perturbed(0.2, seed=5)
    boundary = {"xmin": sphbc.Neumann(q=0.0), "xmax": sphbc.Robin(h=5.0, T_inf=0.0), "ymin": sphbc.Neumann(q=0.0),
                "ymax": sphbc.Neumann(q=0.0)}
    pb = sphbc.HeatProblem(ps, boundary=boundary, source=lambda x: 1.0 + x[:, 0], discretisation=VORONOI)
    dt = 0.01
    res = sphbc.solve(pb, 0.2, integrator=integrator, dt=dt, output_times=np.arange(21) * dt)
    E, R = res.energy(), res.heat_rates()["xmax"]
    Q = float(control_volumes(ps).volume @ (1.0 + ps.x[:, 0]))
    if integrator == "backward_euler":
        change, heat = np.diff(E), dt * (Q - R[1:])
    elif integrator == "crank_nicolson":
        change, heat = np.diff(E)[2:], dt * (2 * Q - R[2:-1] - R[3:]) / 2
    else:
        change, heat = (3 * E[2:] - 4 * E[1:-1] + E[:-2]) / 2, dt * (Q - R[2:])
    assert_allclose(change, heat, rtol=1e-9, atol=1e-12 * Q * dt)


def test_results_do_not_depend_on_the_unit_of_length_the_offset_of_t_or_the_order_of_particles():
    ps = t_junction(1 / 10)
    k = {"a": 1.0, "b": 10.0, "c": 0.1}

    def temperatures(particles, scale, offset):
        boundary = {"ymin": sphbc.Dirichlet(offset), "ymax": sphbc.Robin(h=3.0 / scale, T_inf=1.0 + offset),
                    "xmin": sphbc.Neumann(q=0.0), "xmax": sphbc.Neumann(q=0.0)}
        return steady(particles, boundary, conductivity=k,
                      source=lambda x: 5.0 / scale ** 2).T[0] - offset

    base = temperatures(ps, 1.0, 0.0)
    millimetres = sphbc.ParticleSet(ps.x * 1e3, ps.volume * 1e6, ps.is_boundary, dx=ps.dx * 1e3,
                                    faces=(ps.face_particle, ps.face_tag, ps.face_normal, ps.face_area * 1e3),
                                    material=ps.material, interface_pairs=ps.interface_pairs)
    assert_allclose(temperatures(millimetres, 1e3, 0.0), base, rtol=1e-9, atol=1e-12)
    assert_allclose(temperatures(ps, 1.0, 293.15), base, atol=1e-9)
    order = np.random.default_rng(0).permutation(ps.n)
    back = np.argsort(order)
    shuffled = sphbc.ParticleSet(ps.x[order], ps.volume[order], ps.is_boundary[order], dx=ps.dx,
                                 faces=(back[ps.face_particle], ps.face_tag, ps.face_normal, ps.face_area),
                                 material=ps.material[order], interface_pairs=back[ps.interface_pairs])
    assert_allclose(temperatures(shuffled, 1.0, 0.0)[back], base, atol=1e-11)


@pytest.mark.parametrize("offset", [0.0, 273.15, 1000.0])
def test_the_steady_balance_does_not_depend_on_the_offset_of_t(offset):
    """ISO 10211 case 2 (aluminium 230 beside insulation 0.029, graded) in C, in K and 1000 K up: heat in = heat out
    to 1e-13 (the refinement's residual is summed from temperature differences; from A T it lost 1e-9 in K)."""
    ps, boundary, k = standards.aluminium_profile(standards.GRADED)
    boundary = {tag: sphbc.Robin(h=c.h, T_inf=c.T_inf + offset) if isinstance(c, sphbc.Robin) else c
                for tag, c in boundary.items()}
    res = steady(ps, boundary, conductivity=k)
    heat_in, heat_out = -res.heat_rate("inside")[0], res.heat_rate("outside")[0]
    assert abs(heat_in - heat_out) <= 1e-13 * heat_in


def test_a_conductivity_of_t_converges_and_balances():
    """k = 1 + T / 2, T = 1 + x^2 + y / 2 and its source, Dirichlet walls: Newton's method on the fluxes with k at
    each side's temperature; observed order above 1.5, balance to round-off."""
    field = lambda x: 1 + x[:, 0] ** 2 + 0.5 * x[:, 1]
    released = lambda x: -((1 + 0.5 * field(x)) * 2 + 0.5 * (4 * x[:, 0] ** 2 + 0.25))    # -div(k grad T)
    errors = []
    for n in (10, 20, 40):
        ps = G.box([0, 0], [1, 1], 1 / n).perturbed(0.2, seed=1)
        res = steady(ps, {tag: sphbc.Dirichlet(lambda x: field(x)) for tag in ps.tag_names},
                     conductivity=lambda T: 1 + 0.5 * T, source=lambda x: released(x))
        errors.append(np.abs(res.T[0] - field(ps.x)).max())
        assert abs(res.stats["heat_balance"]["imbalance_percent"]) < 1e-9
    assert math.log(errors[0] / errors[-1]) / math.log(4) > 1.5, errors


def radiating_plate(n):
    """T = 300 + 50 sin(pi x) cos(pi y / 2) K, k = 2, its source; radiation (emissivity 0.8) on ymax with T_env
    from the field, Dirichlet elsewhere."""
    field = lambda x: 300 + 50 * np.sin(np.pi * x[:, 0]) * np.cos(0.5 * np.pi * x[:, 1])
    dTdy = lambda x: -25 * np.pi * np.sin(np.pi * x[:, 0]) * np.sin(0.5 * np.pi * x[:, 1])
    ps = G.box([0, 0], [1, 1], 1 / n).perturbed(0.2, seed=1)
    boundary = {tag: sphbc.Dirichlet(lambda x: field(x)) for tag in ps.tag_names}
    sigma = sphbc.conditions.STEFAN_BOLTZMANN
    boundary["ymax"] = sphbc.Radiation(emissivity=0.8, T_env=lambda x: (field(x) ** 4 + 2.0 * dTdy(x) / (0.8 * sigma))
                                       ** 0.25)
    return ps, field, boundary, lambda x: 2.0 * 1.25 * np.pi ** 2 * (field(x) - 300)


def test_radiation_converges_at_second_order():
    errors = []
    for n in (10, 20, 40):
        ps, field, boundary, released = radiating_plate(n)
        res = steady(ps, boundary, conductivity=2.0, source=lambda x: released(x), initial=300.0)
        errors.append(np.abs(res.T[0] - field(ps.x)).max())
        assert abs(res.stats["heat_balance"]["imbalance_percent"]) < 1e-7
    assert math.log(errors[0] / errors[-1]) / math.log(4) > 1.8, errors


def test_a_radiating_transient_keeps_its_heat_per_backward_euler_step():
    ps, _, boundary, _ = radiating_plate(10)
    boundary = {tag: sphbc.Neumann(q=0.0) for tag in ps.tag_names}
    boundary["ymax"] = sphbc.Radiation(emissivity=0.8, T_env=250.0)
    pb = sphbc.HeatProblem(ps, conductivity=2.0, density=10.0, heat_capacity=10.0, initial=400.0,
                           boundary=boundary, discretisation=VORONOI)
    dt = 1.0
    res = sphbc.solve(pb, 10.0, integrator="backward_euler", dt=dt, output_times=np.arange(11) * dt)
    energy, out = res.energy(), res.heat_rates()["ymax"]
    assert_allclose(np.diff(energy), -dt * out[1:], rtol=1e-8)
    assert (np.diff(energy) < 0).all()


def test_two_pieces_of_one_material_in_1d_are_not_joined_across_another():
    ps = G.bodies(G.line(0, .3, .1, material="a"), G.line(.3, .6, .1, material="b"), G.line(.6, 1, .1, material="a"))
    res = steady(ps, {"xmin": sphbc.Dirichlet(1.0), "xmax": sphbc.Dirichlet(0.0)}, conductivity={"a": 1.0, "b": 1e-3})
    assert res.heat_rate("xmax")[0] == pytest.approx(1 / (0.7 + 0.3 / 1e-3), rel=1e-12)


def test_dirichlet_values_that_change_in_time_keep_the_balance():
    """T = t + x with a unit source, Dirichlet ends moving with it: each end carries exactly its flux, and the
    stored heat (Dirichlet cells included) grows by the source less what left."""
    ps = G.box([0, 0], [1, 1], 0.1).perturbed(0.2, seed=1)
    moving = sphbc.Dirichlet(lambda x, t: t + x[:, 0])
    boundary = {"xmin": moving, "xmax": moving, "ymin": sphbc.Neumann(q=0.0), "ymax": sphbc.Neumann(q=0.0)}
    res = sphbc.solve(sphbc.HeatProblem(ps, boundary=boundary, source=1.0, initial=lambda x: x[:, 0],
                                        discretisation=VORONOI), 0.5, integrator="bdf2", dt=0.01,
                      output_times=[0.25, 0.5])
    rates = res.heat_rates()
    assert_allclose([rates["xmin"][-1], rates["xmax"][-1]], [1.0, -1.0], atol=1e-8)
    assert (res.energy()[1] - res.energy()[0]) / 0.25 == pytest.approx(1.0 - sum(r[-1] for r in rates.values()),
                                                                      rel=1e-9)


def test_corners_between_two_dirichlet_tags_share_their_heat_by_flux():
    ps = G.box([0, 0], [1, 1], 1 / 10).perturbed(0.2, seed=1)
    res = steady(ps, {tag: sphbc.Dirichlet(lambda x: x[:, 0] + 0.3 * x[:, 1]) for tag in ps.tag_names})
    rates = res.heat_rates()
    assert_allclose([rates["xmin"][0], rates["xmax"][0], rates["ymin"][0], rates["ymax"][0]], [1, -1, 0.3, -0.3],
                    atol=1e-9)


def test_dirichlet_walls_only_with_contacts_and_a_body_far_from_the_origin():
    """A plate with a hole, Dirichlet everywhere (its cells reach the hole between boundary particles); the same
    box 1e5 away from the origin gives the same temperatures."""
    ps = (G.csg.Box([0, 0], [1, 1]) - G.csg.Disc([.5, .5], .25)).particles(1 / 20).perturbed(0.2, seed=1)
    assert len(control_volumes(ps).contacts)
    res = steady(ps, {tag: sphbc.Dirichlet(0.0) for tag in ps.tag_names}, source=1.0)
    assert abs(res.stats["heat_balance"]["imbalance_percent"]) < 1e-9 and res.T.max() > 0
    near, far = (G.box([o, o], [o + 1, o + 1], 0.1).perturbed(0.2, seed=1) for o in (0.0, 1e5))
    robin = sphbc.Robin(h=2.0, T_inf=0.0)
    T_near, T_far = (steady(p, dict.fromkeys(p.tag_names, robin), source=1.0).T[0] for p in (near, far))
    assert_allclose(T_far, T_near, atol=1e-10)


def test_a_case_file_takes_the_conservative_operator(tmp_path, capsys):
    """examples/composite_wall.toml with [numerics] laplacian = "voronoi" instead of its closure: the run's printed
    balance closes to round-off."""
    from pathlib import Path
    from sphbc.cli.commands import main
    text = (Path(__file__).resolve().parents[1] / "examples" / "composite_wall.toml").read_text()
    case = tmp_path / "wall.toml"
    case.write_text(text.replace('closure = "lsq2"', 'laplacian = "voronoi"'))
    assert main(["run", str(case), "-o", str(tmp_path / "out")]) == 0
    out = capsys.readouterr().out
    assert "(voronoi)" in out
    percent = float(out.split("imbalance")[1].split("(")[1].split("%")[0])
    assert percent < 1e-3          # the trapezoidal rule over bdf2 steps: O(dt^2) of the rates, not round-off


def test_the_voronoi_discretisation_refuses_what_it_cannot_do():
    ps = G.box([0, 0], [1, 1], 0.1)
    boundary = dict.fromkeys(ps.tag_names, sphbc.Dirichlet(0.0))
    with pytest.raises(ValueError, match="takes no closure; drop closure='lsq2'"):
        sphbc.Discretisation(laplacian="voronoi", closure="lsq2")
    with pytest.raises(ValueError, match="takes a scalar conductivity and a density and heat capacity that do not "
                                         "depend on T so far; this problem has rho c of T"):
        sphbc.HeatProblem(ps, heat_capacity=lambda T: 1 + 0.01 * T, boundary=boundary, laplacian="voronoi")
    with pytest.raises(ValueError, match="made of the particles' cells"):
        sphbc.operators.laplacian(ps, np.zeros(ps.n), kind="voronoi")

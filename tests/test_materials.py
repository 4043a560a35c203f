"""Bodies of several materials: interfaces with perfect contact or contact resistance, against closed forms."""
import numpy as np
import pytest
from scipy import sparse
from scipy.integrate import solve_ivp

import sphbc


def layers(dim, split=0.4, dx=0.05, width=0.5):
    lower, upper = [0.0] + [0.0] * (dim - 1), [1.0] + [width] * (dim - 1)
    a = sphbc.geometry.box(lower, [split] + upper[1:], dx, material="a")
    b = sphbc.geometry.box([split] + lower[1:], upper, dx, material="b")
    return sphbc.geometry.bodies(a, b)


def two_layer_exact(x, material, ka, kb, R, split=0.4):
    """T(0) = 0, T(1) = 1, k = ka | kb, a contact resistance R at the split: piecewise linear."""
    q = 1.0 / (split / ka + R + (1 - split) / kb)
    return np.where(material == "a", q * x / ka, q * split / ka + q * R + q * (x - split) / kb), q


@pytest.mark.parametrize("ratio", [10.0, 1000.0])
@pytest.mark.parametrize("R", [0.0, 0.05])
@pytest.mark.parametrize("closure", ["esmaili", "lsq2"])
def test_two_layer_slab_is_exact(ratio, R, closure):
    ps = layers(1)
    assert ps.interfaces == (("a", "b"),) and ps.tag_names == ("xmax", "xmin") and len(ps.interface_pairs) == 1
    pb = sphbc.HeatProblem(ps, conductivity={"a": 1.0, "b": ratio}, closure=closure,
                           interfaces={("b", "a"): sphbc.ContactResistance(R)},
                           boundary={"xmin": sphbc.Dirichlet(0.0), "xmax": sphbc.Dirichlet(1.0)})
    steady = sphbc.solve_steady(pb)
    exact, q = two_layer_exact(ps.x[:, 0], ps.material, 1.0, ratio, R)
    assert np.abs(steady.T[-1] - exact).max() < 1e-12
    i, j = ps.interface_pairs[0]
    assert steady.T[-1][j] - steady.T[-1][i] == pytest.approx(q * R, abs=1e-12)        # the jump R q
    assert steady.heat_rate("a|b")[0] == pytest.approx(-q, rel=1e-10)


def test_two_layer_plate_with_disorder_is_exact_and_balances():
    """Insulated top and bottom meet the interface; 20 % disorder; lsq2 is exact for the piecewise linear field."""
    ps = layers(2).perturbed(0.2, seed=3)
    R = 0.05
    pb = sphbc.HeatProblem(ps, conductivity={"a": 1.0, "b": 10.0}, closure="lsq2",
                           interfaces={("a", "b"): sphbc.ContactResistance(R)},
                           boundary={"xmin": sphbc.Dirichlet(0.0), "xmax": sphbc.Dirichlet(1.0),
                                     "ymin": sphbc.Neumann(0.0), "ymax": sphbc.Neumann(0.0)})
    steady = sphbc.solve_steady(pb)
    exact, q = two_layer_exact(ps.x[:, 0], ps.material, 1.0, 10.0, R)
    assert np.abs(steady.T[-1] - exact).max() < 1e-12
    assert np.abs(steady.heat_flux()[0] - [-q, 0.0]).max() < 1e-10
    rates = {tag: steady.heat_rate(tag)[0] for tag in ps.tag_names + ("a|b",)}
    assert rates["xmin"] == pytest.approx(0.5 * q, rel=1e-10) and rates["xmax"] == pytest.approx(-0.5 * q, rel=1e-10)
    assert rates["a|b"] == pytest.approx(-0.5 * q, rel=1e-10)


def test_disc_inside_an_annulus_is_exact_for_its_piecewise_quadratic():
    """k = 10 in the core, 1 in the shell, a uniform source, Robin outside: T is quadratic in each."""
    R1, R2, dx, Q, h = 0.5, 1.0, 0.05, 4.0, 2.0
    ps = sphbc.geometry.bodies(sphbc.geometry.disc([0, 0], R1, dx, material="core"),
                               sphbc.geometry.annulus([0, 0], R1, R2, dx, material="shell"))
    k1, k2 = 10.0, 1.0
    pb = sphbc.HeatProblem(ps, conductivity={"core": k1, "shell": k2}, source=Q, closure="lsq2",
                           boundary={"outer": sphbc.Robin(h, 0.0)})
    steady = sphbc.solve_steady(pb)
    r = np.linalg.norm(ps.x, axis=1)
    B = Q * R2 / (2 * h) + Q * R2**2 / (4 * k2)
    A = B - Q * R1**2 / (4 * k2) + Q * R1**2 / (4 * k1)
    exact = np.where(ps.material == "core", A - Q * r**2 / (4 * k1), B - Q * r**2 / (4 * k2))
    assert np.abs(steady.T[-1] - exact).max() < 1e-11
    assert steady.heat_rate("outer")[0] == pytest.approx(Q * np.pi * R2**2, rel=1e-12)
    assert steady.heat_rate("core|shell")[0] == pytest.approx(Q * np.pi * R1**2, rel=1e-3)


def test_heat_balance_across_an_interface():
    """A source in the core only: all of its heat crosses the interface and leaves through the rim."""
    R1, R2, dx = 0.5, 1.0, 0.025
    ps = sphbc.geometry.bodies(sphbc.geometry.disc([0, 0], R1, dx, material="core"),
                               sphbc.geometry.annulus([0, 0], R1, R2, dx, material="shell"))
    pb = sphbc.HeatProblem(ps, conductivity={"core": 5.0, "shell": 1.0}, source={"core": 4.0, "shell": 0.0},
                           closure="lsq2", boundary={"outer": sphbc.Robin(2.0, 0.0)})
    steady = sphbc.solve_steady(pb)
    released = 4.0 * np.pi * R1**2
    assert steady.heat_rate("core|shell")[0] == pytest.approx(released, rel=2e-3)
    assert steady.heat_rate("outer")[0] == pytest.approx(released, rel=2e-3)


def reference_layers(t_end, n=800, split=0.4, k=(1.0, 10.0), rho_c=(1.0, 2.0)):
    """Finite volumes (n cells, harmonic face conductivity at the split), T = 1 at x = 0, insulated at x = 1;
    the points and temperatures of the cell centres, the wall and the interface (so that interpolation
    keeps the kink of T there)."""
    dx = 1.0 / n
    xc = (np.arange(n) + 0.5) * dx
    kc = np.where(xc < split, k[0], k[1])
    cc = np.where(xc < split, rho_c[0], rho_c[1])
    kf = 2 * kc[1:] * kc[:-1] / (kc[1:] + kc[:-1])

    def rhs(t, T):
        # +x flux through the left face of each cell, and 0 through the insulated right end
        flux = np.concatenate([[-2 * kc[0] * (T[0] - 1.0) / dx], -kf * np.diff(T) / dx, [0.0]])
        return (flux[:-1] - flux[1:]) / dx / cc

    tridiagonal = sparse.diags_array([np.ones(n - 1), np.ones(n), np.ones(n - 1)], offsets=[-1, 0, 1])
    T = solve_ivp(rhs, (0, t_end), np.zeros(n), method="BDF", rtol=1e-10, atol=1e-12,
                  jac_sparsity=tridiagonal).y[:, -1]
    left = np.searchsorted(xc, split) - 1            # the interface value from the continuity of the flux
    interface = (k[0] * T[left] + k[1] * T[left + 1]) / (k[0] + k[1])
    return np.concatenate([[0.0], xc[:left + 1], [split], xc[left + 1:]]), \
        np.concatenate([[1.0], T[:left + 1], [interface], T[left + 1:]])


def test_transient_layered_slab_converges_at_second_order():
    """k = 1 | 10 and rho c = 1 | 2, heated from x = 0 at t = 0: at t = 0.1 against the fine reference."""
    xc, ref = reference_layers(0.1)
    errors = []
    for dx in (0.1, 0.05, 0.025):
        ps = layers(1, dx=dx)
        pb = sphbc.HeatProblem(ps, conductivity={"a": 1.0, "b": 10.0}, heat_capacity={"a": 1.0, "b": 2.0},
                               initial=0.0, closure="lsq2",
                               boundary={"xmin": sphbc.Dirichlet(1.0), "xmax": sphbc.Neumann(0.0)})
        T = sphbc.solve(pb, 0.1, "exponential").T[-1]
        errors.append(np.abs(T - np.interp(ps.x[:, 0], xc, ref)).max())
    order = np.log2(errors[1] / errors[2])
    assert order >= 1.8 and errors[2] < 1e-4


def test_bad_bodies_and_interfaces_are_refused():
    a = sphbc.geometry.line(0, 0.5, 0.05, material="a")
    with pytest.raises(ValueError, match="bodies takes two or more"):
        sphbc.geometry.bodies(a)
    with pytest.raises(ValueError, match="share a spacing"):
        sphbc.geometry.bodies(a, sphbc.geometry.line(0.5, 1, 0.1, material="b"))
    with pytest.raises(ValueError, match="their particles do not coincide"):
        sphbc.geometry.bodies(sphbc.geometry.box([0, 0], [0.5, 1], 0.1, material="a"),
                              sphbc.geometry.box([0.5, 0.05], [1, 0.95], 0.1, material="b"))
    n, r = 48, 0.3                                 # a disc in a plate's hole, their vertices half a step apart
    angle = 2 * np.pi * np.arange(n) / n
    chord = 2 * r * np.sin(np.pi / n)
    ring = lambda shift: np.stack([0.5 + r * np.cos(angle + shift), 0.5 + r * np.sin(angle + shift)], 1)
    with pytest.raises(ValueError, match="their particles do not coincide"):
        sphbc.geometry.bodies(sphbc.geometry.polygon(ring(0.0), chord, material="a"),
                              sphbc.geometry.polygon([[0, 0], [1, 0], [1, 1], [0, 1]], chord, holes=[ring(np.pi / n)],
                                                     material="b"))
    ps = sphbc.geometry.bodies(a, sphbc.geometry.line(0.5, 1, 0.05, material="b"))
    bc = {"xmin": sphbc.Dirichlet(0.0), "xmax": sphbc.Dirichlet(1.0)}
    with pytest.raises(ValueError, match="no interface between 'a' and 'c'"):
        sphbc.HeatProblem(ps, boundary=bc, interfaces={("a", "c"): sphbc.ContactResistance(1.0)})
    with pytest.raises(ValueError, match="R must be >= 0"):
        sphbc.ContactResistance(-1.0)
    with pytest.raises(ValueError, match=r"missing \['b'\]"):
        sphbc.HeatProblem(ps, conductivity={"a": 1.0}, boundary=bc)
    with pytest.raises(ValueError, match="without '|'"):
        sphbc.geometry.line(0, 1, 0.1, material="a|b")
    with pytest.raises(ValueError, match="material name"):            # refused before any sampling
        sphbc.geometry.Disc([0, 0], 1.0).of("a|b")


def test_csg_parts_of_several_materials_meet_at_interfaces():
    """Shape.of(material): the 2D disc in an annulus and a 3D two-layer box, exact for their closed forms."""
    pytest.importorskip("shapely")
    from sphbc.geometry import csg
    R1, R2, Q, h, k1, k2 = 0.5, 1.0, 4.0, 2.0, 10.0, 1.0
    ps = (csg.Disc([0, 0], R2, tag="outer").of("shell") | csg.Disc([0, 0], R1).of("core")).particles(0.05)
    assert ps.interfaces == (("core", "shell"),) and ps.tag_names == ("outer",)
    pb = sphbc.HeatProblem(ps, conductivity={"core": k1, "shell": k2}, source=Q, closure="lsq2",
                           boundary={"outer": sphbc.Robin(h, 0.0)})
    r = np.linalg.norm(ps.x, axis=1)
    B = Q * R2 / (2 * h) + Q * R2**2 / (4 * k2)
    A = B - Q * R1**2 / (4 * k2) + Q * R1**2 / (4 * k1)
    exact = np.where(ps.material == "core", A - Q * r**2 / (4 * k1), B - Q * r**2 / (4 * k2))
    assert np.abs(sphbc.solve_steady(pb).T[-1] - exact).max() < 1e-11
    pytest.importorskip("trimesh")
    pytest.importorskip("manifold3d")
    ps = (csg.Box([0, 0, 0], [0.4, 0.3, 0.3]).of("a") | csg.Box([0.4, 0, 0], [1, 0.3, 0.3]).of("b")).particles(0.1)
    assert ps.interfaces == (("a", "b"),)
    bc = {t: sphbc.Neumann(0.0) for t in ps.tag_names}
    bc.update(xmin=sphbc.Dirichlet(0.0), xmax=sphbc.Dirichlet(1.0))
    steady = sphbc.solve_steady(sphbc.HeatProblem(ps, conductivity={"a": 1.0, "b": 10.0}, closure="lsq2", boundary=bc))
    assert np.abs(steady.T[-1] - two_layer_exact(ps.x[:, 0], ps.material, 1.0, 10.0, 0.0)[0]).max() < 1e-12


def test_curved_3d_interfaces_of_three_nested_balls_are_exact():
    """Balls of radius 0.4 | 0.7 | 1 (k = 10 | 1 | 4), uniform source Q, Robin h outside: T = c_m - Q r^2 / (6 k_m)
    with c_m from the continuity of T at each sphere (the flux Q r / 3 is continuous by itself)."""
    pytest.importorskip("manifold3d")
    from sphbc.geometry import csg
    radii, k, Q, h = (0.4, 0.7, 1.0), {"c": 10.0, "s": 1.0, "t": 4.0}, 6.0, 2.0
    ps = (csg.Sphere([0, 0, 0], 1.0, tag="outer").of("t") | csg.Sphere([0, 0, 0], 0.7).of("s")
          | csg.Sphere([0, 0, 0], 0.4).of("c")).particles(0.1)
    assert ps.interfaces == (("c", "s"), ("s", "t")) and ps.tag_names == ("outer",)
    c = {"t": Q * radii[2] / (3 * h) + Q * radii[2]**2 / (6 * k["t"])}
    c["s"] = c["t"] + Q * radii[1]**2 * (1 / k["s"] - 1 / k["t"]) / 6
    c["c"] = c["s"] + Q * radii[0]**2 * (1 / k["c"] - 1 / k["s"]) / 6
    r2 = np.sum(ps.x**2, axis=1)
    exact = np.array([c[m] - Q * r / (6 * k[m]) for m, r in zip(ps.material, r2)])
    pb = sphbc.HeatProblem(ps, conductivity=k, source=Q, closure="lsq2", boundary={"outer": sphbc.Robin(h, 0.0)})
    result = sphbc.solve_steady(pb)
    assert np.abs(result.T[-1] - exact).max() < 1e-10
    core = Q * 4 / 3 * np.pi * radii[0]**3          # the core's source crosses its sphere
    assert abs(result.heat_rate("c|s")[-1] - core) < 2e-3 * core


def test_curved_3d_interfaces_that_meet_the_outer_boundary():
    """A fibre (k 20) through a box (k 1), T = z: exact, and the heat through zmin is sum k_m A_m; a fibre ending
    inside (interface edges at its caps) and a ball poking out of the box (the interface ends on the ball's
    surface): exact for a linear field (equal k, Neumann data of T = x on the ball outside)."""
    pytest.importorskip("manifold3d")
    from sphbc.geometry import csg
    box = csg.Box([0, 0, 0], [1, 1, 1]).of("m")
    cases = [(box | csg.Cylinder([0.5, 0.5, 0], [0.5, 0.5, 1], 0.25).of("f"), {"m": 1.0, "f": 20.0}, 2),
             (box | csg.Cylinder([0.5, 0.5, 0.2], [0.5, 0.5, 0.8], 0.25).of("f"), 1.0, 2),
             (box | csg.Sphere([0.5, 0.5, 1.0], 0.3).of("s"), 1.0, 0)]
    for shape, k, axis in cases:
        ps = shape.particles(0.1)
        assert len(ps.interfaces) == 1
        bc = {t: sphbc.Neumann(0.0) for t in ps.tag_names}
        low, high = "xyz"[axis] + "min", "xyz"[axis] + "max"
        bc.update({low: sphbc.Dirichlet(0.0), high: sphbc.Dirichlet(1.0)})
        if "sphere" in bc:
            bc["sphere"] = sphbc.Neumann(lambda x, t: -(x[:, 0] - 0.5) / 0.3)
        result = sphbc.solve_steady(sphbc.HeatProblem(ps, conductivity=k, closure="lsq2", boundary=bc))
        assert np.abs(result.T[-1] - ps.x[:, axis]).max() < 1e-9
        if isinstance(k, dict):
            fibre = np.pi * 0.25**2
            assert abs(result.heat_rate("zmin")[-1] - (k["m"] * (1 - fibre) + k["f"] * fibre)) < 1e-3
    alone = box.particles(0.2)               # one marked part only: one body, no interface
    assert set(alone.material) == {"m"} and alone.interfaces == () and alone.n == 216
    bc["zmax"] = sphbc.Dirichlet(1.0)       # the ball's particles where it leaves the box have no zmax face
    with pytest.raises(ValueError, match="Dirichlet face of one side only"):
        sphbc.assemble(sphbc.HeatProblem(ps, boundary=bc))


def test_an_interface_with_a_conductivity_of_T_takes_it_at_the_current_temperature():
    """k = 1 + T in layer a, 10 in b, T(0) = 0, T(1) = 1: the Kirchhoff transform of each layer is linear
    and the flux is continuous; the interface temperature T_i solves (T_i + T_i^2 / 2) / 0.4 = 10 (1 - T_i) / 0.6."""
    from scipy.optimize import brentq
    T_i = brentq(lambda T: (T + T**2 / 2) / 0.4 - 10 * (1 - T) / 0.6, 0, 1)
    q = 10 * (1 - T_i) / 0.6
    errors = []
    for dx in (0.05, 0.025):
        ps = layers(1, dx=dx)
        pb = sphbc.HeatProblem(ps, conductivity={"a": lambda x, t, T: 1 + T, "b": 10.0}, initial=0.5, closure="lsq2",
                               boundary={"xmin": sphbc.Dirichlet(0.0), "xmax": sphbc.Dirichlet(1.0)})
        x = ps.x[:, 0]
        exact = np.where(ps.material == "a", np.sqrt(1 + 2 * q * x) - 1, T_i + q * (x - 0.4) / 10)
        errors.append(np.abs(sphbc.solve_steady(pb).T[-1] - exact).max())
    assert errors[1] < 1e-4 and np.log2(errors[0] / errors[1]) > 1.8


def test_case_file_csg_parts_take_a_material():
    """[geometry.parts.NAME] material = "..." marks the part as Shape.of does: the disc in an annulus again."""
    pytest.importorskip("shapely")
    from sphbc import case as casefile
    text = """
source = 4.0
[geometry]
type = "csg"
dx = 0.05
expression = "shell | core"
[geometry.parts]
shell = { type = "disc", center = [0.0, 0.0], radius = 1.0, tag = "outer", material = "shell" }
core = { type = "disc", center = [0.0, 0.0], radius = 0.5, material = "core" }
[material]
conductivity = { core = 10.0, shell = 1.0 }
[boundary.outer]
type = "robin"
h = 2.0
T_inf = 0.0
[numerics]
closure = "lsq2"
[time]
steady = true
"""
    case = casefile.Case(casefile.read(text=text))
    ps = case.particles
    assert ps.interfaces == (("core", "shell"),)
    r2 = np.sum(ps.x**2, axis=1)
    B = 4.0 / (2 * 2.0) + 4.0 / 4
    exact = np.where(ps.material == "core", B - 0.25 + 0.025 - 0.1 * r2, B - r2)
    assert np.abs(sphbc.solve_steady(case.problem).T[-1] - exact).max() < 1e-10
    bad = text.replace('material = "core"', 'material = "a|b"')
    with pytest.raises(casefile.CaseError, match="material must be a material name"):
        casefile.Case(casefile.read(text=bad))

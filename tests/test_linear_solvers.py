"""Linear solver plug-ins: every solver gives the direct answer, preconditioners are built once per matrix."""
import importlib.util

import numpy as np
import pytest
from numpy.testing import assert_allclose
from scipy import sparse
from scipy.sparse import linalg as sparse_linalg

import sphbc
from sphbc import linear_solvers

needs_petsc = pytest.mark.skipif(importlib.util.find_spec("petsc4py") is None,
                                 reason="needs the extra 'mpi' (petsc4py)")
SOLVERS = [("direct", {}), ("krylov", {"preconditioner": "ilu"}), ("krylov", {"preconditioner": "jacobi"}),
           ("amg", {"aggregation": "smoothed"}), ("amg", {"aggregation": "rootnode"}), ("amg", {"drop": 0.0}),
           ("amg", {"drop": 0.3}), ("auto", {}),
           pytest.param("petsc", {}, marks=needs_petsc),
           pytest.param("petsc", {"pc_type": "jacobi", "ksp_type": "bcgs"}, marks=needs_petsc)]


def robin_box(dim, n, linear_solver="direct", source=None):
    ps = sphbc.geometry.box([0.0] * dim, [1.0] * dim, 1.0 / n).perturbed(0.2, seed=1)
    return sphbc.HeatProblem(ps, initial=lambda x: 1.0 + x[:, 0], closure="lsq2", source=source,
                             boundary={t: sphbc.Robin(h=2.0, T_inf=0.1) for t in ps.tag_names},
                             linear_solver=linear_solver)


@pytest.mark.parametrize("dim,n", [(2, 30), (3, 10)])
@pytest.mark.parametrize("name,options", SOLVERS, ids=lambda v: str(v))
def test_every_solver_gives_the_direct_answer(dim, n, name, options):
    """Implicit steps of every scheme and the steady state within 1e-8 (relative) of the sparse LU."""
    solver = sphbc.get("linear_solver", name, dim=dim, **options)
    for integrator in ("backward_euler", "bdf2", "crank_nicolson"):
        direct = sphbc.solve(robin_box(dim, n), 0.05, integrator=integrator, dt=0.005).T
        ours = sphbc.solve(robin_box(dim, n, solver), 0.05, integrator=integrator, dt=0.005).T
        assert_allclose(ours, direct, rtol=1e-8, atol=0, err_msg=integrator)
    steady = sphbc.solve_steady(robin_box(dim, n, source=1.0)).T
    assert_allclose(sphbc.solve_steady(robin_box(dim, n, solver, source=1.0)).T, steady, rtol=1e-8, atol=0)


@needs_petsc
def test_petsc_takes_conjugate_gradients_on_a_symmetric_matrix():
    """A symmetric scipy matrix (an implicit step of a control-volume system) is flagged so and taken by CG, a
    non-symmetric one (the same step of K) by GMRES; ksp_type names one for both; every answer is the LU's."""
    box = sphbc.geometry.box([0.0, 0.0], [1.0, 1.0], 1 / 20).perturbed(0.2, seed=1)
    boundary = {t: sphbc.Robin(h=2.0, T_inf=0.1) for t in box.tag_names}
    cells = sphbc.assemble(sphbc.HeatProblem(box, boundary=boundary, laplacian="voronoi"))
    M, S = cells.symmetric_form(0.0)
    symmetric = (sparse.diags_array(M) - 0.01 * S).tocsr()
    asymmetric = sparse.identity(S.shape[0], format="csr") - 0.01 * cells.matrix(0.0)
    PETSc = linear_solvers.petsc()
    for A, method in ((symmetric, "cg"), (asymmetric, "gmres")):
        assert linear_solvers.symmetric(A) == (method == "cg")
        solver = linear_solvers.Petsc()
        b = np.cos(np.arange(A.shape[0]))
        assert_allclose(solver.prepare(A)(b), sparse_linalg.spsolve(A.tocsc(), b), rtol=1e-9)
        flagged = PETSc.Mat().createAIJ(size=A.shape, csr=(A.indptr, A.indices, A.data))
        flagged.setOption(PETSc.Mat.Option.SYMMETRIC, method == "cg")
        assert solver.method(flagged) == method
        assert linear_solvers.Petsc(ksp_type="bcgs").method(flagged) == "bcgs"


def test_lumped_against_a_loop():
    """Weak off-diagonal entries (below drop times the row's largest) move onto the diagonal: a row loop."""
    A = (sparse.random(40, 40, density=0.3, random_state=3) - sparse.identity(40)).tolil()
    A[5] = 0.0                                                        # an empty row
    A = A.tocsr()
    expected, before = A.toarray(), A.copy()
    for i, row in enumerate(expected):
        off = np.abs(row) * (np.arange(40) != i)
        weak = (off > 0) & (off < 0.4 * off.max(initial=0.0))
        row[i] += row[weak].sum()
        row[weak] = 0.0
    got = linear_solvers.lumped(A, 0.4)
    assert_allclose(got.toarray(), expected, rtol=0, atol=1e-15)
    assert_allclose(got.sum(axis=1), A.sum(axis=1), atol=1e-14)
    assert got.nnz < A.nnz
    assert (A != before).nnz == 0 and A.indices.size == A.nnz                # the input is left as it was


class Counting(linear_solvers.Krylov):
    """Counts the matrices it prepares."""

    name = "counting"
    prepared = 0

    def prepare(self, A):
        type(self).prepared += 1
        return super().prepare(A)


def test_preconditioners_are_built_once_per_matrix():
    """bdf2: one for the backward-Euler start, one for the bdf2 steps, reused for all 20 steps; a side step to
    an output between steps prepares its own and does not keep it."""
    Counting.prepared = 0
    run = sphbc.simulation.Simulation(robin_box(2, 20, Counting()), 0.1, integrator="bdf2", dt=0.005,
                                      output_times=[0.0525, 0.1])
    run.advance()
    assert run.integrator.n_steps == 20 and Counting.prepared == 3 and len(run.system._prepared) == 2


def test_auto_picks_by_dimension_and_size(monkeypatch):
    auto = sphbc.get("linear_solver", "auto", dim=3)
    assert auto.choice(2000).name == "direct" and auto.choice(5000).name == "amg"
    assert sphbc.get("linear_solver", "auto", dim=2).choice(5000).name == "direct"
    assert sphbc.get("linear_solver", "auto", dim=1).choice(10**7).name == "direct"
    monkeypatch.setattr(linear_solvers, "amg_available", lambda: False)
    assert auto.choice(10**6).name == "direct"                          # without pyamg
    with pytest.raises(ValueError, match="needs pyamg: pip install pyamg"):
        sphbc.get("linear_solver", "amg")


def test_a_solve_that_does_not_converge_says_so():
    pb = robin_box(2, 20, sphbc.get("linear_solver", "krylov", preconditioner="jacobi", rtol=1e-14, maxiter=1))
    with pytest.raises(sphbc.LinearSolverError, match=r"'krylov' failed: GMRES\(50\) reached a relative residual "
                                                      r"of .* after 1 restarts .* in .* s \(maxiter=1 reached\); use "
                                                      "linear_solver='direct'"):
        sphbc.solve(pb, 0.1, dt=0.05)


@pytest.mark.parametrize("make,match", [
    (lambda: sphbc.get("linear_solver", "krylov", rtol=2.0), "rtol=2.0 must be a number between 0 and 1"),
    (lambda: sphbc.get("linear_solver", "krylov", maxiter=0), "maxiter=0 must be a positive whole number"),
    (lambda: sphbc.get("linear_solver", "krylov", preconditioner="multigrid"), "use 'ilu' or 'jacobi'"),
    (lambda: sphbc.get("linear_solver", "amg", aggregation="classical"), "use 'smoothed' or 'rootnode'"),
    (lambda: sphbc.get("linear_solver", "amg", drop=1.5), r"drop=1.5 must be a number in \[0, 1\)"),
    (lambda: robin_box(2, 10, "lu"), "unknown linear_solver 'lu'; available: amg, auto, direct, krylov"),
])
def test_bad_solver_options(make, match):
    with pytest.raises(ValueError, match=match):
        make()


def test_a_solve_stops_at_the_round_off_level():
    """rtol=1e-16 is below what any x can reach: the solve stops at the round-off level of the residual
    (10 eps || |A| |x| ||) with the direct answer, where GMRES used to restart until maxiter and fail."""
    steady = sphbc.solve_steady(robin_box(2, 20, source=1.0)).T
    for name, options in (("krylov", {}), ("amg", {})):
        solver = sphbc.get("linear_solver", name, dim=2, rtol=1e-16, **options)
        assert_allclose(sphbc.solve_steady(robin_box(2, 20, solver, source=1.0)).T, steady, rtol=1e-10, atol=0)


def test_a_solve_out_of_time_says_so():
    """The time budget: a failed steady solve names the residual, restarts, time and the fix, and is not
    called singular."""
    solver = sphbc.get("linear_solver", "krylov", preconditioner="jacobi", max_seconds=1e-9)
    with pytest.raises(linear_solvers.NotConverged, match=r"^linear solver 'krylov' failed: .*relative residual of "
                                                           r".* after 1 restarts .* s \(max_seconds=1e-09 exceeded\)"):
        sphbc.solve_steady(robin_box(2, 20, solver, source=1.0))
    with pytest.raises(ValueError, match="max_seconds=0 must be a positive number"):
        sphbc.get("linear_solver", "amg", max_seconds=0)


def test_auto_falls_back_to_the_lu(monkeypatch):
    """An iterative solve that fails within its budget is done again by the LU (with a warning)."""
    auto = sphbc.get("linear_solver", "auto", dim=3, maxiter=1, rtol=1e-14)
    monkeypatch.setattr(linear_solvers.Auto, "CROSSOVER", {3: 10})
    monkeypatch.setattr(linear_solvers.Iterative, "restart", 2)            # GMRES(2): not converged after one
    steady = sphbc.solve_steady(robin_box(3, 10, source=1.0)).T
    with pytest.warns(UserWarning, match="maxiter=1 reached.*solving by sparse LU instead"):
        assert_allclose(sphbc.solve_steady(robin_box(3, 10, auto, source=1.0)).T, steady, rtol=1e-12, atol=0)


def steady_square(x, h=2.0, n_terms=60):
    r"""Steady unit square, k = 1, unit source, Robin h (T_inf = 0) on every side: :math:`T = \int_0^\infty
    \theta\,dt` with :math:`\theta` the cooling of T0 = 1 (:func:`sphbc.analytic.box_robin`), so
    :math:`T = \sum_{m,n} C_m C_n \cos(\lambda_m X/a) \cos(\lambda_n Y/a) a^2 / (\lambda_m^2 + \lambda_n^2)`,
    X, Y from the centre, a = 1/2."""
    from sphbc import analytic
    a = 0.5
    lam = analytic.slab_eigenvalues(h * a, n_terms)
    C = analytic.slab_coefficients(lam)
    cx = C * np.cos(lam * np.abs(x[:, :1] - a) / a)
    cy = C * np.cos(lam * np.abs(x[:, 1:2] - a) / a)
    return np.einsum("pm,pn,mn->p", cx, cy, a**2 / (lam[:, None] ** 2 + lam[None, :] ** 2))


@pytest.mark.slow
def test_large_2d_steady_solve_with_the_default_solver():
    """2.5e5 particles, the default solver (amg): it used to restart GMRES for ever (the round-off level of the
    residual is above rtol |b|); now 6-13 s here. Against the series solution."""
    ps = sphbc.geometry.box([0.0, 0.0], [1.0, 1.0], 1.0 / 500)
    pb = sphbc.HeatProblem(ps, initial=0.0, closure="lsq2", source=1.0,
                           boundary={t: sphbc.Robin(h=2.0, T_inf=0.0) for t in ps.tag_names})
    T = sphbc.solve_steady(pb).T[0]
    probe = np.random.default_rng(0).choice(ps.n, 200, replace=False)
    assert_allclose(T[probe], steady_square(ps.x[probe]), atol=1e-5 * T.max())


@pytest.mark.slow
@pytest.mark.parametrize("dim, n", [(2, 1000), (3, 46)])
def test_large_steady_solves_with_the_default_solver_finish(dim, n):
    """1e6 particles in 2D and 1e5 in 3D, the default solver: Robin h = 2 on xmin and xmax, insulated elsewhere,
    unit source: T = (x - x^2) / 2 + 1/4, a quadratic that consistent + lsq2 reproduce exactly, so what remains is
    the solver's tolerance."""
    ps = sphbc.geometry.box([0.0] * dim, [1.0] * dim, 1.0 / n)
    boundary = {t: sphbc.Neumann(0.0) for t in ps.tag_names}
    boundary.update({"xmin": sphbc.Robin(h=2.0, T_inf=0.0), "xmax": sphbc.Robin(h=2.0, T_inf=0.0)})
    pb = sphbc.HeatProblem(ps, initial=0.0, closure="lsq2", source=1.0, boundary=boundary)
    x = ps.x[:, 0]
    assert_allclose(sphbc.solve_steady(pb).T[0], (x - x**2) / 2 + 0.25, atol=1e-7)


@pytest.mark.parametrize("dx, most", [(1 / 316, 22), pytest.param(1e-3, 30, marks=pytest.mark.slow)])
def test_conjugate_gradients_do_not_stall_on_the_cells_of_a_disordered_set(dx, most):
    """The symmetric control-volume system of 1e5 and 1e6 particles with 20 % disorder in 2D (Robin h = 2 all
    round): CG with pyamg's Jacobi-smoothed aggregation took 26 iterations for 1e-11 at 1e5 and stalled at 1e6
    (above 500); with energy-minimising prolongators it takes 18 and 20. The right-hand side random (its smooth
    part is what stalled)."""
    from sphbc.linear_solvers import AMG
    ps = sphbc.geometry.box([0.0, 0.0], [1.0, 1.0], dx).perturbed(eps=0.2, seed=1)
    pb = sphbc.HeatProblem(ps, boundary={t: sphbc.Robin(h=2.0, T_inf=0.0) for t in ps.tag_names},
                           laplacian="voronoi")
    A = -sphbc.assemble(pb).symmetric_form(0.0)[1]
    b = np.random.default_rng(0).random(A.shape[0])
    solver = AMG(dim=2, maxiter=40)
    x = solver.prepare(A)(b)
    assert np.linalg.norm(A @ x - b) <= 1e-10 * np.linalg.norm(b)
    assert solver.iterations <= most


def test_conjugate_gradients_that_diverge_stop_with_a_message(monkeypatch):
    """A hierarchy that is not positive definite makes the residual grow: CG stops as soon as it has grown 1e6
    times (not after maxiter) and says what to do (here a stand-in hierarchy whose residual grows 10x an
    iteration)."""
    from sphbc.linear_solvers import AMG, NotConverged

    class Growing:
        def solve(self, b, residuals, callback, **options):
            residuals[:] = [1.0]
            for k in range(1, 100):
                residuals.append(10.0 ** k)
                callback(b)
            return b

    monkeypatch.setattr(AMG, "hierarchy", lambda self, A, symmetry: Growing())
    A = sparse.diags_array([-np.ones(9), 2 * np.ones(10), -np.ones(9)], offsets=[-1, 0, 1]).tocsr()
    with pytest.raises(NotConverged, match=r"diverged \(the residual grew 1e\+07 times in 7 iterations.*'direct'"):
        AMG(dim=1).prepare(A)(np.ones(10))

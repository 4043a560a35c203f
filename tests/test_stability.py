"""The set-up's stability check: an operator K with a growing mode is repaired or refused."""
import numpy as np
import pytest
from numpy.testing import assert_allclose
from scipy import sparse

import sphbc
from sphbc.distributed import closure_support
from sphbc.newton import NonlinearSystem
from sphbc.stability import growing_mode
from sphbc.system import LinearSystem


def disordered_square(n=12, seed=5, source=None):
    """A 45 %-disordered square whose lsq2 operator (hdx 1.2) has an eigenvalue of +705 1/s (found by a scan
    of seeds)."""
    ps = sphbc.geometry.box([0.0, 0.0], [1.0, 1.0], 1.0 / n).perturbed(0.45, seed=seed)
    return sphbc.HeatProblem(ps, initial=0.0, closure="lsq2", source=source,
                             boundary={t: sphbc.Robin(h=1.0, T_inf=0.0) for t in ps.tag_names})


def unchecked_operator(monkeypatch, problem):
    monkeypatch.setattr(LinearSystem, "stability_check_limit", 0)
    return sparse.csr_array(sphbc.assemble(problem).matrix(0.0))


def stable_lattice(monkeypatch, n):
    lattice = sphbc.geometry.box([0.0, 0.0], [1.0, 1.0], 1.0 / n)
    return unchecked_operator(monkeypatch, sphbc.HeatProblem(
        lattice, initial=0.0, closure="lsq2", boundary={t: sphbc.Robin(h=1.0, T_inf=0.0) for t in lattice.tag_names}))


def test_growing_mode_against_dense_eigenvalues(monkeypatch):
    """growing_mode finds the rightmost eigenvalue numpy's dense eig finds, densely and by ARPACK (a block of a
    larger matrix), and None for a stable operator."""
    K = unchecked_operator(monkeypatch, disordered_square())
    exact = np.linalg.eigvals(K.toarray())
    assert exact.real.max() > 100
    assert_allclose(growing_mode(K)[0], exact[np.argmax(exact.real)], rtol=1e-8)
    stable = stable_lattice(monkeypatch, 24)
    assert stable.shape[0] > 400 and growing_mode(stable) is None
    lam, weight = growing_mode(sparse.block_diag([stable, K], format="csr"))
    assert_allclose(lam, exact[np.argmax(exact.real)], rtol=1e-5)
    assert np.argmax(weight) >= stable.shape[0]                     # the mode lives on the unstable block


def test_an_unstable_operator_is_repaired():
    """Wider closure supports at the mode's boundary particles: every eigenvalue of the set-up's K has a negative
    real part (dense eig), and a long backward-Euler run settles on the steady state."""
    K = LinearSystem(disordered_square()).matrix(0.0)
    assert np.linalg.eigvals(K.toarray()).real.max() < 0
    steady = sphbc.solve_steady(disordered_square(source=1.0)).T[0]
    late = sphbc.solve(disordered_square(source=1.0), 20.0, dt=0.5).T[-1]
    assert_allclose(late, steady, atol=1e-6 * np.abs(steady).max())


def test_an_unstable_operator_that_cannot_be_repaired_is_refused(monkeypatch):
    """Without repairs the set-up refuses the operator, for a steady solve and a transient run alike, naming the
    position of the mode's largest entry (numpy's eigenvector) and the fixes."""
    K = unchecked_operator(monkeypatch, disordered_square())
    values, vectors = np.linalg.eig(K.toarray())
    top = np.argmax(values.real)
    pb = disordered_square(source=1.0)
    where = pb.particles.x[pb.particles.interior[np.argmax(np.abs(vectors[:, top]))]]
    monkeypatch.undo()
    monkeypatch.setattr(LinearSystem, "repair_factors", ())
    message = (f"unstable: it has an eigenvalue {values[top].real:.4g} 1/s .* at \\[\\[{str(round(where[0], 12))[:8]}"
               f".*larger hdx .*relax=True.*another closure")
    with pytest.raises(ValueError, match=message):
        sphbc.solve_steady(disordered_square(source=1.0))
    with pytest.raises(ValueError, match=message):
        sphbc.solve(disordered_square(), 1.0, dt=0.1)


def test_a_small_growing_mode_in_a_large_stiff_operator_is_found(monkeypatch):
    """The unstable square's operator scaled so that its rightmost eigenvalue is 1e-3 of the largest |K_ii| of a
    stable 59^2 lattice beside it (a block diagonal operator): growing_mode finds that eigenvalue (numpy's dense
    eig of the block) on the block, and the residual test refuses the lattice's slow stable modes."""
    K = unchecked_operator(monkeypatch, disordered_square())
    stable = stable_lattice(monkeypatch, 60)
    exact = np.linalg.eigvals(K.toarray())
    top = exact[np.argmax(exact.real)]
    scale = 1e-3 * np.abs(stable.diagonal()).max() / top.real
    assert growing_mode(stable) is None
    lam, weight = growing_mode(sparse.block_diag([stable, scale * K], format="csr"))
    assert_allclose(lam, scale * top, rtol=1e-6)
    assert np.argmax(weight) >= stable.shape[0]


def test_a_nonlinear_problem_is_checked_and_repaired(monkeypatch):
    """A source Q = 1 + 1e-6 T makes the unstable square nonlinear: the Jacobian at the initial field it steps
    with gets the repair too (every eigenvalue, numpy's dense eig, below the source's own growth rate
    dQ/dT / (rho c) = 1e-6), and closure_support reports the widened supports; unchecked, the Jacobian has the
    linear operator's growing mode."""
    def make():
        return disordered_square(source=lambda x, T: 1.0 + 1e-6 * T)
    assert make().nonlinear
    repaired = sphbc.assemble(make())
    assert isinstance(repaired, NonlinearSystem)
    assert np.linalg.eigvals(repaired.matrix(0.0).toarray()).real.max() < 1e-6
    problem = make()
    assert closure_support(problem, problem.discretisation).max() > 1.0
    unchecked = unchecked_operator(monkeypatch, make())
    assert np.linalg.eigvals(unchecked.toarray()).real.max() > 100


def test_a_source_that_feeds_heat_back_may_grow_at_its_own_rate():
    """Q = 50 T: the problem itself grows at up to dQ/dT / (rho c) = 50 1/s (energy estimate), so a mode below that
    is no defect and the set-up accepts it, while the spurious +705 mode (+755 in the Jacobian) is repaired: the
    rightmost eigenvalue (numpy's dense eig) lies between 0 and 50."""
    system = sphbc.assemble(disordered_square(source=lambda x, T: 50.0 * T))
    assert 0.0 < np.linalg.eigvals(system.matrix(0.0).toarray()).real.max() <= 50.0

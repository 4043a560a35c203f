"""The set-up's stability check: an operator K with a growing mode is repaired or refused."""
import numpy as np
import pytest
from numpy.testing import assert_allclose
from scipy import sparse

import sphbc
from sphbc.system import LinearSystem, growing_mode


def disordered_square(n=12, seed=5, source=None):
    """A 45 %-disordered square whose lsq2 operator (hdx 1.2) has an eigenvalue of +705 1/s (found by a scan
    of seeds)."""
    ps = sphbc.geometry.box([0.0, 0.0], [1.0, 1.0], 1.0 / n).perturbed(0.45, seed=seed)
    return sphbc.HeatProblem(ps, initial=0.0, closure="lsq2", source=source,
                             boundary={t: sphbc.Robin(h=1.0, T_inf=0.0) for t in ps.tag_names})


def unchecked_operator(monkeypatch, problem):
    monkeypatch.setattr(LinearSystem, "stability_check_limit", 0)
    return sparse.csr_array(LinearSystem(problem).matrix(0.0))


def test_growing_mode_against_dense_eigenvalues(monkeypatch):
    """growing_mode finds the rightmost eigenvalue numpy's dense eig finds, densely and by ARPACK (a block of a
    larger matrix), and None for a stable operator."""
    K = unchecked_operator(monkeypatch, disordered_square())
    exact = np.linalg.eigvals(K.toarray())
    assert exact.real.max() > 100
    assert_allclose(growing_mode(K)[0], exact[np.argmax(exact.real)], rtol=1e-8)
    lattice = sphbc.geometry.box([0.0, 0.0], [1.0, 1.0], 1.0 / 24)
    stable = unchecked_operator(monkeypatch, sphbc.HeatProblem(
        lattice, initial=0.0, closure="lsq2", boundary={t: sphbc.Robin(h=1.0, T_inf=0.0) for t in lattice.tag_names}))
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

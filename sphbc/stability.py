"""Growing modes of a discrete operator: found at set-up, repaired by wider closures or refused (METHOD.md
section 5)."""
import numpy as np
from scipy import sparse
from scipy.sparse.linalg import ArpackError, ArpackNoConvergence, eigs

from .messages import plain


def repair_growing_modes(system):
    """Repair or refuse K(0) of ``system`` (:class:`~sphbc.system.LinearSystem`) with a growing mode
    (:func:`growing_mode`), for a nonlinear problem its Jacobian at the initial field: the boundary particles whose
    closures take the mode's particles get a support ``system.repair_factors`` times wider (cumulated), as the
    closures give particles with too few neighbours; a mode that survives is a ValueError naming where. Skipped
    above ``system.stability_check_limit`` unknowns, and where a flux condition feeds heat back (n.grad T = a T + g
    with a > 0): the problem itself may grow then, and the run's bounds check stops it. A source with dQ/dT > 0 lets
    the problem grow at most at the rate max (dQ/dT)/(rho c) (energy estimate), so only modes growing faster
    count."""
    pb, interior = system.problem, system.interior
    T = pb.initial if system.nonlinear else None
    if len(interior) > system.stability_check_limit or (system.faces.coefficients(0.0, T)[0] > 0).any():
        return
    physical = 0.0
    if system.nonlinear and pb.source is not None:
        rate = pb.source.derivative(0.0, T, pb.temperature_scale) / pb.heat_capacity_per_volume(0.0, T)
        physical = rate[interior].max(initial=0.0)
    for factor in system.repair_factors + (None,):
        mode = growing_mode(system.matrix(0.0), above=physical)
        if mode is None:
            return
        if factor is not None:
            system.faces.widen(system.faces.closing(system.closure_rows_at_start(), mode[1]), factor)
            system.rebuild()
    x = pb.particles.x[interior[np.argsort(-mode[1])[:3]]]
    raise ValueError(f"the discrete operator is unstable: it has an eigenvalue {mode[0].real:.4g} 1/s with a "
                     f"positive real part (a transient run grows without bound), concentrated on the particles at "
                     f"{plain(np.round(x, 12))}; wider closure supports there did not help: use a larger hdx "
                     f"(e.g. 1.5), relax=True when making the particles, a smaller dx, or another closure")


def growing_mode(K, above=0.0, count=2, restarts=15, basis=40):
    r"""(lambda, \|v\|) of an eigenvalue of the square sparse K with a real part above ``above`` (>= 0), or None.

    The rightmost eigenvalues: dense up to 400 unknowns, else ARPACK's ``which="LR"`` with a Krylov basis of
    ``basis`` vectors and ``restarts`` restarts (what has not converged is taken as it stands). A mode of
    5e-4 max|K_ii| beside the cluster of slow stable modes of a fine set converges within that budget up to 1e5
    unknowns (the former budget, 10 restarts of 20 vectors, missed modes below about 1e-2 max|K_ii|); a stable
    K takes the whole budget. A candidate counts only if its residual
    :math:`\|K v - \lambda v\| \le Re(\lambda)\|v\|/10`: then K is within that distance of a matrix with the
    eigenvalue :math:`\lambda` (a loose ARPACK estimate proves nothing).
    """
    n = K.shape[0]
    if n == 0:
        return None
    if n <= 400:
        values, vectors = np.linalg.eig(K.toarray())
    else:
        try:
            values, vectors = eigs(K, k=min(count, n - 2), which="LR", tol=1e-6, maxiter=restarts,
                                   ncv=min(n - 1, basis), v0=np.cos(np.arange(n) * 0.7) + 1.5)
        except ArpackNoConvergence as exc:
            values, vectors = exc.eigenvalues, exc.eigenvectors
        except ArpackError:
            return None
    floor = max(1e-9 * np.abs(sparse.csr_array(K).data).max(initial=0.0), above)
    for k in np.argsort(-values.real):
        lam, v = values[k], vectors[:, k]
        if lam.real <= floor:
            return None
        if np.linalg.norm(K @ v - lam * v) <= 0.1 * lam.real * np.linalg.norm(v):
            return lam, np.abs(v)
    return None

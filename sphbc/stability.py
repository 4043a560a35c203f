"""Growing modes of a discrete operator (eigenvalues with a positive real part), which the set-up of a system
repairs or refuses (:meth:`sphbc.system.LinearSystem._repair_growing_modes`)."""
import numpy as np
from scipy import sparse
from scipy.sparse.linalg import ArpackError, ArpackNoConvergence, eigs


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

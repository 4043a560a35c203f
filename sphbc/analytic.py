r"""Analytical solutions of the verification cases (METHOD.md section 7).

theta = (T - T_inf)/(T0 - T_inf), Fo = alpha t / L^2, Bi = h L / k. Series are vectorised over x and t.
"""
import numpy as np
from scipy import optimize, special

from .messages import plain


def _bracketed_roots(f, brackets):
    return np.array([optimize.brentq(f, lo, hi, xtol=1e-15, rtol=1e-15, maxiter=200) for lo, hi in brackets])


def slab_eigenvalues(Bi, n_terms=200):
    r"""Roots of :math:`\lambda \tan\lambda = Bi`, :math:`\lambda_n \in ((n-1)\pi, (n-1)\pi + \pi/2)`.

    Bi = inf gives :math:`(n - 1/2)\pi` (Dirichlet); Bi = 0 gives 0, pi, 2 pi, ...
    """
    n = np.arange(n_terms)
    if not Bi >= 0:
        raise ValueError(f"Bi={plain(Bi)} must be >= 0")
    if np.isinf(Bi):
        return (n + 0.5) * np.pi
    if Bi == 0:
        return n * np.pi
    eps = 1e-14
    f = lambda lam: lam * np.sin(lam) - Bi * np.cos(lam)   # noqa: E731  (no poles, same roots)
    return _bracketed_roots(f, [(k * np.pi + (eps if k == 0 else 0.0), k * np.pi + np.pi / 2 - eps) for k in n])


def slab_coefficients(lam):
    """C_n = 4 sin(lambda_n) / (2 lambda_n + sin(2 lambda_n))."""
    with np.errstate(invalid="ignore", divide="ignore"):
        c = 4 * np.sin(lam) / (2 * lam + np.sin(2 * lam))
    return np.where(lam == 0, 1.0, c)


def slab_robin(x, t, L=1.0, alpha=1.0, Bi=1.0, n_terms=200):
    r"""Case 1: slab 0<x<L insulated at 0, Robin at L, uniform T0.

    .. math:: \theta = \sum_n C_n e^{-\lambda_n^2 Fo} \cos(\lambda_n x / L)
    """
    lam = slab_eigenvalues(Bi, n_terms)
    x, t = np.broadcast_arrays(np.asarray(x, float), np.asarray(t, float))
    fo = alpha * t / L**2
    terms = slab_coefficients(lam) * np.exp(-lam**2 * fo[..., None]) * np.cos(lam * x[..., None] / L)
    return terms.sum(axis=-1)


def slab_dirichlet(x, t, L=1.0, alpha=1.0, T0=1.0, n_terms=200):
    r"""Case 2: T = 0 at both ends, T(x, 0) = T0.

    .. math:: T = T_0 \sum_{n\ odd} \frac{4}{n\pi} \sin(n\pi x/L) e^{-(n\pi/L)^2 \alpha t}
    """
    n = 2 * np.arange(n_terms) + 1
    x, t = np.broadcast_arrays(np.asarray(x, float), np.asarray(t, float))
    k = n * np.pi / L
    return T0 * (4 / (n * np.pi) * np.sin(k * x[..., None]) * np.exp(-(k**2) * alpha * t[..., None])).sum(-1)


def slab_flux(x, t, L=1.0, alpha=1.0, k=1.0, q=1.0, T0=0.0, n_terms=200):
    r"""Case 3: insulated at 0, constant flux q leaving at L.

    .. math:: T = T_0 - \frac{q}{kL}\Big[\alpha t + \frac{x^2}{2} - \frac{L^2}{6}
              - \sum_n \frac{2L^2(-1)^n}{(n\pi)^2}\cos\frac{n\pi x}{L} e^{-(n\pi/L)^2\alpha t}\Big]
    """
    n = np.arange(1, n_terms + 1)
    x, t = np.broadcast_arrays(np.asarray(x, float), np.asarray(t, float))
    series = (2 * L**2 * (-1.0) ** n / (n * np.pi) ** 2 * np.cos(n * np.pi * x[..., None] / L)
              * np.exp(-((n * np.pi / L) ** 2) * alpha * t[..., None])).sum(-1)
    return T0 - q / (k * L) * (alpha * t + x**2 / 2 - L**2 / 6 - series)


def box_robin(x, t, lower, upper, alpha=1.0, k=1.0, h=1.0, n_terms=200):
    r"""Cases 4 and the 3D cube: box with Robin on every face, T0 = 1, T_inf = 0.

    Product of slab solutions about the centre, each with its half-width a and Bi = h a / k.
    """
    x = np.atleast_2d(np.asarray(x, float))
    lower, upper = np.asarray(lower, float), np.asarray(upper, float)
    center, half = 0.5 * (lower + upper), 0.5 * (upper - lower)
    out = np.ones(x.shape[0])
    for a in range(x.shape[1]):
        out = out * slab_robin(np.abs(x[:, a] - center[a]), t, L=half[a], alpha=alpha, Bi=h * half[a] / k,
                               n_terms=n_terms)
    return out


def box_dirichlet(x, t, lower, upper, alpha=1.0, n_terms=200):
    """Box with T = 0 on every face, T0 = 1: product of :func:`slab_dirichlet` along each axis."""
    x = np.atleast_2d(np.asarray(x, float))
    out = np.ones(x.shape[0])
    for a in range(x.shape[1]):
        out = out * slab_dirichlet(x[:, a] - lower[a], t, L=upper[a] - lower[a], alpha=alpha, n_terms=n_terms)
    return out


def insulated_square(x, y, t, alpha=1.0):
    """Case 5: insulated unit square, T = exp(-2 pi^2 alpha t) cos(pi x) cos(pi y)."""
    return np.exp(-2 * np.pi**2 * alpha * t) * np.cos(np.pi * np.asarray(x)) * np.cos(np.pi * np.asarray(y))


def disc_eigenvalues(Bi, n_terms=100):
    r"""Roots of :math:`\lambda J_1(\lambda) = Bi\, J_0(\lambda)`, one between consecutive zeros of J1 and J0."""
    if not Bi >= 0:
        raise ValueError(f"Bi={plain(Bi)} must be >= 0")
    j0 = special.jn_zeros(0, n_terms)
    if np.isinf(Bi):
        return j0
    j1 = np.concatenate([[0.0], special.jn_zeros(1, n_terms - 1)])
    if Bi == 0:
        return j1
    f = lambda lam: lam * special.j1(lam) - Bi * special.j0(lam)   # noqa: E731
    return _bracketed_roots(f, [(lo + 1e-14, hi - 1e-14) for lo, hi in zip(j1, j0)])


def disc_robin(r, t, R=1.0, alpha=1.0, Bi=1.0, n_terms=100):
    r"""Case 6: disc of radius R with Robin at R, uniform T0.

    .. math:: \theta = \sum_n C_n e^{-\lambda_n^2 Fo} J_0(\lambda_n r/R),\quad
              C_n = \frac{2}{\lambda_n}\frac{J_1(\lambda_n)}{J_0^2(\lambda_n) + J_1^2(\lambda_n)}
    """
    lam = disc_eigenvalues(Bi, n_terms)
    j0, j1 = special.j0(lam), special.j1(lam)
    with np.errstate(invalid="ignore", divide="ignore"):
        c = np.where(lam == 0, 1.0, 2 / lam * j1 / (j0**2 + j1**2))
    r, t = np.broadcast_arrays(np.asarray(r, float), np.asarray(t, float))
    fo = alpha * t / R**2
    return (c * np.exp(-lam**2 * fo[..., None]) * special.j0(lam * r[..., None] / R)).sum(-1)

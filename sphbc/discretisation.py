r"""How a heat problem is discretised and its systems solved: the kernel, the smoothing length, the Laplacian, the
boundary closures and the linear solver (METHOD.md sections 3 to 5), validated when made.

A :class:`Discretisation` is a frozen value: one problem can be solved under several, and one discretisation
serves any problem (``sphbc.solve(problem, t_end, discretisation=...)``); the discrete system is built from the
pair (:func:`sphbc.assembly.assemble`), which also checks that they fit (:meth:`Discretisation.check`).
"""
import math
import numbers
import warnings

from .frozen import Immutable
from .messages import plain, user_level
from .parallel import resolve_threads
from .registry import checked, get, plugin_name, registered

DEFAULTS = {"kernel": "cubic_spline", "hdx": None, "laplacian": None, "closure": None, "order": 2,
            "linear_solver": "auto", "n_threads": None}       # the keywords and their defaults
ORDERS = {2: {"laplacian": "consistent", "closure": "lsq2", "hdx": 1.2},
          4: {"laplacian": "consistent4", "closure": "lsq4", "hdx": 1.75}}


class Discretisation(Immutable):
    r"""The numerical method: kernel, hdx, Laplacian, closure and order, with the linear solver and threads.

    Parameters
    ----------
    kernel : plug-in name, class or instance (kind ``kernel``); a name or class is made for the particles' dimension
    hdx : float, smoothing length h = hdx * dx; by default that of ``order``
    laplacian, closure : plug-in names, classes or instances; by default those of ``order``
    order : 2 or 4
        The order of accuracy of the defaults: 2 (``consistent``, ``lsq2``, hdx = 1.2; the paper's first-order
        closure is ``closure="esmaili"``) or 4 (``consistent4``, ``lsq4``, hdx = 1.75: a support of 3.5 dx for
        kernels of support 2h, 5.25 dx for the quintic spline). Arguments given explicitly win.
    linear_solver : plug-in name, class or instance (kind ``linear_solver``) for implicit steps and steady solves;
        ``auto`` picks direct or amg by dimension and size
    n_threads : int, optional
    """

    def __init__(self, kernel="cubic_spline", hdx=None, laplacian=None, closure=None, order=2, linear_solver="auto",
                 n_threads=None):                           # as DEFAULTS
        if isinstance(order, bool) or order not in ORDERS:
            raise ValueError(f"order={plain(order)} is not available; use 2 or 4")
        defaults = ORDERS[order]
        hdx = defaults["hdx"] if hdx is None else hdx
        if not (isinstance(hdx, numbers.Real) and not isinstance(hdx, bool) and math.isfinite(hdx)
                and 0.5 <= hdx <= 5):
            raise ValueError(f"hdx={plain(hdx)} must be a number between 0.5 and 5 (typically 1.2 to 2)")
        self.order = int(order)
        self.hdx = float(hdx)
        self.kernel = checked("kernel", kernel)            # unknown names and wrong kinds are refused here
        self.laplacian = get("laplacian", defaults["laplacian"] if laplacian is None else laplacian)
        if self.laplacian.control_volumes and closure is not None:
            raise ValueError(f"laplacian={self.laplacian.name!r} carries the conditions on its cells' faces and takes "
                             f"no closure; drop closure={plugin_name(closure)!r}")
        self.closure = None if self.laplacian.control_volumes else checked(
            "closure", defaults["closure"] if closure is None else closure)
        self.linear_solver = checked("linear_solver", linear_solver)
        self.n_threads = resolve_threads(n_threads)

    def __repr__(self):
        return (f"Discretisation(kernel={plugin_name(self.kernel)!r}, hdx={self.hdx}, "
                f"laplacian={self.laplacian.name!r}, "
                f"closure={None if self.closure is None else plugin_name(self.closure)!r}, order={self.order}, "
                f"linear_solver={plugin_name(self.linear_solver)!r})")

    @classmethod
    def refuse_keywords(cls, options, where):
        """ValueError if ``options`` (keyword arguments given to ``where``) hold keywords of a discretisation."""
        mine = sorted(set(options) & set(DEFAULTS))
        if mine:
            given = ", ".join(f"{name}={options[name]!r}" for name in mine)
            raise ValueError(f"{', '.join(mine)} {'belongs' if len(mine) == 1 else 'belong'} to the numerical method, "
                             f"not to {where}: pass "
                             f"discretisation=sphbc.Discretisation({given}), or give them to HeatProblem")

    def kernel_for(self, dim):
        """The kernel instance for ``dim`` dimensions."""
        return get("kernel", self.kernel, dim=dim)

    def linear_solver_for(self, dim):
        """The linear solver instance for ``dim`` dimensions."""
        return get("linear_solver", self.linear_solver, dim=dim)

    def smoothing_length(self, particles):
        """Smoothing length of each particle, hdx times its spacing (dx but on graded sets; not the heat-transfer
        coefficient of a Robin face)."""
        return self.hdx * particles.spacing

    def check(self, problem):
        """Refuse a discretisation that does not fit ``problem``: a kernel of another dimension, a conductivity of
        T with a Laplacian that has no product-rule form, a graded set with a Laplacian not fit for one, normals that do not
        point out of the particles within the support; warn for the Brookshaw Laplacian beside boundary particles."""
        ps = problem.particles
        kernel = self.kernel_for(ps.dim)
        capacity_of_T = any(problem.properties[name].temperature_dependent for name in ("density", "heat_capacity"))
        if self.laplacian.control_volumes and (capacity_of_T or problem.anisotropic):
            raise ValueError(f"laplacian={self.laplacian.name!r} takes a scalar conductivity and a density and heat "
                             f"capacity that do not depend on T so far; this problem has " +
                             ("a conductivity tensor" if problem.anisotropic else "rho c of T") +
                             ": use laplacian='consistent' (the default) for it")
        if (problem.properties["conductivity"].temperature_dependent and not self.laplacian.product_rule
                and not self.laplacian.control_volumes):
            raise ValueError(f"a conductivity that depends on the temperature needs a Laplacian of the form "
                             f"k lap T + grad k . grad T (consistent, consistent4, fatehi_manzari) or fluxes "
                             f"(voronoi); {self.laplacian.name!r} is not")
        if ps.graded and not self.laplacian.graded:
            fit = sorted(name for name, cls in registered("laplacian").items() if cls.graded)
            raise ValueError(f"these particles have graded spacing ({ps.spacing.min():.3g} to "
                             f"{ps.spacing.max():.3g}) and laplacian={self.laplacian.name!r} is not fit for graded "
                             f"sets (Laplacian.graded; fatehi_manzari does not converge on them); use one of {fit} "
                             f"(voronoi conserves heat)")
        ps.check_normals(kernel.radius_scale * self.hdx * ps.dx)
        if self.laplacian.name == "brookshaw" and ps.is_boundary.any():
            warnings.warn("the brookshaw Laplacian does not converge next to walls with boundary particles and no "
                          "ghosts (errors of 2-23 % that do not shrink with dx); use laplacian='consistent'",
                          stacklevel=user_level())

"""sphbc: SPH heat conduction with Dirichlet, Neumann and Robin boundary conditions.

Boundary particles lie on the boundary; Neumann and Robin conditions are closed with the method of
Esmaili Sikarudi & Nikseresht, Comput. Phys. Commun. 198 (2016) 1-11, or its comparators.

A :class:`HeatProblem` holds the physics, a :class:`Discretisation` the numerical method; :func:`assemble` builds
the discrete system of the pair, :func:`solve` and :func:`solve_steady` run it.
"""
from . import analytic, cavities, geometry, materials, quantities
from .assembly import assemble
from .closures import Closure
from .conditions import BoundaryCondition, ContactResistance, Dirichlet, Neumann, Radiation, Robin
from .discretisation import Discretisation
from .integrators import Integrator, StabilityError
from .kernels import Kernel
from .linear_solvers import LinearSolver, LinearSolverError
from .neighbours import find_neighbours
from .operators import Laplacian, laplacian
from .particles import ParticleSet
from .problem import HeatProblem
from .registry import available, get, register
from .result import Result
from .simulation import solve
from .steady import solve_steady

__version__ = "0.1.0"
__all__ = ["BoundaryCondition", "Closure", "ContactResistance", "Dirichlet", "Discretisation", "HeatProblem",
           "Integrator", "Kernel", "Laplacian", "LinearSolver", "LinearSolverError", "Neumann", "ParticleSet",
           "Radiation", "Result", "Robin", "StabilityError", "analytic", "assemble", "available", "cavities",
           "find_neighbours", "geometry", "get", "laplacian", "materials", "quantities", "register", "solve",
           "solve_steady", "__version__"]

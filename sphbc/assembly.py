"""The discrete system of a problem under a discretisation, built explicitly: on one process or, when mpiexec
started several ranks, this rank's part of the distributed one."""
from .communicator import world
from .control_volume import control_volume_system
from .discretisation import Discretisation
from .distributed import DistributedControlVolumes, DistributedSystem
from .newton import serial_system
from .problem import HeatProblem


def assemble(problem, discretisation=None, comm=None):
    """The system dT_int/dt = F(t, T_int) of ``problem`` under ``discretisation`` (default the problem's own,
    :attr:`HeatProblem.discretisation`), checked to fit it (:meth:`Discretisation.check`): a
    :class:`~sphbc.system.LinearSystem` or :class:`~sphbc.newton.NonlinearSystem` on one process (a
    :class:`~sphbc.control_volume.ControlVolumeSystem` for a control-volume Laplacian), this rank's
    :class:`~sphbc.distributed.DistributedSystem` on several (``comm``, default :func:`sphbc.communicator.world`;
    :class:`~sphbc.distributed.DistributedControlVolumes` for a control-volume Laplacian).
    It owns its caches; problem and discretisation are immutable, so they cannot go stale."""
    if not isinstance(problem, HeatProblem):
        raise ValueError(f"problem must be a sphbc.HeatProblem; got {type(problem).__name__}")
    if not (discretisation is None or isinstance(discretisation, Discretisation)):
        raise ValueError(f"discretisation must be a sphbc.Discretisation (e.g. sphbc.Discretisation(closure="
                         f"'esmaili')); got {type(discretisation).__name__}")
    if discretisation is None or discretisation is problem.discretisation:
        discretisation = problem.discretisation                # checked when the problem was made
    else:
        discretisation.check(problem)
    comm = world() if comm is None else comm
    if discretisation.laplacian.control_volumes:
        if comm.size > 1:
            return DistributedControlVolumes(problem, discretisation, comm)
        return control_volume_system(problem, discretisation)
    if comm.size > 1:
        return DistributedSystem(problem, discretisation, comm)
    return serial_system(problem, discretisation)


def system_for(problem, discretisation=None, system=None):
    """The system a run of ``problem`` takes: ``system``, one made by :func:`assemble` for this problem (and this
    discretisation, if one is named), so that a set-up timed or built once is not built again; else a new one. A
    system reused for a nonlinear problem starts its Newton iterations from its last boundary temperatures."""
    if system is None:
        return assemble(problem, discretisation)
    if getattr(system, "problem", None) is not problem or discretisation not in (None, system.discretisation):
        raise ValueError("system= must be sphbc.assemble(problem, discretisation) of this problem (and of the "
                         "discretisation given); drop system= to build a new one")
    return system


"""How many threads the compiled loops use."""
import os

from .messages import plain

LAUNCHER_LOCAL_SIZE = ("OMPI_COMM_WORLD_LOCAL_SIZE", "MPI_LOCALNRANKS")     # Open MPI, MPICH (hydra)


def from_launcher(names, default):
    """The first of the environment variables ``names`` that mpiexec set, as an int; ``default`` outside mpiexec."""
    return next((int(os.environ[name]) for name in names if name in os.environ), default)


def local_ranks():
    """How many MPI ranks mpiexec started on this node (1 outside mpiexec), from the launcher's environment."""
    return from_launcher(LAUNCHER_LOCAL_SIZE, 1)


def available_cpus():
    """The CPUs this process may run on (its affinity, where the system tells it; else all of them)."""
    if hasattr(os, "sched_getaffinity"):
        return len(os.sched_getaffinity(0))
    return os.cpu_count() or 1


def resolve_threads(n_threads=None):
    """``n_threads`` if given, else $SPHBC_NUM_THREADS, else the available CPUs shared by the MPI ranks on this
    node (so that P ranks on a node of C CPUs take C // P threads each, not C); at least 1."""
    where = "n_threads"
    if n_threads is None:
        where, n_threads = "$SPHBC_NUM_THREADS", os.environ.get("SPHBC_NUM_THREADS",
                                                              max(1, available_cpus() // local_ranks()))
    try:
        count = int(n_threads)
    except (TypeError, ValueError):
        count = None
    if count is None or count != float(n_threads) or count < 1 or isinstance(n_threads, bool):
        raise ValueError(f"{where}={plain(n_threads)} must be a positive whole number of threads (e.g. 2)")
    return count

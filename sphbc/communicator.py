"""The reductions and exchanges a run on several MPI ranks needs, behind one object that is trivial when serial.

Integrators, the time loop and the outputs call a communicator (``system.comm``): :class:`Serial` returns what it
is given, :class:`Mpi` wraps mpi4py's communicator. mpi4py and PETSc are imported only when mpiexec (or a script
that imported mpi4py) started several ranks (:func:`world`).
"""
import sys

import numpy as np

from .parallel import from_launcher

LAUNCHER_SIZE = ("OMPI_COMM_WORLD_SIZE", "PMI_SIZE")     # Open MPI, MPICH (hydra)
LAUNCHER_RANK = ("OMPI_COMM_WORLD_RANK", "PMI_RANK")


def launched_ranks():
    """How many ranks mpiexec started (1 outside mpiexec), from the launcher's environment."""
    return from_launcher(LAUNCHER_SIZE, 1)


def launched_rank():
    """This process's rank as mpiexec started it (0 outside mpiexec), from the launcher's environment."""
    return from_launcher(LAUNCHER_RANK, 0)


class Serial:
    """The communicator of a run on one process: every reduction returns its argument."""

    rank, size = 0, 1

    def max(self, value):
        """The largest ``value`` over the ranks."""
        return value

    def agree(self, message):
        """The first rank's non-empty ``message`` (an error found on one rank), the same on every rank."""
        return message

    def broadcast(self, value):
        """Rank 0's ``value`` on every rank."""
        return value

    def allgather(self, value):
        """[value of rank 0, value of rank 1, ...] on every rank."""
        return [value]

    def concatenated(self, values):
        """Every rank's float array ``values`` (n_rank,), rank after rank, on every rank."""
        return np.asarray(values, dtype=float)

    def gather(self, index, values):
        """The field ``values`` (..., n) of a rank's particles ``index``, in particle order on rank 0 (None on the
        others)."""
        return values

    def scatter(self, index, fields):
        """Each rank's part (its particles ``index``) of the fields {name: (n_out, N, ...)} that rank 0 holds."""
        return fields

    def barrier(self):
        """Wait for every rank."""

    def collective(self, build):
        """``build()`` on every rank; a ValueError on any rank is raised on all of them."""
        return build()


class Mpi(Serial):
    """The communicator of a run on the ranks of an mpi4py communicator ``comm``. Every method is collective:
    all ranks call it at the same point, so none waits for a rank that stopped."""

    def __init__(self, comm):
        self.comm = comm
        self.rank, self.size = comm.rank, comm.size

    def max(self, value):
        from mpi4py import MPI
        return self.comm.allreduce(value, op=MPI.MAX)

    def agree(self, message):
        return next((m for m in self.comm.allgather(message) if m), None)

    def broadcast(self, value):
        return self.comm.bcast(value, root=0)

    def allgather(self, value):
        return self.comm.allgather(value)

    def concatenated(self, values):
        values = np.ascontiguousarray(values, dtype=float)
        counts = self.comm.allgather(len(values))
        out = np.empty(sum(counts))
        self.comm.Allgatherv(values, (out, counts))
        return out

    def gather(self, index, values):
        parts = self.comm.gather((index, values), root=0)
        if self.rank != 0:
            return None
        out = np.empty(np.shape(values)[:-1] + (sum(len(i) for i, _ in parts),))
        for i, v in parts:
            out[..., i] = v
        return out

    def scatter(self, index, fields):
        indices = self.comm.gather(index, root=0)
        parts = None if self.rank else [{k: v[:, i] for k, v in fields.items()} for i in indices]
        return self.comm.scatter(parts, root=0)

    def barrier(self):
        self.comm.barrier()

    def collective(self, build):
        try:
            value, message = build(), None
        except ValueError as exc:
            value, message = None, f"{exc} (rank {self.rank})"
        message = self.agree(message)
        if message:
            raise ValueError(message)
        return value


SERIAL = Serial()


def world():
    """The communicator of this run: :class:`Mpi` of COMM_WORLD on several ranks, else :data:`SERIAL`. Several
    ranks: mpiexec's environment says so, or the script imported mpi4py and its COMM_WORLD has several (other
    launchers); mpi4py is not imported otherwise."""
    started = sys.modules.get("mpi4py.MPI")
    if launched_ranks() <= 1 and (started is None or started.COMM_WORLD.size == 1):
        return SERIAL
    from .linear_solvers import MPI_EXTRA, MissingExtra, petsc      # the PETSc layer, for runs on several ranks
    try:
        from mpi4py import MPI
    except ImportError:
        raise MissingExtra(f"this run was started on {launched_ranks()} ranks, but mpi4py is not installed: "
                           f"{MPI_EXTRA}") from None
    petsc()
    return Mpi(MPI.COMM_WORLD) if MPI.COMM_WORLD.size > 1 else SERIAL

"""Strong scaling on MPI ranks: the 3D Robin cube (lsq2, or ``--laplacian voronoi``; BDF2, 10 steps of dt = 0.005)
on 1 and 2 ranks.

Every run is a fresh ``mpiexec -n P`` with one thread a rank, PETSc's GMRES + GAMG (the solver of runs on
several ranks; conjugate gradients on the symmetric control-volume systems; on one rank the same solver on the
serial matrix). Each rank reports its particles, halo
fraction (the share of its local particles that other ranks own), the seconds of the system's set-up and of
the 10 steps, the Krylov iterations a solve, its peak resident memory and that after building the whole
particle set and problem (every rank holds them: "whole set B/p" per particle of the set; "B/own p" the
rest of the peak per particle the rank owns); the table gives the speed-up against the 1-rank run of this
invocation and the largest difference of the answers. The serial run of the default solver with the
machine's threads (what sphbc does without MPI) is measured beside them.

Run: python benchmarks/bench_distributed.py [--n 100] [--ranks 1 2] [--laplacian voronoi]
"""
import argparse
import json
import os
import resource
import subprocess
import sys
import time

import numpy as np

ENV = dict(os.environ, OMPI_ALLOW_RUN_AS_ROOT="1", OMPI_ALLOW_RUN_AS_ROOT_CONFIRM="1",
           OMPI_MCA_rmaps_base_oversubscribe="1", OMP_NUM_THREADS="1")


def worker(n, threads, solver, laplacian, out):
    """One run in this process (a rank of it); rank 0 prints the JSON line of all ranks and saves T."""
    import sphbc
    from sphbc.communicator import world
    comm = world()
    start = time.perf_counter()
    ps = sphbc.geometry.box([0.0] * 3, [1.0] * 3, 1.0 / (n - 1))
    numerics = dict(laplacian=laplacian) if laplacian == "voronoi" else dict(laplacian=laplacian, closure="lsq2")
    problem = sphbc.HeatProblem(ps, initial=1.0, n_threads=threads, linear_solver=solver, **numerics,
                                boundary={t: sphbc.Robin(h=2.0, T_inf=0.0) for t in ps.tag_names})
    made = time.perf_counter()
    whole_gb = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1e6      # every rank holds the whole set
    sim = sphbc.simulation.Simulation(problem, 0.05, integrator="bdf2", dt=0.005)
    built = time.perf_counter()
    sim.advance()
    done = time.perf_counter()
    system = sim.system
    mine = dict(particles=made - start, system=built - made, steps=done - built, own=system.n,
                local=len(system.inner.problem.particles.x) if hasattr(system, "inner") else ps.n,
                halo=getattr(system, "halo_fraction", 0.0), whole_gb=whole_gb,
                peak_gb=resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1e6,
                iterations=getattr(system.linear_solver, "iterations", None) or 0,
                solves=getattr(system.linear_solver, "solves", None) or 0)
    ranks = comm.allgather(mine)
    result = sim.result().gather()
    if result is not None:
        np.save(out, result.T[-1])
        print(json.dumps(dict(N=ps.n, ranks=ranks)))


def run(ranks, n, threads, solver, laplacian, out):
    command = [sys.executable, __file__, "--worker", str(n), str(threads), solver, laplacian, out]
    command = command if ranks == 0 else ["mpiexec", "-n", str(ranks), *command]
    done = subprocess.run(command, env=ENV, capture_output=True, text=True)
    if done.returncode:
        sys.exit(f"the run on {ranks} ranks failed:\n{done.stderr}")
    return json.loads(done.stdout.strip().splitlines()[-1]), np.load(out)


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--n", type=int, default=100, help="particles a side (default 100: 1e6 particles)")
    parser.add_argument("--ranks", type=int, nargs="+", default=[1, 2], help="rank counts (default 1 2)")
    parser.add_argument("--laplacian", default="consistent", help="the Laplacian (default consistent; voronoi)")
    parser.add_argument("--worker", nargs=5, help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.worker:
        n, threads, solver, laplacian, out = args.worker
        worker(int(n), int(threads), solver, laplacian, out)
        return
    out = f"/tmp/bench_distributed_{os.getpid()}.npy"
    print(f"3D Robin cube, {'control volumes' if args.laplacian == 'voronoi' else 'lsq2'}, BDF2, 10 steps of "
          f"dt = 0.005; per rank: the slowest rank's seconds, the largest memory")
    print(f"{'run':<26} {'N':>8} {'set-up s':>8} {'steps s':>8} {'total s':>8} {'speed-up':>8} {'halo %':>7} "
          f"{'its/solve':>9} {'peak GB':>8} {'whole set B/p':>13} {'B/own p':>8} {'max |dT|':>9}")
    rows = [(f"{p} rank{'s' if p > 1 else ''}, 1 thread each", p, 1, "petsc") for p in args.ranks]
    rows.append(("serial, default, 2 threads", 0, 2, "auto"))
    base = reference = None
    for label, ranks, threads, solver in rows:
        r, T = run(ranks, args.n, threads, solver, args.laplacian, out)
        per = r["ranks"]
        setup, steps = max(p["system"] for p in per), max(p["steps"] for p in per)
        total = setup + steps
        base = base or total
        reference = T if reference is None else reference
        peak = max(p["peak_gb"] for p in per)
        its = per[0]["iterations"] / per[0]["solves"] if per[0]["solves"] else float("nan")
        whole = max(p["whole_gb"] for p in per)
        print(f"{label:<26} {r['N']:>8} {setup:>8.2f} {steps:>8.2f} {total:>8.2f} {base / total:>8.2f} "
              f"{100 * max(p['halo'] for p in per):>7.1f} {its:>9.1f} {peak:>8.2f} {whole * 1e9 / r['N']:>13.0f} "
              f"{(peak - whole) * 1e9 / min(p['own'] for p in per):>8.0f} {np.abs(T - reference).max():>9.1e}",
              flush=True)
    os.remove(out)


if __name__ == "__main__":
    main()

"""Memory per particle of each stage: particles, the discrete system, a direct and an amg implicit step.

Each stage runs in a fresh process (python -c). A stage's peak cost is that process's peak resident
memory minus the peak of the process of the stage it builds on (BASE: import only for the particles,
the particles for the system, the system for the solvers), measured in the same run, divided by the
number of particles; its kept cost is the same difference of the resident memory at the end of the
stage (what stays allocated: the system's build transients are freed, a solver's hierarchy is kept). A
peak cost near 0 means the stage's peak stays below that of the stage before.
Run: python benchmarks/bench_memory.py [--n2 320] [--n3 24]
"""
import argparse
import subprocess
import sys

STAGES = {
    "import": "pass",
    "particles": "ps = make()",
    "system (neighbours, Laplacian, closures)": "ps = make(); s = sphbc.assemble(problem(ps)); s.matrix(0.0)",
    "direct: LU of I - dt K, one solve": "ps = make(); s = sphbc.assemble(problem(ps)); A = s.matrix(0.0); "
                                         "I = sparse.identity(A.shape[0], format='csr'); "
                                         "f = get('linear_solver', 'direct').prepare((I - 1e-3 * A).tocsc()); "
                                         "f(np.ones(A.shape[0]))",
    "amg: hierarchy of I - dt K, one solve": "ps = make(); s = sphbc.assemble(problem(ps)); A = s.matrix(0.0); "
                                             "I = sparse.identity(A.shape[0], format='csr'); "
                                             "f = get('linear_solver', 'amg').prepare((I - 1e-3 * A).tocsr()); "
                                             "f(np.ones(A.shape[0]))",
}
BASE = {"particles": "import", "system (neighbours, Laplacian, closures)": "particles",
        "direct: LU of I - dt K, one solve": "system (neighbours, Laplacian, closures)",
        "amg: hierarchy of I - dt K, one solve": "system (neighbours, Laplacian, closures)"}
SETUP = ("import resource, numpy as np; from scipy import sparse; import sphbc; from sphbc import get; "
         "make = lambda: sphbc.geometry.box([0.0] * {dim}, [1.0] * {dim}, 1.0 / {n}).perturbed(0.2, seed=1); "
         "problem = lambda ps: sphbc.HeatProblem(ps, closure='lsq2', "
         "boundary={{t: sphbc.Robin(h=2.0, T_inf=0.0) for t in ps.tag_names}}); ")


def memory_kib(dim, n, stage):
    """(peak, resident at the end) KiB of a fresh process that runs ``stage``."""
    code = (SETUP.format(dim=dim, n=n) + STAGES[stage] + "; import os; print(resource.getrusage(resource.RUSAGE_SELF)"
            ".ru_maxrss, int(open('/proc/self/statm').read().split()[1]) * os.sysconf('SC_PAGE_SIZE') // 1024)")
    out = subprocess.run([sys.executable, "-c", code], check=True, capture_output=True, text=True).stdout
    return tuple(int(v) for v in out.split())


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--n2", type=int, default=320, help="2D box: n x n cells")
    parser.add_argument("--n3", type=int, default=24, help="3D box: n^3 cells")
    args = parser.parse_args()
    print(f"{'case':<16} {'stage':<42} {'peak MiB':>9} {'peak B/particle':>16} {'kept B/particle':>16}")
    for dim, n in ((2, args.n2), (3, args.n3)):
        particles = (n + 1) ** dim
        memory = {stage: memory_kib(dim, n, stage) for stage in STAGES}
        for stage in list(STAGES)[1:]:
            (peak, kept), (base_peak, base_kept) = memory[stage], memory[BASE[stage]]
            print(f"{dim}D N = {particles:<9} {stage:<42} {peak / 1024:>9.0f} "
                  f"{(peak - base_peak) * 1024 / particles:>16.0f} {(kept - base_kept) * 1024 / particles:>16.0f}")


if __name__ == "__main__":
    main()

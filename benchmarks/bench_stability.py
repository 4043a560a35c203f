"""Cost of the set-up's stability check: the discrete system of a stable Robin box (lsq2, lattice particles) built
with the check and without it (``LinearSystem.stability_check_limit = 0``), in the same run, best of ``--repeat``.

Run: python benchmarks/bench_stability.py [--sizes 2:100,316 3:30] [--repeat 3]
"""
import argparse
import time

import sphbc
from sphbc.system import LinearSystem


def build_seconds(problem, repeat):
    """The best of ``repeat`` builds of the problem's discrete system."""
    best = float("inf")
    for _ in range(repeat):
        start = time.perf_counter()
        LinearSystem(problem)
        best = min(best, time.perf_counter() - start)
    return best


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--sizes", nargs="+", default=["2:100,316", "3:30"], help="dim:n,n,... (n particles a side)")
    parser.add_argument("--repeat", type=int, default=3)
    args = parser.parse_args()
    print(f"{'dim':>3} {'unknowns':>9} {'without check s':>15} {'with check s':>12} {'ratio':>6}")
    limit = LinearSystem.stability_check_limit
    for spec in args.sizes:
        dim, sides = spec.split(":")
        for n in map(int, sides.split(",")):
            ps = sphbc.geometry.box([0.0] * int(dim), [1.0] * int(dim), 1.0 / (n - 1))
            problem = sphbc.HeatProblem(ps, initial=1.0, boundary={t: sphbc.Robin(h=2.0, T_inf=0.0)
                                                                   for t in ps.tag_names})
            LinearSystem.stability_check_limit = 0
            without = build_seconds(problem, args.repeat)
            LinearSystem.stability_check_limit = limit
            checked = build_seconds(problem, args.repeat)
            print(f"{dim:>3} {len(ps.interior):>9} {without:>15.2f} {checked:>12.2f} {checked / without:>6.1f}",
                  flush=True)


if __name__ == "__main__":
    main()

"""Reliability report: property-based and fuzz cases run, failures found, conservation, a long checked run.

Runs the property tests (tests/test_properties.py) and the fuzz tests (tests/test_fuzz.py) with many
random (not derandomised) examples, then one long simulation with every run-time check active (finite
values, maximum-principle bounds), and prints a report.

Run: python benchmarks/reliability.py [--properties 200] [--fuzz 1000] [--n-side 300] [--steps 1000]
"""
import argparse
import os
import pathlib
import sys
import time

import numpy as np
import pytest

import sphbc

ROOT = pathlib.Path(__file__).resolve().parents[1]

# Failures that the property and fuzz tests found while this report was being built, all fixed since
# (each has a test that would fail again).
FOUND_AND_FIXED = [
    "esmaili_corrected raised at 3D box corners with hdx ~ 1.2 (one interior neighbour): every closure now "
    "retries such particles with a 1.5x, then 2x wider support",
    "a case file with a non-string choice (geometry.type = []) raised TypeError instead of a clear error",
    "strongly anisotropic particle clouds made the cell list ask for 26 GiB (or overflow a C long): the cell "
    "size now doubles until the grid fits",
    "a checkpoint of a run without probes failed (reshape of an empty probe history)",
]


class Collect:
    """pytest plug-in that keeps the test modules' STATS after the session."""

    def __init__(self):
        self.modules, self.failed = {}, 0

    def pytest_collection_modifyitems(self, items):
        for item in items:
            self.modules[item.module.__name__] = item.module

    def pytest_runtest_logreport(self, report):
        self.failed += report.failed


def long_run(n_side, steps):
    """A 2D Robin square with 20 % disorder, bdf2, all run-time checks on; (particles, steps, error, seconds)."""
    ps = sphbc.geometry.box([0, 0], [1, 1], 1.0 / n_side).perturbed(0.2, seed=7)
    pb = sphbc.HeatProblem(ps, initial=1.0, closure="lsq2", boundary={t: sphbc.Robin(h=2.0, T_inf=0.0) for t in ps.tag_names})
    start = time.perf_counter()
    res = sphbc.solve(pb, 0.1, integrator="bdf2", dt=0.1 / steps)
    error = np.abs(res.T[-1] - sphbc.analytic.box_robin(ps.x, 0.1, [0, 0], [1, 1], h=2.0)).max()
    return ps.n, res.stats["steps"], error, time.perf_counter() - start


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--properties", type=int, default=200, help="examples per property test")
    parser.add_argument("--fuzz", type=int, default=1000, help="examples per fuzz test")
    parser.add_argument("--n-side", type=int, default=300)
    parser.add_argument("--steps", type=int, default=1000)
    args = parser.parse_args()
    os.environ["SPHBC_PROPERTY_EXAMPLES"] = str(args.properties)
    os.environ["SPHBC_FUZZ_EXAMPLES"] = str(args.fuzz)
    collect = Collect()
    start = time.perf_counter()
    code = pytest.main([str(ROOT / "tests" / "test_properties.py"), str(ROOT / "tests" / "test_fuzz.py"), "-q",
                        "-p", "no:warnings", "-p", "no:cacheprovider", "-n", "0"],   # in this process: Collect sees
                       plugins=[collect])
    seconds = time.perf_counter() - start
    props = next(m for n, m in collect.modules.items() if n.endswith("test_properties"))
    fuzz = next(m for n, m in collect.modules.items() if n.endswith("test_fuzz"))
    particles, steps, error, run_seconds = long_run(args.n_side, args.steps)
    print("\nsphbc reliability report")
    print(f"  property cases run        {sum(props.STATS.values()):>10}   ({args.properties} per property)")
    for name, count in sorted(props.STATS.items()):
        print(f"    {name:<40} {count:>6}")
    print(f"  fuzz cases run            {sum(fuzz.STATS.values()):>10}   ({args.fuzz} per fuzzer)")
    for name, count in sorted(fuzz.STATS.items()):
        print(f"    {name:<40} {count:>6}")
    print(f"  failing tests this run    {collect.failed:>10}   (pytest exit code {int(code)}, {seconds:.0f} s)")
    print(f"  largest relative heat-balance error (insulated, random cases): {props.LARGEST['heat_balance']:.3e}")
    print(f"  longest run without a failure: {particles} particles x {steps} steps = {particles * steps:.3e} "
          f"particle-steps ({run_seconds:.1f} s, max error {error:.2e} against the analytical solution)")
    print("  failures found and fixed while building these checks:")
    for item in FOUND_AND_FIXED:
        print(f"    - {item}")
    return int(code)


if __name__ == "__main__":
    sys.exit(main())

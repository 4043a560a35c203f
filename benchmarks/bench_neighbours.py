"""Neighbour search: sphbc's cell list against scipy's cKDTree on 2D lattices (single thread).

For N = 1e4, 1e5, 1e6 lattice particles, h = 1.2 dx and radius 2h, times
``sphbc.find_neighbours`` (CSR with both directions of every pair) and
``cKDTree(x).query_pairs(r, output_type='ndarray')`` (unique pairs), median of the repeats, and
prints the ratio, the time per particle and the neighbour storage per pair.

Run: python benchmarks/bench_neighbours.py [--repeats 5]
"""
import argparse
import time

import numpy as np
from scipy.spatial import cKDTree

import sphbc


def lattice(n_side):
    g = (np.arange(n_side) + 0.5) / n_side
    return np.stack(np.meshgrid(g, g, indexing="ij"), -1).reshape(-1, 2).copy(), 1.0 / n_side


def median_time(fn, repeats):
    times = []
    for _ in range(repeats):
        start = time.perf_counter()
        out = fn()
        times.append(time.perf_counter() - start)
        del out
    return float(np.median(times))


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=5)
    args = parser.parse_args()
    print(f"{'N':>9} {'pairs (i<j)':>12} {'sphbc s':>9} {'cKDTree s':>10} {'ratio':>6} {'ns/particle':>12} "
          f"{'bytes/pair':>10}")
    for n_side in (100, 316, 1000):
        x, dx = lattice(n_side)
        radius = 2 * 1.2 * dx
        indptr, indices = sphbc.find_neighbours(x, radius, n_threads=1)
        ours = median_time(lambda: sphbc.find_neighbours(x, radius, n_threads=1), args.repeats)
        theirs = median_time(lambda: cKDTree(x).query_pairs(radius, output_type="ndarray"), args.repeats)
        storage = (indptr.nbytes + indices.nbytes) / (len(indices) / 2)    # per unique pair, both directions stored
        print(f"{len(x):>9} {len(indices) // 2:>12} {ours:>9.4f} {theirs:>10.4f} {theirs / ours:>6.1f} "
              f"{1e9 * ours / len(x):>12.1f} {storage:>10.1f}")


if __name__ == "__main__":
    main()

"""Neighbour search: sphbc's cell list against scipy's cKDTree on 2D lattices (single thread).

For N = 1e4, 1e5, 1e6 lattice particles, h = 1.2 dx and radius 2h, times
``sphbc.find_neighbours`` (CSR with both directions of every pair) and
``cKDTree(x).query_pairs(r, output_type='ndarray')`` (unique pairs), median of the repeats, and
prints the ratio, the time per particle and the neighbour storage per pair. ``--more`` adds layouts
off the target: the same 1e6 lattice with the other axis fastest in memory, in random order, and a
3D lattice of 1e6 (radius 2.4 dx).

Run: python benchmarks/bench_neighbours.py [--repeats 5] [--more]
"""
import argparse
import time

import numpy as np
from scipy.spatial import cKDTree

import sphbc


def lattice(n_side, dim=2):
    g = (np.arange(n_side) + 0.5) / n_side
    return np.stack(np.meshgrid(*[g] * dim, indexing="ij"), -1).reshape(-1, dim).copy(), 1.0 / n_side


def layouts(more):
    for n_side in (100, 316, 1000):
        x, dx = lattice(n_side)
        yield "2D lattice", x, dx
    if more:
        yield "2D, other axis fastest", x[:, ::-1].copy(), dx
        yield "2D, random order", x[np.random.default_rng(0).permutation(len(x))], dx
        x, dx = lattice(100, dim=3)
        yield "3D lattice", x, dx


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
    parser.add_argument("--more", action="store_true", help="also layouts off the target")
    args = parser.parse_args()
    print(f"{'layout':<24} {'N':>9} {'pairs (i<j)':>12} {'sphbc s':>9} {'cKDTree s':>10} {'ratio':>6} "
          f"{'ns/particle':>12} {'bytes/pair':>10}")
    for name, x, dx in layouts(args.more):
        radius = 2 * 1.2 * dx
        indptr, indices = sphbc.find_neighbours(x, radius, n_threads=1)
        ours = median_time(lambda: sphbc.find_neighbours(x, radius, n_threads=1), args.repeats)
        theirs = median_time(lambda: cKDTree(x).query_pairs(radius, output_type="ndarray"), args.repeats)
        storage = (indptr.nbytes + indices.nbytes) / (len(indices) / 2)    # per unique pair, both directions stored
        print(f"{name:<24} {len(x):>9} {len(indices) // 2:>12} {ours:>9.4f} {theirs:>10.4f} {theirs / ours:>6.1f} "
              f"{1e9 * ours / len(x):>12.1f} {storage:>10.1f}")


if __name__ == "__main__":
    main()

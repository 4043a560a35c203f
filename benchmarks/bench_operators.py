"""Laplacian operators on a 2D lattice of N = 1e6 particles (h = 1.2 dx, cubic spline).

Times one matrix-free evaluation of the brookshaw and the consistent Laplacian, the assembly of the
consistent operator as CSR and one CSR matvec, against a scipy cKDTree + numpy implementation of
the same brookshaw sum timed in the same run, for 1 and 2 threads. Each stage runs in a fresh
process so that its peak memory (max RSS) is its own. Neighbour lists and pair kernel derivatives are
built once per stage (sphbc's ``operators.pairs``, cKDTree pairs for numpy) and not counted in the
times; "pairs/s" counts neighbour entries (both directions of a pair) per second.

The two "one-off" stages time a whole single evaluation of the consistent Laplacian from the
particles, neighbour search included: over the whole neighbour lists (``operators.pairs`` then
``apply``) and block by block without them (``operators.apply_in_blocks``, what ``sphbc.laplacian``
does); their ratio is in the "vs lists" column.

Run: python benchmarks/bench_operators.py [--n-side 1000] [--repeats 3]
"""
import argparse
import json
import resource
import subprocess
import sys
import time

import numpy as np

STAGES = ["baseline", "brookshaw", "consistent", "assemble", "matvec", "oneoff_lists", "oneoff_blocks"]


def lattice(n_side):
    import sphbc
    g = np.arange(n_side + 1) / n_side
    x = np.stack(np.meshgrid(g, g, indexing="ij"), -1).reshape(-1, 2).copy()
    return sphbc.ParticleSet(x, 1.0 / n_side**2, dx=1.0 / n_side)


def best(fn, repeats):
    times = []
    for _ in range(repeats):
        start = time.perf_counter()
        fn()
        times.append(time.perf_counter() - start)
    return float(np.median(times))


def numpy_pairs(x, h, kernel):
    """cKDTree unique pairs (i < j) with r dW/dr / (r^2 + eta^2), built once like sphbc's pairs."""
    from scipy.spatial import cKDTree
    pairs = cKDTree(x).query_pairs(kernel.radius_scale * h, output_type="ndarray")
    i, j = pairs[:, 0], pairs[:, 1]
    r2 = np.einsum("pd,pd->p", x[i] - x[j], x[i] - x[j])
    r = np.sqrt(r2)
    return i, j, 2.0 * r * kernel.dW_dr(r, h) / (r2 + 0.01 * h * h)


def numpy_brookshaw(i, j, F, V, T):
    """Reference: vectorised numpy sum of the Brookshaw formula (k = 1) over the unique pairs."""
    f = F * (T[i] - T[j])
    return np.bincount(i, V[j] * f, len(V)) - np.bincount(j, V[i] * f, len(V))


def stage(name, n_side, threads, repeats):
    import sphbc
    from sphbc import operators
    ps = lattice(n_side)
    T = np.sin(3 * ps.x[:, 0]) * np.cos(2 * ps.x[:, 1])
    kernel = sphbc.get("kernel", "cubic_spline", dim=2)
    h = 1.2 * ps.dx
    consistent = sphbc.get("laplacian", "consistent")
    if name == "oneoff_lists":
        seconds = best(lambda: consistent.apply(operators.pairs(ps.x, ps.volume, h, kernel, n_threads=threads), T),
                       repeats)
    elif name == "oneoff_blocks":
        seconds = best(lambda: operators.apply_in_blocks(consistent, ps.x, ps.volume, h, kernel, T,
                                                         n_threads=threads), repeats)
    peak_mb = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    if name.startswith("oneoff"):
        return {"stage": name, "threads": threads, "seconds": seconds, "pairs": None, "peak_mb": peak_mb}
    pairs = operators.pairs(ps.x, ps.volume, h, kernel, n_threads=threads)
    n_pairs = len(pairs.indices)
    if name == "baseline":
        i, j, F = numpy_pairs(ps.x, h, kernel)
        seconds = best(lambda: numpy_brookshaw(i, j, F, ps.volume, T), repeats)
    elif name in ("brookshaw", "consistent"):
        op = sphbc.get("laplacian", name)
        seconds = best(lambda: op.apply(pairs, T), repeats)
    elif name == "assemble":
        op = sphbc.get("laplacian", "consistent")
        seconds = best(lambda: op.assemble(pairs), repeats)
    else:
        L = sphbc.get("laplacian", "consistent").assemble(pairs)
        seconds = best(lambda: L @ T, repeats)
    peak_mb = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    return {"stage": name, "threads": threads, "seconds": seconds, "pairs": n_pairs, "peak_mb": peak_mb}


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--n-side", type=int, default=1000)
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--stage", choices=STAGES, help=argparse.SUPPRESS)
    parser.add_argument("--threads", type=int, default=1, help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.stage:
        print(json.dumps(stage(args.stage, args.n_side, args.threads, args.repeats)))
        return
    rows = []
    for threads in (1, 2):
        for name in STAGES:
            if name == "baseline" and threads == 2:
                continue
            out = subprocess.run([sys.executable, __file__, "--stage", name, "--threads", str(threads),
                                  "--n-side", str(args.n_side), "--repeats", str(args.repeats)],
                                 capture_output=True, text=True, check=True)
            rows.append(json.loads(out.stdout.strip().splitlines()[-1]))
    base = next(r for r in rows if r["stage"] == "baseline")
    one = {r["stage"]: r for r in rows if r["threads"] == 1}
    n = (args.n_side + 1) ** 2
    print(f"2D lattice, N = {n}, {base['pairs']} neighbour entries (both directions)")
    print(f"{'stage':<28} {'threads':>7} {'seconds':>9} {'pairs/s':>10} {'vs numpy':>9} {'vs 1 thread':>11} "
          f"{'peak MB':>8} {'vs lists':>8}")
    labels = {"baseline": "cKDTree + numpy brookshaw", "brookshaw": "brookshaw matrix-free",
              "consistent": "consistent matrix-free", "assemble": "consistent assembly (CSR)",
              "matvec": "CSR matvec", "oneoff_lists": "one-off, whole lists", "oneoff_blocks": "one-off, blocks"}
    lists = {r["threads"]: r["seconds"] for r in rows if r["stage"] == "oneoff_lists"}
    for r in rows:
        oneoff = r["pairs"] is None
        rate = "" if oneoff else f"{r['pairs'] / r['seconds']:.3g}"
        versus = "" if oneoff else f"{base['seconds'] / r['seconds']:.1f}"
        print(f"{labels[r['stage']]:<28} {r['threads']:>7} {r['seconds']:>9.4f} {rate:>10} {versus:>9} "
              f"{one[r['stage']]['seconds'] / r['seconds']:>11.2f} {r['peak_mb']:>8.0f} "
              f"{lists[r['threads']] / r['seconds'] if oneoff else '':>8.3}")


if __name__ == "__main__":
    main()

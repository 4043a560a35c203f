"""The paper's comparison: sensitivity of the boundary closures to particle disorder.

Esmaili Sikarudi & Nikseresht (2016) claim their method is less sensitive to particle disorder than
the equivalent 1D moving least squares (mls1d). This study runs esmaili, esmaili_corrected, mls1d,
ghost and lsq2 on the Robin slab (METHOD.md case 1, Bi = 1) and the Robin square (case 4, Bi = 1 on
the half-width) at three resolutions and disorder eps in {0, 0.1, 0.2} over 5 seeds, and prints the
max and L2 errors at t = 0.1 (mean and worst over seeds). With matplotlib installed it also writes
disorder_study.png.

Run: python examples/disorder_study.py [--quick]
"""
import sys

import numpy as np

import sphbc
from sphbc import analytic

CLOSURES = ["esmaili", "esmaili_corrected", "mls1d", "ghost", "lsq2"]
EPS = [0.0, 0.1, 0.2]
T_END = 0.1


def errors(dim, n, closure, eps, seed):
    """(max, L2) error at T_END of the Robin case in ``dim`` dimensions with n cells a side."""
    ps = sphbc.geometry.box([0.0] * dim, [1.0] * dim, 1.0 / n)
    if eps:
        ps = ps.perturbed(eps, seed=seed)
    if dim == 1:
        bc = {"xmin": sphbc.Neumann(q=0.0), "xmax": sphbc.Robin(h=1.0, T_inf=0.0)}
        exact = analytic.slab_robin(ps.x[:, 0], T_END, Bi=1.0)
    else:
        bc = {t: sphbc.Robin(h=2.0, T_inf=0.0) for t in ps.tag_names}
        exact = analytic.box_robin(ps.x, T_END, [0.0] * dim, [1.0] * dim, h=2.0)
    res = sphbc.solve(sphbc.HeatProblem(ps, initial=1.0, boundary=bc, closure=closure), T_END,
                      integrator="exponential")
    e = res.T[-1] - exact
    return np.abs(e).max(), np.sqrt(e**2 @ ps.volume / ps.volume.sum())


def study(quick=False):
    """Rows (dim, n, closure, eps, max mean, max worst, L2 mean, L2 worst)."""
    seeds = range(2 if quick else 5)
    resolutions = {1: (20, 40, 80), 2: (10, 20) if quick else (15, 30, 60)}
    rows = []
    for dim, ns in resolutions.items():
        for n in ns:
            for closure in CLOSURES:
                for eps in EPS:
                    runs = np.array([errors(dim, n, closure, eps, s) for s in (seeds if eps else [0])])
                    rows.append((dim, n, closure, eps, *runs[:, 0].mean(keepdims=True), runs[:, 0].max(),
                                 runs[:, 1].mean(), runs[:, 1].max()))
    return rows


def print_table(rows):
    print(f"{'dim':>3} {'n':>4} {'closure':<18} {'eps':>4} {'max mean':>10} {'max worst':>10} "
          f"{'L2 mean':>10} {'L2 worst':>10}")
    for dim, n, closure, eps, mx, mw, l2, l2w in rows:
        print(f"{dim:>3} {n:>4} {closure:<18} {eps:>4.1f} {mx:>10.3e} {mw:>10.3e} {l2:>10.3e} {l2w:>10.3e}")


def sensitivity(rows):
    """Worst max error with eps = 0.2 over the error with eps = 0, per (dim, n, closure)."""
    base = {(d, n, c): mw for d, n, c, e, _, mw, _, _ in rows if e == 0.0}
    return {(d, n, c): mw / base[(d, n, c)] for d, n, c, e, _, mw, _, _ in rows if e == 0.2}


def plot(rows, path="disorder_study.png"):
    try:
        import matplotlib
        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
    except ImportError:
        print("matplotlib is not installed: no plot (pip install matplotlib)")
        return None
    fig, axes = plt.subplots(1, 2, figsize=(10, 4), constrained_layout=True)
    for ax, dim in zip(axes, (1, 2)):
        for closure, color in zip(CLOSURES, plt.cm.tab10.colors):
            for eps, style in zip(EPS, ("-", "--", ":")):
                pts = [(1 / n, mw) for d, n, c, e, _, mw, _, _ in rows if d == dim and c == closure and e == eps]
                if pts:
                    x, y = zip(*pts)
                    ax.loglog(x, y, style, color=color, marker="o", ms=3,
                              label=f"{closure}" if eps == 0 else None)
        ax.set_title(f"{dim}D Robin, t = {T_END} (solid eps=0, dashed 0.1, dotted 0.2)", fontsize=9)
        ax.set_xlabel("dx")
        ax.set_ylabel("worst max error over seeds")
        ax.legend(fontsize=7)
    fig.savefig(path, dpi=120)
    plt.close(fig)
    print(f"wrote {path}")
    return path


def main(quick=False):
    rows = study(quick)
    print_table(rows)
    print("\nworst error with eps = 0.2 / error with eps = 0:")
    for (dim, n, closure), ratio in sensitivity(rows).items():
        print(f"  {dim}D n={n:<3} {closure:<18} {ratio:6.2f}")
    plot(rows)
    return rows


if __name__ == "__main__":
    main(quick="--quick" in sys.argv)

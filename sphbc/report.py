"""The report of a run, for a reviewer to check: one HTML page (NAME_report.html) with its figures beside it as
PNG files (NAME_report_*.png).

It shows the case text and the versions that ran it, the geometry with the materials coloured and the boundary
tags, the temperature field with isotherms (2D; the surface seen from two sides in 3D), heat-flux arrows, the heat
rates per tag and interface, the heat balance, the standards' quantities and, if asked, a resolution study. The
figures are written first and the page last, each under a temporary name renamed when complete, so that a page
never links a missing or half-written figure.
"""
import datetime
import html
import platform

import numpy as np
import scipy

from . import __version__, io

ARROWS = 24        # heat-flux arrows across the longer side of a 2D section
LEVELS = 12        # isotherms


def _plt():
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    return plt


def _triangulations(particles):
    """One Delaunay triangulation per material of a 2D set (a contact resistance makes T jump between them),
    without the triangles that bridge a hole or a notch (an edge longer than 3 times their particles' spacing)."""
    from matplotlib.tri import Triangulation
    out = []
    for material in np.unique(particles.material):
        index = np.flatnonzero(particles.material == material)
        if len(index) < 3:
            continue
        x = particles.x[index]
        tri = Triangulation(x[:, 0], x[:, 1])
        corners = x[tri.triangles]
        local = particles.spacing[index][tri.triangles].max(axis=1)
        tri.set_mask(np.linalg.norm(corners - np.roll(corners, 1, axis=1), axis=2).max(axis=1) > 3 * local)
        out.append((index, tri))
    return out


def _size(particles, width, panels=1):
    """A figure size (inches) of ``width`` for ``panels`` side by side that fits a 2D set's aspect ratio."""
    extent = np.ptp(particles.x, axis=0)
    aspect = extent[1] / max(extent[0], 1e-300)
    return width, float(np.clip(width / panels * aspect + 1.4, 2.6, 9.0))


def _categories(names):
    """Integer codes of ``names`` and the sorted distinct names."""
    labels, codes = np.unique(np.asarray(names, dtype=str), return_inverse=True)
    return codes, list(labels)


def geometry_figure(particles):
    """The particles coloured by material and the boundary particles by tag (a corner by its first; 2D: two panels;
    1D and 3D: the materials)."""
    plt = _plt()
    codes, labels = _categories(particles.material)
    if particles.dim == 3:
        n = len(labels)
        return io.surface_figure(particles, codes.astype(float), "materials", "material",
                                 dict(cmap=plt.get_cmap("tab20", n), vmin=-0.5, vmax=n - 0.5), ticks=labels)
    if particles.dim == 1:
        fig, ax = plt.subplots(figsize=(7, 2.2), constrained_layout=True)
        for k, label in enumerate(labels):
            x = particles.x[codes == k, 0]
            ax.plot(x, np.zeros_like(x), "o", ms=3, label=label)
        ax.set_yticks([])
        ax.set_xlabel("x (m)")
        ax.legend(fontsize=8, ncols=min(len(labels), 6))
        return fig
    x = particles.x
    fig, axes = plt.subplots(1, 2, figsize=_size(particles, 11, panels=2), constrained_layout=True)
    size = max(1.0, min(30.0, 2e4 / max(len(x), 1)))
    for k, label in enumerate(labels):
        axes[0].scatter(*x[codes == k].T, s=size, label=label, color=plt.get_cmap("tab20")(k % 20))
    b = particles.is_boundary
    tags, tag_labels = _categories([tag.split("+")[0] for tag in particles.tag[b]])    # a corner: its first tag
    for k, label in enumerate(tag_labels):
        axes[1].scatter(*x[b][tags == k].T, s=3 * size, label=label, color=plt.get_cmap("tab10")(k % 10))
    for ax, what in zip(axes, ("materials", "boundary tags")):
        ax.set_aspect("equal")
        ax.set_title(what, fontsize=10)
        ax.set_xlabel("x (m)")
        ax.set_ylabel("y (m)")
        ax.legend(fontsize=7, markerscale=2, loc="best")
    return fig


def temperature_figure(particles, T, unit, title):
    """T with isotherms (2D), as a line (1D), on the surface seen from two sides (3D)."""
    if particles.dim != 2:
        return io.field_figure(particles, T, title, f"T ({unit})")
    plt = _plt()
    fig, ax = plt.subplots(figsize=_size(particles, 8), constrained_layout=True)
    from matplotlib.colors import Normalize
    span = float(np.ptp(T))
    levels = np.linspace(T.min(), T.max(), 4 * LEVELS + 1) if span > 0 else T.min() + np.array([-0.5, 0.5])
    for index, tri in _triangulations(particles):
        ax.tricontourf(tri, T[index], levels=levels, cmap="inferno")
        if span > 0:
            isotherms = ax.tricontour(tri, T[index], levels=levels[::4], colors="0.85", linewidths=0.6)
            ax.clabel(isotherms, fontsize=6, fmt="%.3g")
    fig.colorbar(plt.cm.ScalarMappable(norm=Normalize(levels[0], levels[-1]), cmap="inferno"), ax=ax,
                 label=f"T ({unit})")
    ax.set_aspect("equal")
    ax.set_title(title, fontsize=10)
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    return fig


def flux_figure(particles, flux, title):
    """Heat-flux arrows: directions of -k grad T, coloured by its magnitude (log scale where it spans more than
    two decades), at the particles nearest a grid of :data:`ARROWS` points across the longer side."""
    from matplotlib.colors import LogNorm, Normalize
    from scipy.spatial import cKDTree
    plt = _plt()
    x, dim = particles.x, particles.dim
    lower, upper = x.min(axis=0), x.max(axis=0)
    step = max(np.ptp(x, axis=0).max() / ARROWS, particles.dx)
    grid = np.stack(np.meshgrid(*[np.arange(lo + step / 2, hi, step) for lo, hi in zip(lower, upper)],
                                indexing="ij"), axis=-1).reshape(-1, dim)
    distance, nearest = cKDTree(x).query(grid)
    chosen = np.unique(nearest[distance < step])
    q = flux[chosen]
    size = np.linalg.norm(q, axis=1)
    top = float(size.max(initial=0.0))
    keep = size > 1e-12 * max(top, 1e-300)
    if not keep.any():
        fig, ax = plt.subplots(figsize=(6, 2), constrained_layout=True)
        ax.text(0.5, 0.5, "no heat flows: the flux is 0 everywhere", ha="center", va="center")
        ax.set_axis_off()
        return fig
    chosen, q, size = chosen[keep], q[keep], size[keep]
    norm = LogNorm(size.min(), top) if top > 100 * size.min() else Normalize(0.0, top)
    unit = "W/m^2"
    if dim == 1:
        fig, ax = plt.subplots(figsize=(7, 3), constrained_layout=True)
        order = np.argsort(x[:, 0])
        ax.plot(x[order, 0], flux[order, 0], ".-")
        ax.set_xlabel("x (m)")
        ax.set_ylabel(f"heat flux ({unit})")
        ax.set_title(title, fontsize=10)
        return fig
    fig = plt.figure(figsize=(7.5, 5.5) if dim == 3 else _size(particles, 8), constrained_layout=True)
    ax = fig.add_subplot(projection="3d" if dim == 3 else None)
    direction, cmap = q / size[:, None], plt.get_cmap("viridis")
    if dim == 3:
        ax.quiver(*x[chosen].T, *direction.T, length=0.8 * step, colors=cmap(norm(size)))
        ax.set_box_aspect(np.ptp(x, axis=0) + 1e-12 * np.ptp(x).max())
    else:
        ax.quiver(*x[chosen].T, *direction.T, size, cmap=cmap, norm=norm, scale=1.25 / step, scale_units="xy",
                  angles="xy", width=0.003)
        ax.set_aspect("equal")
        ax.set_xlim(lower[0], upper[0])
        ax.set_ylim(lower[1], upper[1])
    fig.colorbar(plt.cm.ScalarMappable(norm=norm, cmap=cmap), ax=ax, label=f"|q| ({unit})", shrink=0.8)
    ax.set_title(title, fontsize=10)
    for axis in "xyz"[:dim]:
        getattr(ax, f"set_{axis}label")(f"{axis} (m)")
    return fig


def _table(header, rows):
    """An HTML table: ``header`` (names) and ``rows`` (values, escaped; floats with 6 significant figures)."""
    def cell(v):
        return f"{v:.6g}" if isinstance(v, (float, np.floating)) else html.escape(str(v))
    head = "".join(f"<th>{html.escape(h)}</th>" for h in header)
    body = "".join("<tr>" + "".join(f"<td>{cell(v)}</td>" for v in row) + "</tr>" for row in rows)
    return f"<table><thead><tr>{head}</tr></thead><tbody>{body}</tbody></table>"


STYLE = ("body{font-family:sans-serif;max-width:72em;margin:2em auto;padding:0 1em;color:#222}"
         "table{border-collapse:collapse;margin:0.5em 0 1.5em}td,th{border:1px solid #bbb;padding:0.2em 0.6em;"
         "text-align:right}th{background:#eee}td:first-child{text-align:left}img{max-width:100%}"
         "pre{background:#f6f6f6;padding:0.8em;overflow-x:auto}")


def write_report(folder, name, *, summary, particles, T, flux, unit, when, rates, balance, quantities=None,
                 study=None, case_text=""):
    """Write ``folder/NAME_report.html`` and its figures; returns the page's path.

    Parameters
    ----------
    summary : list of (str, value)
        What ran: the case, the particles, the method, the times.
    particles, T, flux
        The particle set, its final temperature (N,) and heat flux (N, dim).
    unit, when : str
        The temperature unit and the time the field is at ("steady state", "t = 10 s").
    rates : list of (str, float, str)
        Heat rate per tag and interface with its unit.
    balance : (str, list of (str, float))
        The heat balance's title and rows.
    quantities : list of (str, float, str), optional
        The standards' quantities.
    study : (header, rows), optional
        The resolution study's table.
    """
    plt = _plt()
    figures = [("geometry", "Geometry: materials and boundary tags", geometry_figure(particles)),
               ("temperature", f"Temperature, {when}", temperature_figure(particles, T, unit, f"{name}: T, {when}")),
               ("heat_flux", f"Heat flux, {when}", flux_figure(particles, flux, f"{name}: heat flux -k grad T, "
                                                                               f"{when}"))]
    images = []
    for key, caption, fig in figures:
        path = folder / f"{name}_report_{key}.png"
        with io.atomic(path) as tmp:
            fig.savefig(tmp, dpi=110, format="png")
        plt.close(fig)
        images.append((path.name, caption))
    versions = [("sphbc", __version__), ("Python", platform.python_version()), ("numpy", np.__version__),
                ("scipy", scipy.__version__),
                ("written", datetime.datetime.now().astimezone().isoformat("T", "seconds"))]
    parts = [f"<h1>{html.escape(name)}: sphbc report</h1>",
             "<h2>Run</h2>", _table(("", "value"), summary + versions)]
    for file, caption in images:
        parts.append(f"<h2>{html.escape(caption)}</h2><figure><img src=\"{html.escape(file)}\" "
                     f"alt=\"{html.escape(caption)}\"></figure>")
    parts += ["<h2>Heat rates (positive out of the body; an interface a|b: from a to b)</h2>",
              _table(("tag", "heat rate", "unit"), rates),
              "<h2>Heat balance</h2>", f"<p>{html.escape(balance[0])}</p>", _table(("term", "value"), balance[1])]
    if quantities:
        parts += ["<h2>Quantities (ISO 10211)</h2>", _table(("quantity", "value", "unit"), quantities)]
    if study:
        parts += ["<h2>Resolution study</h2>", _table(*study)]
    parts += ["<h2>Case file</h2>", f"<pre>{html.escape(case_text)}</pre>"]
    page = (f"<!DOCTYPE html>\n<html lang=\"en\"><head><meta charset=\"utf-8\"><title>{html.escape(name)}: sphbc "
            f"report</title><style>{STYLE}</style></head><body>\n" + "\n".join(parts) + "\n</body></html>\n")
    path = folder / f"{name}_report.html"
    with io.atomic(path) as tmp:
        tmp.write_text(page, encoding="utf-8")
    return path

"""Outputs a user can look at: VTU time series (.pvd) for ParaView, npz, probe CSV, PNG plots, checkpoints.

Every file is written to a temporary name in the same folder and renamed into place, so no output is
ever left half written. meshio (VTU) and matplotlib (PNG) are optional: ``missing_extras`` says what a
run would lack.
"""
import contextlib
import csv
import importlib.util
import json
import os
import pathlib
import tempfile
import xml.sax.saxutils

import numpy as np


def missing_extras(vtu=True, png=True):
    """Human-readable list of optional packages a run's outputs need but are not installed."""
    need = [("meshio", "VTU output", vtu), ("matplotlib", "PNG plots", png)]
    return [f"{name} ({what}; pip install {name})" for name, what, wanted in need
            if wanted and importlib.util.find_spec(name) is None]


def prepare_folder(folder):
    """Create the output ``folder`` if needed and check that files can be written there, before any computing."""
    folder = pathlib.Path(folder)
    if folder.exists() and not folder.is_dir():
        raise ValueError(f"the output folder {str(folder)!r} is a file; choose another folder with -o")
    try:
        folder.mkdir(parents=True, exist_ok=True)
        with tempfile.TemporaryFile(dir=folder):
            pass
    except OSError as exc:
        raise ValueError(f"cannot write to the output folder {str(folder)!r} ({exc.strerror}); choose another "
                         f"folder with -o, or set [output] folder in the case file") from None
    return folder


@contextlib.contextmanager
def atomic(path):
    """Yield a temporary path beside ``path``; rename it to ``path`` only if the block succeeds."""
    path = pathlib.Path(path)
    tmp = path.with_name(f".{path.stem}.tmp{os.getpid()}{path.suffix}")
    try:
        yield tmp
        os.replace(tmp, path)
    finally:
        if tmp.exists():
            tmp.unlink()


def _points3(x):
    return np.hstack([x, np.zeros((len(x), 3 - x.shape[1]))])


def write_vtu_series(folder, name, result, fields):
    """One VTU per output time (vertex cells, the given point fields: (n_out, N) scalars or (n_out, N, d)
    vectors, written with 3 components) and ``name.pvd`` indexing them.

    On several ranks (``result`` holds a rank's particles, ``fields`` theirs) every rank writes its piece
    ``name_k_rank.vtu`` of each time and rank 0 the ``name_k.pvtu`` joining them and the .pvd (collective)."""
    import meshio
    folder = pathlib.Path(folder)
    ps, comm = result.particles, result.comm
    index = np.arange(ps.n) if result.index is None else result.index
    x = _points3(ps.x[index])
    cells = [("vertex", np.arange(len(index)).reshape(-1, 1))]
    entries = []
    for k, label in enumerate(time_labels(result.times)):
        data = {"T": result.T[k], "volume": ps.volume[index], "boundary": ps.is_boundary[index].astype(np.int8)}
        data.update({key: value[k] if value[k].ndim == 1 else _points3(value[k]) for key, value in fields.items()})
        file = f"{name}_{k:04d}.vtu" if comm.size == 1 else f"{name}_{k:04d}_{comm.rank}.vtu"
        with atomic(folder / file) as tmp:
            meshio.write_points_cells(tmp, x, cells, point_data=data, file_format="vtu")
        if comm.size > 1:
            file = f"{name}_{k:04d}.pvtu"
            if comm.rank == 0:
                with atomic(folder / file) as tmp:
                    tmp.write_text(_pvtu([f"{name}_{k:04d}_{r}.vtu" for r in range(comm.size)], data))
        entries.append(f'    <DataSet timestep="{label}" group="" part="0" '
                       f'file={xml.sax.saxutils.quoteattr(file)}/>')
    if comm.size > 1:
        comm.barrier()
        if comm.rank != 0:
            return folder / f"{name}.pvd"
    with atomic(folder / f"{name}.pvd") as tmp:
        tmp.write_text('<?xml version="1.0"?>\n<VTKFile type="Collection" version="0.1">\n  <Collection>\n'
                       + "\n".join(entries) + "\n  </Collection>\n</VTKFile>\n")
    return folder / f"{name}.pvd"


def time_labels(times):
    """The output times as the shortest decimals within 1e-9 of the smallest gap between them (of the time itself
    for a single one): float noise such as 0.020000000000000004 is written 0.02."""
    times = np.asarray(times, dtype=float)
    gap = np.diff(times).min() if len(times) > 1 else max(abs(times[0]), 1e-300)

    def label(t):
        return next(text for digits in range(1, 18) for text in [f"{t:.{digits}g}"]
                    if abs(float(text) - t) <= 1e-9 * gap or digits == 17)

    return [label(float(t)) for t in times]


VTK_TYPES = {"float64": "Float64", "int8": "Int8"}


def _pvtu(pieces, data):
    """A .pvtu file joining the VTU ``pieces`` with the point ``data`` (name -> array, as written)."""
    arrays = "\n".join(f'      <PDataArray type="{VTK_TYPES[np.asarray(v).dtype.name]}" Name="{key}" '
                       f'NumberOfComponents="{1 if np.ndim(v) == 1 else np.shape(v)[1]}"/>' for key, v in data.items())
    sources = "\n".join(f"    <Piece Source={xml.sax.saxutils.quoteattr(p)}/>" for p in pieces)
    return ('<?xml version="1.0"?>\n<VTKFile type="PUnstructuredGrid" version="0.1" byte_order="LittleEndian">\n'
            '  <PUnstructuredGrid GhostLevel="0">\n    <PPointData>\n' + arrays + '\n    </PPointData>\n'
            '    <PPoints>\n      <PDataArray type="Float64" NumberOfComponents="3"/>\n    </PPoints>\n'
            + sources + "\n  </PUnstructuredGrid>\n</VTKFile>\n")


def rank_path(path, comm):
    """A rank's own file of ``path`` in a run on several ranks (``name.rank2-of-3.npz``); ``path`` itself
    in a serial run (``comm.size`` 1)."""
    path = pathlib.Path(path)
    return path if comm.size == 1 else path.with_name(f"{path.stem}.rank{comm.rank}-of-{comm.size}{path.suffix}")


def write_npz(path, result, metadata, fields):
    """Compressed npz: the particles (x, volume, boundary, normal, tag, dx and the face table face_particle,
    face_tag, face_normal, face_area), times, T, extra fields, and ``metadata`` as JSON. It reads back as particles."""
    ps = result.particles
    with atomic(path) as tmp:
        with open(tmp, "wb") as f:
            np.savez_compressed(f, x=ps.x, volume=ps.volume, boundary=ps.is_boundary, normal=ps.normal,
                                tag=ps.tag.astype(str), dx=ps.dx, face_particle=ps.face_particle,
                                face_tag=ps.face_tag.astype(str), face_normal=ps.face_normal, face_area=ps.face_area,
                                times=result.times,
                                T=result.T, metadata=json.dumps(metadata), **fields)
    return path


def write_probes(path, probes, times, values, tags, rates):
    """CSV with a column t, one column a probe (headed by the probe's position, the temperature of the particle
    nearest to it) and one column a boundary tag (heat rate out through it)."""
    with atomic(path) as tmp:
        with open(tmp, "w", newline="") as f:
            out = csv.writer(f)
            out.writerow(["t"] + [f"T({', '.join(f'{c:g}' for c in p)})" for p in probes]
                         + [f"heat_rate({tag})" for tag in tags])
            for t, row, rate in zip(times, values, rates):
                out.writerow([repr(float(t))] + [repr(float(v)) for v in (*row, *rate)])
    return path


def plot_field(path, particles, values, title, label, signed=False):
    """PNG of a particle field (see :func:`field_figure`)."""
    import matplotlib.pyplot as plt
    fig = field_figure(particles, values, title, label, signed)
    with atomic(path) as tmp:
        fig.savefig(tmp, dpi=110, format="png")
    plt.close(fig)
    return path


def field_figure(particles, values, title, label, signed=False):
    """Figure of a particle field: a line in 1D, coloured markers in 2D, in 3D the boundary particles (the
    surface) seen from two opposite directions, which the panel titles name.

    The colours span the whole field (every particle); ``signed`` fields (errors) take a diverging colour map
    centred at 0. ``label`` names the colour bar (with its unit).
    """
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.ticker import MaxNLocator
    x = particles.x
    if particles.dim == 3:
        return surface_figure(particles, values, title, label, _colours(values, signed))
    fig, ax = plt.subplots(figsize=(6, 4.5), constrained_layout=True)
    if particles.dim == 1:
        order = np.argsort(x[:, 0])
        ax.plot(x[order, 0], values[order], ".-")
        ax.set_xlabel("x (m)")
        ax.set_ylabel(label)
    else:
        size = max(2.0, min(40.0, 2e4 / max(len(x), 1)))
        sc = ax.scatter(x[:, 0], x[:, 1], c=values, s=size, **_colours(values, signed))
        fig.colorbar(sc, ax=ax, label=label)
        ax.set_aspect("equal")
        ax.set_xlabel("x (m)")
        ax.set_ylabel("y (m)")
    ax.xaxis.set_major_locator(MaxNLocator(5))            # room for labels such as -0.75 on narrow axes
    ax.set_title(title, fontsize=10)
    return fig


def _colours(values, signed):
    """Colour map and range of a field: all of it, or symmetric about 0 for a ``signed`` one."""
    if signed:
        extent = float(np.abs(values).max(initial=0.0)) or 1.0
        return dict(cmap="RdBu_r", vmin=-extent, vmax=extent)
    return dict(cmap="inferno", vmin=float(np.min(values)), vmax=float(np.max(values)))


VIEWS = ((25.0, -60.0), (-25.0, 120.0))      # (elevation, azimuth) in degrees: two opposite directions


def surface_figure(particles, values, title, label, colours, ticks=None):
    """The boundary particles of a 3D set coloured by ``values``, seen from the two :data:`VIEWS`; ``ticks`` name
    the integer values of a categorical field (materials) on the colour bar."""
    import matplotlib.pyplot as plt
    from matplotlib.ticker import MaxNLocator
    b = particles.is_boundary
    x, v = particles.x[b], values[b]
    size = max(1.0, min(30.0, 3e4 / max(len(x), 1)))
    fig = plt.figure(figsize=(10, 4.8), constrained_layout=True)
    for k, (elevation, azimuth) in enumerate(VIEWS):
        ax = fig.add_subplot(1, 2, k + 1, projection="3d")
        sc = ax.scatter(x[:, 0], x[:, 1], x[:, 2], c=v, s=size, depthshade=False, **colours)
        ax.view_init(elev=elevation, azim=azimuth)
        ax.set_box_aspect(np.ptp(particles.x, axis=0) + 1e-12 * np.ptp(particles.x).max())
        for axis, name in zip((ax.xaxis, ax.yaxis, ax.zaxis), "xyz"):
            axis.set_major_locator(MaxNLocator(4))
            axis.set_label_text(f"{name} (m)")
        ax.set_title(f"surface seen from {_direction(elevation, azimuth)}", fontsize=9)
    bar = fig.colorbar(sc, ax=fig.axes, label=label, shrink=0.8)
    if ticks is not None:
        bar.set_ticks(range(len(ticks)), labels=ticks)
    fig.suptitle(title, fontsize=10)
    return fig


def _direction(elevation, azimuth):
    """The side a view looks from, as signed axes ("+x -y +z")."""
    e, a = np.radians(elevation), np.radians(azimuth)
    eye = (np.cos(e) * np.cos(a), np.cos(e) * np.sin(a), np.sin(e))
    return " ".join(f"{'+' if c > 0 else '-'}{axis}" for c, axis in zip(eye, "xyz") if abs(c) > 1e-9)


def write_checkpoint(path, state, fingerprint):
    """The run state (a dict of arrays) and the case fingerprint, atomically."""
    with atomic(path) as tmp:
        with open(tmp, "wb") as f:
            np.savez(f, fingerprint=fingerprint, **state)
    return path


def read_checkpoint(path, fingerprint):
    """The state saved by :func:`write_checkpoint`; ValueError if it belongs to another case."""
    path = pathlib.Path(path)
    if not path.is_file():
        written = sorted(p.name for p in path.parent.glob(f"{path.stem.split('.rank')[0]}*{path.suffix}"))
        raise ValueError(f"--restart: no checkpoint file {str(path)!r}" + (f"; there are {written} (a run on "
                         f"several ranks continues on as many)" if written else ""))
    try:
        with np.load(path, allow_pickle=False) as data:
            state = {k: data[k] for k in data.files}
    except (OSError, ValueError) as exc:
        raise ValueError(f"--restart: {path} is not a sphbc checkpoint ({exc})") from None
    if str(state.pop("fingerprint", "")) != fingerprint:
        raise ValueError(f"--restart: {path} was written by a different case; restart with the case it came from")
    return state

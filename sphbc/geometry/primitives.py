"""Particle layouts with boundary particles on the boundary (METHOD.md section 2).

Lattices for lines and boxes; body-conforming rings (disc, annulus) and shells (ball) with exact
cell volumes for curved boundaries, so that no interior particle crowds the wall.
"""
import math

import numpy as np

from ..messages import plain
from ..particles import ParticleSet
from .units import check_count

_AXES = "xyz"


def _count(length, dx, name):
    if not (np.isfinite(dx) and dx > 0):
        raise ValueError(f"dx={plain(dx)} must be a positive finite spacing")
    if not (np.isfinite(length) and length > 0):
        raise ValueError(f"{name} must give a positive finite extent; got {plain(length)}")
    n = int(round(length / dx))
    if n < 2:
        raise ValueError(f"dx={plain(dx)} leaves fewer than 2 cells across {name}={plain(length)}; "
                         f"use dx <= {plain(length / 2)}")
    return n


def line(x0, x1, dx, material=None):
    """Particles on [x0, x1] with spacing close to dx; boundary particles tagged "xmin" and "xmax"."""
    return box([x0], [x1], dx, material)


def box(lower, upper, dx, material=None):
    """Lattice on the box [lower, upper] (1D, 2D or 3D) with particles on every face.

    Tags "xmin", "xmax", "ymin", ... ; edge and corner particles lie on all their faces, with the
    normalised sum of the face normals and the truncated volume share (dx^d / 2 per face).
    """
    lower, upper = np.atleast_1d(np.asarray(lower, float)), np.atleast_1d(np.asarray(upper, float))
    if lower.shape != upper.shape or lower.size not in (1, 2, 3):
        raise ValueError(f"lower and upper must be sequences of equal length 1..3; got {lower} and {upper}")
    counts = [_count(u - lo, dx, f"upper[{a}] - lower[{a}]") for a, (lo, u) in enumerate(zip(lower, upper))]
    check_count(np.prod(upper - lower), len(counts), dx, f"the box from {plain(lower)} to {plain(upper)}")
    axes = [np.linspace(lo, u, n + 1) for lo, u, n in zip(lower, upper, counts)]
    index = np.stack([g.ravel() for g in np.meshgrid(*[np.arange(n + 1) for n in counts], indexing="ij")], axis=1)
    x = np.stack([axes[a][index[:, a]] for a in range(len(counts))], axis=1)
    spacing = (upper - lower) / counts
    volume = np.full(len(x), np.prod(spacing))
    end = (index == 0) | (index == np.array(counts))
    share = np.where(end, 0.5, 1.0) * spacing               # the length along each axis a particle stands for
    particle, tag, normal, area = [], [], [], []
    for a, n in enumerate(counts):
        for side, at in ((-1.0, 0), (1.0, n)):
            on = np.flatnonzero(index[:, a] == at)
            volume[on] *= 0.5
            e = np.zeros(len(counts))
            e[a] = side
            particle.append(on)
            area.append(np.prod(np.delete(share[on], a, axis=1), axis=1))
            tag += [_AXES[a] + ("min" if side < 0 else "max")] * len(on)
            normal.append(np.broadcast_to(e, (len(on), len(counts))))
    particle = np.concatenate(particle)
    boundary = np.zeros(len(x), bool)
    boundary[particle] = True
    return ParticleSet(x, volume, boundary, dx=float(spacing.max()), material=material,
                       faces=(particle, tag, np.concatenate(normal), np.concatenate(area)))


def _ring(center, radius, count, shift):
    theta = 2 * math.pi * (np.arange(count) + shift) / count
    unit = np.stack([np.cos(theta), np.sin(theta)], axis=1)
    return center + radius * unit, unit


def _curved(center, radii, widths, boundary_sides, points, tags, centre_volume):
    """Assemble rings/shells: radii[k] with cell widths (inner, outer); boundary_sides[k] = +1 outer, -1 inner, 0.

    The particles of a boundary ring (shell) share its length 2 pi r (area 4 pi r^2) equally."""
    xs, vols, particle, tag, normal, area = [], [], [], [], [], []
    offset = 0
    for k, (r, (w_in, w_out), side, name) in enumerate(zip(radii, widths, boundary_sides, tags)):
        x, unit, cell_volume = points(r, w_in, w_out, k)
        xs.append(x)
        vols.append(np.full(len(x), cell_volume))
        if side:
            particle.append(np.arange(offset, offset + len(x)))
            tag += [name] * len(x)
            normal.append(side * unit)
            area.append(np.full(len(x), (2 * math.pi * r if x.shape[1] == 2 else 4 * math.pi * r**2) / len(x)))
        offset += len(x)
    if centre_volume:
        xs.append(center[None, :])
        vols.append([centre_volume])
    x = np.concatenate(xs)
    particle = np.concatenate(particle)
    boundary = np.zeros(len(x), bool)
    boundary[particle] = True
    return x, np.concatenate(vols), boundary, (particle, tag, np.concatenate(normal), np.concatenate(area))


def _disc_rings(center, r_in, r_out, dx, inner_boundary):
    center = np.asarray(center, float)
    if center.shape != (2,):
        raise ValueError(f"center must be a point in 2D; got {center}")
    m = _count(r_out - r_in, dx, "the radial extent")
    check_count(math.pi * (r_out**2 - r_in**2), 2, dx,
                f"the {'annulus' if inner_boundary else 'disc'} of radius {plain(r_out)}")
    dr = (r_out - r_in) / m
    radii = r_out - dr * np.arange(m + (1 if inner_boundary else 0))
    widths = [(dr / 2, 0.0)] + [(dr / 2, dr / 2)] * (len(radii) - 1)
    if inner_boundary:
        widths[-1] = (0.0, dr / 2)
    sides = [1] + [0] * (len(radii) - 1)
    if inner_boundary:
        sides[-1] = -1
    tags = ["outer"] + [""] * (len(radii) - 2) + (["inner"] if inner_boundary else [""])

    def points(r, w_in, w_out, k):
        count = max(6, int(round(2 * math.pi * r / dr)))
        x, unit = _ring(center, r, count, 0.5 * (k % 2))
        return x, unit, math.pi * ((r + w_out) ** 2 - (r - w_in) ** 2) / count

    centre = 0.0 if inner_boundary else math.pi * (dr / 2) ** 2
    return _curved(center, radii, widths, sides, points, tags, centre), dr


def disc(center, radius, dx, material=None):
    """Disc of concentric rings spaced ~dx (odd rings rotated by half a spacing); boundary tag "outer"."""
    (x, vol, boundary, faces), dr = _disc_rings(center, 0.0, radius, dx, inner_boundary=False)
    return ParticleSet(x, vol, boundary, dx=dr, faces=faces, material=material)


def annulus(center, r_inner, r_outer, dx, material=None):
    """Annulus r_inner <= |x - center| <= r_outer of rings; boundary tags "inner" and "outer"."""
    if not (0 < r_inner < r_outer):
        raise ValueError(f"need 0 < r_inner < r_outer; got r_inner={plain(r_inner)}, r_outer={plain(r_outer)}")
    (x, vol, boundary, faces), dr = _disc_rings(center, r_inner, r_outer, dx, inner_boundary=True)
    return ParticleSet(x, vol, boundary, dx=dr, faces=faces, material=material)


def _sphere(count, turn):
    """Fibonacci points on the unit sphere, rotated about z by ``turn``."""
    i = np.arange(count) + 0.5
    z = 1 - 2 * i / count
    rho = np.sqrt(1 - z**2)
    phi = math.pi * (3 - math.sqrt(5)) * i + turn
    return np.stack([rho * np.cos(phi), rho * np.sin(phi), z], axis=1)


def ball(center, radius, dx, material=None):
    """Ball of concentric Fibonacci shells spaced ~dx with exact shell-cell volumes; boundary tag "outer"."""
    center = np.asarray(center, float)
    if center.shape != (3,):
        raise ValueError(f"center must be a point in 3D; got {center}")
    m = _count(radius, dx, "radius")
    check_count(4 / 3 * math.pi * radius**3, 3, dx, f"the ball of radius {plain(radius)}")
    dr = radius / m
    radii = radius - dr * np.arange(m)
    widths = [(dr / 2, 0.0)] + [(dr / 2, dr / 2)] * (m - 1)

    def points(r, w_in, w_out, k):
        count = max(12, int(round(4 * math.pi * r**2 / dr**2)))
        unit = _sphere(count, 2.399963 * k)
        return center + r * unit, unit, 4 / 3 * math.pi * ((r + w_out) ** 3 - (r - w_in) ** 3) / count

    x, vol, boundary, faces = _curved(center, radii, widths, [1] + [0] * (m - 1), points,
                                      ["outer"] + [""] * (m - 1), 4 / 3 * math.pi * (dr / 2) ** 3)
    return ParticleSet(x, vol, boundary, dx=dr, faces=faces, material=material)

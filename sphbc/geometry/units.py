"""Lengths in SI: sphbc works in metres (and seconds, kelvin, watts), so a shape drawn in another unit of
length is scaled to metres when it is read; and a guard on the number of particles a shape would make."""
from ..messages import plain

METRES_PER = {"m": 1.0, "dm": 0.1, "cm": 0.01, "mm": 1e-3, "um": 1e-6, "in": 0.0254, "ft": 0.3048}
MAX_PARTICLES = 2e7         # beyond this a set does not fit a workstation's memory with its operator


def metres_per(unit):
    """Metres in one ``unit`` ("m", "dm", "cm", "mm", "um", "in", "ft"); e.g. ``metres_per("mm") == 1e-3``."""
    if not isinstance(unit, str) or unit not in METRES_PER:
        raise ValueError(f"unit={plain(unit)} is not a unit of length sphbc knows; use one of "
                         f"{', '.join(METRES_PER)}")
    return METRES_PER[unit]


def check_count(measure, dim, dx, what):
    """Refuse a shape of ``measure`` (its length, area or volume in ``dim`` dimensions) whose particles at
    spacing dx, about measure / dx^dim, would be more than :data:`MAX_PARTICLES`; called before any
    allocation. ``what`` names the shape in the message."""
    estimate = float(measure) / dx**dim
    if not estimate <= MAX_PARTICLES:
        larger = dx * (estimate / MAX_PARTICLES) ** (1 / dim)
        raise ValueError(f"{what} would make about {estimate:.3g} particles at dx={plain(dx)}, more than "
                         f"{MAX_PARTICLES:.0e} (a set this large does not fit in memory): use dx >= {larger:.3g}, "
                         f"or check the unit of length: sphbc works in metres, so a shape drawn in mm must be "
                         f"scaled by 1e-3 (from_mesh(..., unit=\"mm\")) and dx given in metres")
    return estimate

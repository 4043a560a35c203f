"""TOML case files: geometry, material, initial field, source, conditions per tag, numerics, time, output.

A case names what its run uses: nothing defaults unseen (a transient needs the conductivity, density, heat
capacity and ``initial``; a steady one, ``[time] steady = true``, the conductivity). Values are in SI units; a
mesh drawn in another unit of length says so (``[geometry] unit = "mm"``).

Values may be numbers or expressions of x, y, z and t (``"1 + 0.5*sin(pi*x)"``), parsed into a
whitelisted syntax tree (numbers, those names, arithmetic, comparisons and a few numpy functions),
never evaluated with bare ``eval``. Every error names the offending key; typos get a suggestion.
See ``examples/*.toml``.

The modules: ``schema`` (reading the TOML, the checks of single values), ``geometry`` (the particles of
[geometry]), ``physics`` (materials, source, conditions, interfaces, reference) and ``loader`` (:class:`Case`).
"""
from .geometry import (GEOMETRY_KEYS, GEOMETRY_OPTIONS, PARTS, build_bodies, build_particles, load_cloud,
                       load_particles)
from .loader import Case
from .physics import BUILT_IN_CONDITIONS, PROPERTIES, build_condition
from .schema import SECTIONS, CaseError, expression, read

__all__ = ["BUILT_IN_CONDITIONS", "GEOMETRY_KEYS", "GEOMETRY_OPTIONS", "PARTS", "PROPERTIES", "SECTIONS", "Case",
           "CaseError", "build_bodies", "build_condition", "build_particles", "expression", "load_cloud",
           "load_particles", "read"]

"""The optional packages of the geometry extra (shapely, trimesh, meshio), imported on first use."""
import importlib


class Extra:
    """A module imported when first used; if it is missing, the ImportError says how to install it."""

    def __init__(self, name):
        self._name, self._module = name, None

    def __getattr__(self, attr):
        if self._module is None:
            try:
                self._module = importlib.import_module(self._name)
            except ImportError:
                raise ImportError(f"this shape needs {self._name}, which is not installed: "
                                  f'pip install "sphbc[geometry]"') from None
        return getattr(self._module, attr)


shapely = Extra("shapely")
trimesh = Extra("trimesh")
meshio = Extra("meshio")

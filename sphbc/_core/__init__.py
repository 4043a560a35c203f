"""Compiled hot loops of sphbc (private; use the public Python layer)."""
import pathlib

try:
    from . import _cells, _kernels, _sums, _voronoi      # noqa: F401  (built by setup.py)
except ImportError:
    _source = pathlib.Path(__file__).resolve().parents[1]
    raise ImportError(
        f"sphbc's compiled core is not built in {_source}. This happens when Python imports sphbc from its "
        f"source folder (for example `python -m sphbc` run there), which hides the installed package. Run from "
        f"another folder, or build the core in place: python -m pip install -e . (or python setup.py build_ext "
        f"--inplace)") from None

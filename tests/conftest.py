import os
import pathlib
import sys

import pytest

# OpenMP threads that wait sleep instead of spinning: on a machine whose cores are busy with other work the
# spinning threads of the compiled core took 1.6-2.3x the wall time of sleeping ones (tests/test_operators.py).
# Read when the OpenMP runtime loads, so before the first import of sphbc.
os.environ.setdefault("OMP_WAIT_POLICY", "PASSIVE")
# pytest-xdist runs one worker per CPU: each takes its share of the CPUs for the compiled loops and BLAS, so that
# the workers do not oversubscribe the machine (tests that ask for threads explicitly still get them)
if "PYTEST_XDIST_WORKER_COUNT" in os.environ:
    share = str(max(1, len(os.sched_getaffinity(0)) // int(os.environ["PYTEST_XDIST_WORKER_COUNT"])))
    for name in ("SPHBC_NUM_THREADS", "OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS"):
        os.environ.setdefault(name, share)
FAKE = pathlib.Path(__file__).parent / "fake_plugin"
sys.path.insert(0, str(pathlib.Path(__file__).parent))      # shared helpers (manufactured.py) for the test modules


@pytest.fixture
def fake_plugin(monkeypatch):
    """Put a fake third-party distribution with sphbc entry points on sys.path."""
    monkeypatch.syspath_prepend(str(FAKE))
    yield
    sys.modules.pop("sphbc_fake_plugin", None)
    from sphbc import registry
    for kind, name in (("kernel", "fake_gaussian"), ("boundary_condition", "fake_fixed_flux")):
        registry._registry[kind].pop(name, None)

import pathlib
import sys

import pytest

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

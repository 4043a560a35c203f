"""The Python code in README.md runs as written, and again (a re-run notebook cell must work too).

The blocks run once per module (``readme``): a run of every block takes 10-20 s, and the tests below
read its namespace. The default suite re-runs the blocks that register plug-ins (a second run finds their
names taken); the slow suite re-runs every block.
"""
import pathlib
import re

import numpy as np
import pytest
from scipy import integrate

import sphbc

README = pathlib.Path(__file__).resolve().parents[1] / "README.md"
BLOCKS = re.findall(r"```python\n(.*?)```", README.read_text(), flags=re.S)
PLUGIN_BLOCKS = [block for block in BLOCKS if "@sphbc.register" in block]
pytestmark = pytest.mark.filterwarnings("ignore:kernel .lucy. has no C fast path")


def run(blocks, namespace):
    for block in blocks:
        exec(compile(block, str(README), "exec"), namespace)
    return namespace


@pytest.fixture(scope="module")
def readme():
    """The namespace of one run of every block, in order, as a reader runs them."""
    return run(BLOCKS, {})


def check(namespace):
    res = namespace["res"]
    assert res.T.shape == (2, namespace["ps"].n) and np.isfinite(res.T).all()
    bc = namespace["LinearisedRadiation"](h_r=2.0, T_env=300.0)
    assert bc.coefficients(np.zeros((1, 2)), 0.0, 1.0, np.zeros(1, int)) == (2.0, 1.0, 600.0)
    assert namespace["lucy_error"] < 3e-3                     # the kernel plug-in solves the Robin slab


def test_readme_python_blocks_run(readme):
    assert len(BLOCKS) >= 2 and len(PLUGIN_BLOCKS) >= 2
    check(readme)
    check(run(PLUGIN_BLOCKS, dict(readme)))                   # re-registering the plug-ins works


@pytest.mark.slow
def test_readme_python_blocks_run_twice(readme):
    check(run(BLOCKS, {}))


@pytest.mark.parametrize("dim", [1, 2, 3])
def test_readme_kernel_plugin_is_normalised(readme, dim):
    """Its sigma makes W integrate to 1 (quadrature over the support), and dw_dq is the derivative of w."""
    kernel = sphbc.get("kernel", "lucy", dim=dim)
    surface = {1: 2.0, 2: 2 * np.pi, 3: 4 * np.pi}[dim]
    total = integrate.quad(lambda r: surface * r ** (dim - 1) * kernel.W(r, 0.7), 0, 2 * 0.7)[0]
    assert total == pytest.approx(1.0, abs=1e-10)
    q = np.linspace(0.01, 1.99, 50)
    assert np.allclose(kernel.dw_dq(q), (kernel.w(q + 1e-6) - kernel.w(q - 1e-6)) / 2e-6, atol=1e-8)

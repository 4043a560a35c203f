"""The Python code in README.md runs as written (twice: a re-run notebook cell must work too)."""
import pathlib
import re

import numpy as np
import pytest
from scipy import integrate

import sphbc

README = pathlib.Path(__file__).resolve().parents[1] / "README.md"
BLOCKS = re.findall(r"```python\n(.*?)```", README.read_text(), flags=re.S)


@pytest.mark.filterwarnings("ignore:kernel .lucy. has no C fast path")
def test_readme_python_blocks_run():
    assert len(BLOCKS) >= 2
    for _ in range(2):
        namespace = {}
        for block in BLOCKS:
            exec(compile(block, str(README), "exec"), namespace)
    res = namespace["res"]
    assert res.T.shape == (2, namespace["ps"].n) and np.isfinite(res.T).all()
    bc = namespace["LinearisedRadiation"](h_r=2.0, T_env=300.0)
    assert bc.coefficients(np.zeros((1, 2)), 0.0, 1.0, np.zeros(1, int)) == (2.0, 1.0, 600.0)
    assert namespace["lucy_error"] < 3e-3                     # the kernel plug-in solves the Robin slab


@pytest.mark.parametrize("dim", [1, 2, 3])
@pytest.mark.filterwarnings("ignore:kernel .lucy. has no C fast path")
def test_readme_kernel_plugin_is_normalised(dim):
    """Its sigma makes W integrate to 1 (quadrature over the support), and dw_dq is the derivative of w."""
    namespace = {}
    for block in BLOCKS:
        exec(compile(block, str(README), "exec"), namespace)
    kernel = sphbc.get("kernel", "lucy", dim=dim)
    surface = {1: 2.0, 2: 2 * np.pi, 3: 4 * np.pi}[dim]
    total = integrate.quad(lambda r: surface * r ** (dim - 1) * kernel.W(r, 0.7), 0, 2 * 0.7)[0]
    assert total == pytest.approx(1.0, abs=1e-10)
    q = np.linspace(0.01, 1.99, 50)
    assert np.allclose(kernel.dw_dq(q), (kernel.w(q + 1e-6) - kernel.w(q - 1e-6)) / 2e-6, atol=1e-8)

"""The Python code in README.md runs as written (twice: a re-run notebook cell must work too)."""
import pathlib
import re

import numpy as np

README = pathlib.Path(__file__).resolve().parents[1] / "README.md"
BLOCKS = re.findall(r"```python\n(.*?)```", README.read_text(), flags=re.S)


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

"""The serial build (SPHBC_NO_OPENMP=1) gives the same results as the installed OpenMP build."""
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[1]

PROBE = """
import sys
import numpy as np
import sphbc
from sphbc._core import _cells
rng = np.random.default_rng(5)
out = {}
for dim in (1, 2, 3):
    x = rng.random((3000, dim))
    indptr, indices = sphbc.find_neighbours(x, 0.6 / 3000 ** (1 / dim) * 2.4, n_threads=1)
    ps = sphbc.geometry.box([0.0] * dim, [1.0] * dim, {1: 0.01, 2: 0.05, 3: 0.125}[dim]).perturbed(0.2, seed=1)
    lap = sphbc.laplacian(ps, np.sin(ps.x).sum(axis=1), n_threads=1)
    out.update({f"indptr{dim}": indptr, f"indices{dim}": indices, f"lap{dim}": lap})
out["openmp"] = np.array(_cells.__file__)
np.savez(sys.argv[1], **out)
"""


def probe(tmp_path, name, env=None):
    target = tmp_path / f"{name}.npz"
    subprocess.run([sys.executable, "-c", PROBE, str(target)], check=True, env=env, cwd=tmp_path)
    return np.load(target)


@pytest.mark.slow
@pytest.mark.timeout(1800)                   # compiles the core from a copy of the sources
def test_serial_build_matches_openmp_build(tmp_path):
    source = tmp_path / "source"
    files = subprocess.run(["git", "ls-files"], cwd=ROOT, capture_output=True, text=True, check=True).stdout.split()
    for name in files:
        (source / name).parent.mkdir(parents=True, exist_ok=True)
        (source / name).write_bytes((ROOT / name).read_bytes())
    serial = tmp_path / "serial"
    env = dict(os.environ, SPHBC_NO_OPENMP="1")
    subprocess.run([sys.executable, "-m", "pip", "install", "-q", "--no-deps", "--no-build-isolation",
                    "--target", str(serial), str(source)], check=True, env=env)
    built = [path for path in (serial / "sphbc" / "_core").iterdir() if path.suffix in (".so", ".pyd")]
    assert built, "the serial build produced no extension modules"
    assert not any(b"GOMP_parallel" in path.read_bytes() for path in built), "the serial build links OpenMP"
    parallel = probe(tmp_path, "parallel")
    alone = probe(tmp_path, "serial", env=dict(os.environ, PYTHONPATH=str(serial)))
    assert str(alone["openmp"]).startswith(str(serial)) and not str(parallel["openmp"]).startswith(str(serial))
    for key in parallel.files:
        if key != "openmp":
            assert np.array_equal(parallel[key], alone[key]), key

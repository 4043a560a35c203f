"""Build the Cython core: one set of directives, OpenMP when the compiler has it.

Environment switches: ``SPHBC_DEBUG=1`` turns bounds checking on, ``SPHBC_NO_OPENMP=1``
builds the serial variant (same results, one thread).
"""
import glob
import os
import subprocess
import sys
import sysconfig
import tempfile

import numpy as np
from Cython.Build import cythonize
from setuptools import Extension, setup

DEBUG = os.environ.get("SPHBC_DEBUG") == "1"
DIRECTIVES = dict(language_level=3, boundscheck=DEBUG, wraparound=DEBUG,
                  initializedcheck=DEBUG, cdivision=True)


def openmp_flag():
    """Return the OpenMP flag if a test program compiles and links with it, else None."""
    if os.environ.get("SPHBC_NO_OPENMP") == "1" or sys.platform == "win32":
        return None
    cc = os.environ.get("CC") or sysconfig.get_config_var("CC") or "cc"
    with tempfile.TemporaryDirectory() as tmp:
        src = os.path.join(tmp, "omp.c")
        with open(src, "w") as f:
            f.write("#include <omp.h>\nint main(void){return omp_get_max_threads() < 1;}\n")
        cmd = cc.split() + ["-fopenmp", src, "-o", os.path.join(tmp, "omp")]
        ok = subprocess.run(cmd, capture_output=True).returncode == 0
    return "-fopenmp" if ok else None


omp = openmp_flag()
flags = [omp] if omp else []
extensions = [
    Extension(
        "sphbc._core." + os.path.splitext(os.path.basename(path))[0],
        [path],
        include_dirs=[np.get_include()],
        define_macros=[("NPY_NO_DEPRECATED_API", "NPY_1_7_API_VERSION")],
        extra_compile_args=["-O3"] + flags,
        extra_link_args=flags,
    )
    for path in sorted(glob.glob("sphbc/_core/*.pyx"))
]
setup(ext_modules=cythonize(extensions, compiler_directives=DIRECTIVES))

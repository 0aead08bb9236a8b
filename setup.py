"""Build the C kernels. Everything else is declared in pyproject.toml."""

import numpy as np
from setuptools import Extension, setup

# Each entry is one compiled kernel module. Plain C99, auto-vectorised by the
# compiler at -O3; no -march=native so that a built wheel runs on any x86-64/aarch64.
EXTENSIONS = [
    # (module name, C source)
    ("focusnav.perception._sadkernel", "src/focusnav/perception/_sadkernel.c"),
    ("focusnav.sim.render._ckernel", "src/focusnav/sim/render/_ckernel.c"),
]

setup(
    ext_modules=[
        Extension(name, [src], include_dirs=[np.get_include()], extra_compile_args=["-O3", "-std=c99"])
        for name, src in EXTENSIONS
    ]
)

"""Build the C kernels. Everything else is declared in pyproject.toml."""

import numpy as np
from setuptools import Extension, setup

# Each entry is one compiled kernel module. Plain C99, auto-vectorised by the
# compiler at -O3; no -march=native so that a built wheel runs on any x86-64/aarch64.
# The renderer's kernel also drops errno for sqrt and FP-trap semantics, so that its
# branch-free loops (ray hits) can be vectorised; IEEE results are unchanged (no
# reassociation, no fast-math).
EXTENSIONS = [
    # (module name, C source, extra flags)
    ("focusnav.perception._sadkernel", "src/focusnav/perception/_sadkernel.c", []),
    (
        "focusnav.sim.render._ckernel",
        "src/focusnav/sim/render/_ckernel.c",
        ["-fno-math-errno", "-fno-trapping-math"],
    ),
]

setup(
    ext_modules=[
        Extension(
            name,
            [src],
            include_dirs=[np.get_include()],
            extra_compile_args=["-O3", "-std=c99", *flags],
        )
        for name, src, flags in EXTENSIONS
    ]
)

"""The one compiled part: the occupancy grid's C kernels (``gatsbi_cli/grid/_cgrid.c``).

Everything else is declared in ``pyproject.toml``. The extension is optional: where no C
compiler or Python headers are available, the install still succeeds and the grid runs on its
numba kernels (``gatsbi warm-up`` says so).
"""

from setuptools import Extension, setup

setup(
    ext_modules=[
        Extension(
            "gatsbi_cli.grid._cgrid",
            ["gatsbi_cli/grid/_cgrid.c"],
            # OctoMap's float32/double arithmetic, step for step: no fused multiply-adds, no
            # reassociation (the maps are compared bit for bit with OctoMap's and numba's)
            extra_compile_args=["-O3", "-ffp-contract=off", "-fno-fast-math", "-std=c99"],
            optional=True,
        )
    ]
)

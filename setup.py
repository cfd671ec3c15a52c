"""The compiled parts: C kernels built at install (see ``gatsbi_cli/ckernels.py``).

- ``gatsbi_cli/grid/_cgrid.c``: the occupancy grid;
- ``gatsbi_cli/motion/_cmotion.c``: the safe grid's distance transform, search and floods;
- ``gatsbi_cli/inspect/_cview.c``: the viewpoint search of ``plan --model paper``;
- ``gatsbi_cli/inspect/_ccover.c``: the covering model's set cover;
- ``gatsbi_cli/inspect/_cnormals.c``: the surface model's face normals;
- ``gatsbi_cli/inspect/_csurface.c``: the surface model's lines of sight and viewpoint search;
- ``gatsbi_cli/logs/_clogs.c``: the map's log reading (deskew, pose interpolation, clouds).

Everything else is declared in ``pyproject.toml``. The extensions are optional: where no C
compiler or Python headers are available, the install still succeeds and those kernels run on
their numba twins (``gatsbi warm-up`` says so, and then compiles them), the log reading on
NumPy.
"""

from setuptools import Extension, setup

#: the numba twins' arithmetic, step for step: no fused multiply-adds, no reassociation (the
#: results are compared bit for bit with numba's, and the grid's with OctoMap's); signed
#: integers wrap as numba's do (-fwrapv, which Python's own flags usually add already); no errno
#: from math functions (never read), so sqrt is one instruction instead of a libm call
FLAGS = [
    "-O3",
    "-ffp-contract=off",
    "-fno-fast-math",
    "-fno-math-errno",
    "-fwrapv",
    "-std=c99",
    "-pthread",
]

setup(
    ext_modules=[
        Extension(f"gatsbi_cli.{name}", [f"gatsbi_cli/{name.replace('.', '/')}.c"],
                  extra_compile_args=FLAGS, extra_link_args=["-pthread"],
                  depends=["gatsbi_cli/_cbuf.h"], optional=True)
        for name in ("grid._cgrid", "motion._cmotion", "inspect._cview", "inspect._ccover",
                     "inspect._cnormals", "inspect._csurface", "logs._clogs")
    ]
)  # fmt: skip

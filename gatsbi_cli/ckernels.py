"""Which kernels run: the C extensions the install built, or their numba fallbacks.

Some kernels are compiled ahead of time, at install (``setup.py``: the occupancy grid, the safe
grid's distance transform and search, the surface model's lines of sight), so a first run does
not spend its first minute compiling them. Each C extension has a numba twin with the same
arithmetic, used where the install had no C compiler, or on purpose with ``GATSBI_KERNELS=numba``
(every module) or ``GATSBI_GRID_KERNELS=numba`` (the occupancy grid only).
"""

from __future__ import annotations

import importlib
import os
from types import ModuleType

_FOUND: dict[str, ModuleType | None] = {}

#: The numba twins of each C extension: whole kernel modules, or ``module.kernel`` for the
#: ported kernels of a module that keeps others in numba. Compiled (and checked by warm-up) only
#: where their extension is not in use.
TWINS: dict[str, tuple[str, ...]] = {
    "grid._cgrid": ("grid._kernels", "grid._kernels_mt", "grid._io_kernels"),
    "motion._cmotion": ("motion._edt", "motion._gridpath"),
    "inspect._cview": ("inspect._kernels",),
    "inspect._ccover": ("inspect._cover_kernels",),
    "inspect._cnormals": ("inspect._surface_kernels.smooth_normals",),
    "inspect._csurface": (
        "inspect._surface_kernels._first",
        "inspect._surface_kernels.segment_clear",
        "inspect._surface_kernels.visible_from",
        "inspect._surface_kernels.visibility_lists",
        "inspect._surface_kernels.find_spots",
        "inspect._surface_kernels.free_candidates",
    ),
}

#: Every C extension the install builds: those of TWINS, and ``logs._clogs`` (the map's log
#: reading), whose fallback is NumPy code, so nothing to compile in its place.
EXTENSIONS: tuple[str, ...] = (*TWINS, "logs._clogs")

#: The variable that chooses one extension's numba twin on its own (beside GATSBI_KERNELS).
VARS = {"grid._cgrid": "GATSBI_GRID_KERNELS"}


def numba_chosen(var: str | None = None) -> bool:
    """Whether the environment asks for the numba kernels (``GATSBI_KERNELS``, or ``var``)."""
    names = ["GATSBI_KERNELS"] + ([var] if var else [])
    return any(os.environ.get(n, "").strip().lower() == "numba" for n in names)


def c_extension(name: str) -> ModuleType | None:
    """The built C extension ``gatsbi_cli.<name>``, or None when it was not built or the
    environment chose numba (see :func:`numba_chosen`, :data:`VARS`)."""
    if numba_chosen(VARS.get(name)):
        return None
    if name not in _FOUND:
        try:
            _FOUND[name] = importlib.import_module(f"gatsbi_cli.{name}")
        except ImportError:
            _FOUND[name] = None
    return _FOUND[name]


def numba_twins_unused() -> list[str]:
    """The numba kernels (modules or ``module.kernel``) whose C twin is in use: nothing to
    compile for them."""
    return [t for ext, twins in TWINS.items() if c_extension(ext) is not None for t in twins]


def is_twin_unused(kernel: str, unused: list[str]) -> bool:
    """Whether ``module.kernel`` (or a module) is one of ``unused`` or in one of its modules."""
    return any(kernel == u or kernel.startswith(u + ".") for u in unused)


def unused_twins_in(module: str) -> list[str]:
    """The numba twins in ``module`` (``package.module``) whose C extension is in use; only the
    extensions with a twin there are imported (a command's first-run check stays cheap)."""
    out: list[str] = []
    for ext, twins in TWINS.items():
        mine = [t for t in twins if t == module or t.startswith(module + ".")]
        if mine and c_extension(ext) is not None:
            out += mine
    return out

"""The safe grid's kernels in use: the C extension (``motion._cmotion``) where the install built
it, else their numba twins (``motion._edt``, ``motion._gridpath``), chosen by
:func:`gatsbi_cli.ckernels.c_extension`. Same arguments, same results, bit for bit
(``tests/motion/test_cmotion.py``); with C, the route stage imports no numba.
"""

from __future__ import annotations

import os
from types import ModuleType
from typing import Any

import numpy as np
from numpy.typing import NDArray

from gatsbi_cli.ckernels import c_extension
from gatsbi_cli.motion.neighbours import LENGTHS, OFFSETS  # noqa: F401 - callers pass them

#: Threads of the C distance transform: the CPUs this process may use, at most 8 (each holds
#: five line buffers of the grid's longest side: a few hundred kilobytes).
EDT_THREADS = min(8, len(os.sched_getaffinity(0))) if hasattr(os, "sched_getaffinity") else 2


def _c() -> ModuleType | None:
    return c_extension("motion._cmotion")


def backend() -> str:
    """``"c"`` or ``"numba"``: which safe-grid kernels this process uses."""
    return "numba" if _c() is None else "c"


def node_sq_distance(obst: NDArray[np.bool_]) -> NDArray[np.float32]:
    """Squared distance (node units) from every node of the ``(2nx+1, 2ny+1, 2nz+1)`` half-voxel
    grid to the nearest node inside an obstacle voxel box of ``obst (nx, ny, nz)`` bool."""
    c = _c()
    if c is None:
        from gatsbi_cli.motion import _edt

        return _edt.node_sq_distance(obst)
    obst = np.ascontiguousarray(obst, dtype=np.bool_)
    out = np.full(tuple(2 * n + 1 for n in obst.shape), np.float32(1e20), dtype=np.float32)
    c.mark_sites(obst, out)
    c.sq_edt_inplace(out, EDT_THREADS)
    return out


def voxel_sq_distance(obst: NDArray[np.bool_]) -> NDArray[np.float32]:
    """Squared distance (voxel units) between voxel centres and the nearest ``obst`` centre."""
    c = _c()
    if c is None:
        from gatsbi_cli.motion import _edt

        return _edt.voxel_sq_distance(obst)
    out = np.where(np.asarray(obst, dtype=np.bool_), np.float32(0.0), np.float32(1e20))
    out = np.ascontiguousarray(out, dtype=np.float32)
    c.sq_edt_inplace(out, EDT_THREADS)
    return out


def node_codes(d2: NDArray[np.float32], thr2: float, sure2: float) -> NDArray[np.uint8]:
    """Flat ``uint8`` codes of squared distances: 2 at or above ``sure2``, 1 at or above ``thr2``
    (the float32 distances compared in float64)."""
    c = _c()
    if c is None:
        from gatsbi_cli.motion import _edt

        return _edt.node_codes(d2, thr2, sure2)
    d2 = np.ascontiguousarray(d2, dtype=np.float32)
    out = np.empty(d2.size, dtype=np.uint8)
    c.node_codes(d2, float(thr2), float(sure2), out)
    return out


def label_graph(*args: Any) -> NDArray[np.int32]:
    """Connected components ``(N,)`` int32 of the search graph (see ``_gridpath.label_graph``:
    the same arguments)."""
    c = _c()
    if c is None:
        from gatsbi_cli.motion import _gridpath

        return _gridpath.label_graph(*args)
    nx, ny, nz = args[4:7]
    labels = np.empty(int(nx) * int(ny) * int(nz), dtype=np.int32)
    c.label_graph(*args, labels)
    return labels


def flood_meet(*args: Any) -> int:
    """1 when the graph joins the two seed sets, 0 when proved apart, -1 unknown (see
    ``_gridpath.flood_meet``: the same arguments)."""
    c = _c()
    if c is None:
        from gatsbi_cli.motion import _gridpath

        return int(_gridpath.flood_meet(*args))
    return int(c.flood_meet(*args))


def astar(*args: Any) -> tuple[int, int, float]:
    """A* over the search graph: ``(end node or -1, nodes expanded, cost)`` (see
    ``_gridpath.astar``: the same arguments)."""
    c = _c()
    if c is None:
        from gatsbi_cli.motion import _gridpath

        end, expanded, cost = _gridpath.astar(*args)
        return int(end), int(expanded), float(cost)
    end, expanded, cost = c.astar(*args)
    return end, expanded, cost

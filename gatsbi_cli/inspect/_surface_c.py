"""The surface model's lines of sight and viewpoint search on the C extension ``_csurface``.

The functions have the names, arguments and results (dtypes, shapes) of their numba twins in
:mod:`gatsbi_cli.inspect._surface_kernels`, and give bit-identical results (see
``_csurface.c``). They convert the inputs to the dtypes the C side takes (only when needed:
``passable`` int8, ``spot_ok`` / ``free`` bool, indices int64, coordinates float64; every
conversion is exact, so the results are those of numba on the original arrays) and allocate
the fixed-size outputs; variable-length outputs come back from C as bytearrays, viewed here as
writable arrays.

:func:`sight_kernels` picks the module the callers use: this one when the extension was built
(and ``GATSBI_KERNELS=numba`` is not set, see :mod:`gatsbi_cli.ckernels`), else the numba
kernels. ``smooth_normals`` exists in numba only.

Threads: :func:`find_spots` (a ``prange`` in numba) and :func:`visibility_lists` (serial in
numba) share their work among ``threads`` POSIX threads; the default, :data:`THREADS`, is the
number of CPUs this process may run on. The results do not depend on it.
"""

from __future__ import annotations

import os
import sys
from types import ModuleType
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import NDArray

if TYPE_CHECKING:
    from gatsbi_cli.inspect._surface_kernels import SightFaces


def _cpus() -> int:
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except (AttributeError, OSError):  # no sched_getaffinity (macOS)
        return max(1, os.cpu_count() or 1)


#: default thread count of :func:`find_spots` and :func:`visibility_lists`: the CPUs this process
#: may run on (numba's parallel kernels use every core too), at most 8 (each thread holds only
#: its block's small buffers)
THREADS = min(8, _cpus())


def sight_kernels() -> ModuleType:
    """This module when the C extension ``gatsbi_cli.inspect._csurface`` was built and the
    environment does not choose numba; else :mod:`gatsbi_cli.inspect._surface_kernels`."""
    from gatsbi_cli.ckernels import c_extension

    if c_extension("inspect._csurface") is not None:
        return sys.modules[__name__]
    from gatsbi_cli.inspect import _surface_kernels

    return _surface_kernels


def _ext() -> Any:
    import importlib

    try:  # the built extension itself (its functions are also called with GATSBI_KERNELS=numba)
        return importlib.import_module("gatsbi_cli.inspect._csurface")
    except ImportError:
        raise ImportError("gatsbi_cli.inspect._csurface was not built (see setup.py)") from None


def _arr(a: Any, dtype: type) -> np.ndarray:
    """``a`` as a C-contiguous array of ``dtype`` (``a`` itself when it is one)."""
    return np.ascontiguousarray(a, dtype=dtype)


def _threads(threads: int | None) -> int:
    return THREADS if threads is None else int(threads)


def _sight(sf: SightFaces) -> tuple[Any, ...]:
    passable, fc, fdir, nrm, cell_ptr, cell_faces, cell_shape, cell_size = sf
    return (
        _arr(passable, np.int8), _arr(fc, np.float64), _arr(fdir, np.int64),
        _arr(nrm, np.float64), _arr(cell_ptr, np.int64), _arr(cell_faces, np.int64),
        _arr(cell_shape, np.int64), float(cell_size),
    )  # fmt: skip


def _view(buf: bytearray, dtype: type, cols: int = 0) -> np.ndarray:
    a: np.ndarray = np.frombuffer(buf, dtype=dtype)
    return a.reshape(-1, cols) if cols else a


def segment_clear(
    passable: NDArray[np.int8], a0: float, a1: float, a2: float, b0: float, b1: float, b2: float
) -> bool:
    """Whether the segment ``a -> b`` (voxel units) crosses only passable voxels (see the numba
    twin)."""
    return bool(
        _ext().segment_clear(
            _arr(passable, np.int8), float(a0), float(a1), float(a2), float(b0), float(b1),
            float(b2),
        )
    )  # fmt: skip


def visible_from(
    sf: SightFaces, p: NDArray[np.float64], near: float, far: float, cos_max: float
) -> tuple[NDArray[np.int64], NDArray[np.float64]]:
    """Faces seen from point ``p (3,)`` (voxel units): face indices ``(K,) int64`` and unit
    directions camera->face ``(K, 3) float64`` (see the numba twin)."""
    bi, bd = _ext().visible_from(
        *_sight(sf), _arr(p, np.float64), float(near), float(far), float(cos_max)
    )
    return _view(bi, np.int64), _view(bd, np.float64, 3)


def visibility_lists(
    sf: SightFaces,
    pos: NDArray[np.float64],
    near: float,
    far: float,
    cos_max: float,
    threads: int | None = None,
) -> tuple[NDArray[np.int64], NDArray[np.int64], NDArray[np.float32]]:
    """:func:`visible_from` for every row of ``pos (P, 3)``: CSR ``ptr (P+1,) int64``,
    ``face (K,) int64``, ``dirs (K, 3) float32``."""
    pos = _arr(pos, np.float64)
    ptr = np.empty(len(pos) + 1, dtype=np.int64)
    bf, bd = _ext().visibility_lists(
        *_sight(sf), pos, float(near), float(far), float(cos_max), ptr, _threads(threads)
    )
    return ptr, _view(bf, np.int64), _view(bd, np.float32, 3)


def find_spots(
    passable: NDArray[np.int8],
    spot_ok: NDArray[np.bool_],
    fc: NDArray[np.float64],
    fdir: NDArray[np.int64],
    nrm: NDArray[np.float64],
    todo: NDArray[np.int64],
    offs: NDArray[np.int64],
    near: float,
    far: float,
    cos_max: float,
    sin_lo: float,
    sin_hi: float,
    max_sight: int,
    threads: int | None = None,
) -> tuple[NDArray[np.bool_], NDArray[np.int64]]:
    """For each face in ``todo``, the first voxel of ``offs`` from its exposed neighbour that
    sees it (see the numba twin): ``found (T,) bool`` and the voxel ``(T, 3) int64`` (-1 when
    none)."""
    todo = _arr(todo, np.int64)
    found = np.empty(len(todo), dtype=np.bool_)
    spot = np.empty((len(todo), 3), dtype=np.int64)
    _ext().find_spots(
        _arr(passable, np.int8), _arr(spot_ok, np.bool_), _arr(fc, np.float64),
        _arr(fdir, np.int64), _arr(nrm, np.float64), todo, _arr(offs, np.int64), float(near),
        float(far), float(cos_max), float(sin_lo), float(sin_hi), int(max_sight), found, spot,
        _threads(threads),
    )  # fmt: skip
    return found, spot


def free_candidates(
    free: NDArray[np.bool_],
    origin_key: NDArray[np.float64],
    res: float,
    pts: NDArray[np.float64],
    nrm: NDArray[np.float64],
    offs: NDArray[np.int64],
    cursor: NDArray[np.int64],
    near: float,
    far: float,
    cos_max: float,
    kmax: int,
) -> tuple[NDArray[np.float64], NDArray[np.int64], NDArray[np.int64]]:
    """Up to ``kmax`` free voxel centres (map frame) per point ``pts (S, 3)`` (see the numba
    twin): the centres ``(K, 3) float64`` grouped by point, the count per point ``(S,) int64``
    and the new cursors ``(S,) int64``."""
    pts = _arr(pts, np.float64)
    cnt = np.empty(len(pts), dtype=np.int64)
    cur = np.empty(len(pts), dtype=np.int64)
    bo = _ext().free_candidates(
        _arr(free, np.bool_), _arr(origin_key, np.float64), float(res), pts,
        _arr(nrm, np.float64), _arr(offs, np.int64), _arr(cursor, np.int64), float(near),
        float(far), float(cos_max), int(kmax), cnt, cur,
    )  # fmt: skip
    return _view(bo, np.float64, 3), cnt, cur

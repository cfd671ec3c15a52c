"""The surface model's face normals: the C extension (``inspect._cnormals``) where the install
built it, else its numba twin (``_surface_kernels.smooth_normals``), chosen by
:func:`gatsbi_cli.ckernels.c_extension`. The same result, bit for bit
(``tests/inspect/test_cnormals.py``): the same sums, and the same LAPACK eigen-solver (``dsyevd``
from SciPy, as numba's ``np.linalg.eigh`` calls it).
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from gatsbi_cli.ckernels import c_extension
from gatsbi_cli.inspect.kernel_constants import PLANAR_RATIO

_READY: list[bool] = []


def smooth_normals(
    has_face: NDArray[np.uint8], fvox: NDArray[np.int64], fdir: NDArray[np.int64], w: int
) -> NDArray[np.float64]:
    """Surface normal ``(F, 3)`` per face (see ``_surface_kernels.smooth_normals``):
    ``has_face (nx, ny, nz) uint8`` bit ``d`` set when face ``d`` of the voxel is exposed."""
    c = c_extension("inspect._cnormals")
    if c is None:
        from gatsbi_cli.inspect import _surface_kernels

        return _surface_kernels.smooth_normals(has_face, fvox, fdir, w)
    if not _READY:
        from scipy.linalg import cython_lapack

        c.set_dsyevd(cython_lapack.__pyx_capi__["dsyevd"])  # type: ignore[attr-defined]
        _READY.append(True)
    fvox = np.ascontiguousarray(fvox, dtype=np.int64).reshape(-1, 3)
    out = np.empty((len(fvox), 3), dtype=np.float64)
    c.smooth_normals(
        np.ascontiguousarray(has_face, dtype=np.uint8), fvox,
        np.ascontiguousarray(fdir, dtype=np.int64), int(w), PLANAR_RATIO, out,
    )  # fmt: skip
    return out

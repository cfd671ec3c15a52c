"""The viewpoint search's kernels in use: the C extension (``inspect._cview``) where the install
built it, else their numba twins (``inspect._kernels``), chosen by
:func:`gatsbi_cli.ckernels.c_extension`. Same arguments, same results, bit for bit
(``tests/inspect/test_cview.py``).

Grids are the dense ``state`` arrays of :class:`gatsbi_cli.sitemap.DenseVoxels`
(-1 unknown, 0 free, 1 occupied); indices are local to that box.
"""

from __future__ import annotations

from types import ModuleType

import numpy as np
from numpy.typing import NDArray

from gatsbi_cli.ckernels import c_extension
from gatsbi_cli.inspect.kernel_constants import (  # noqa: F401 - the stages, for callers
    VP_ALTITUDE,
    VP_CLEARANCE,
    VP_KEEP_OUT,
    VP_NOT_FREE,
    VP_OK,
    VP_SEALED,
    VP_VISIBLE,
)


def _c() -> ModuleType | None:
    return c_extension("inspect._cview")


def dilate(
    obstacle: NDArray[np.bool_], free: NDArray[np.bool_], struct: NDArray[np.int64]
) -> NDArray[np.bool_]:
    """Boolean grid: True where some ``obstacle`` voxel with a ``free`` face neighbour lies at an
    offset in ``struct (S, 3)`` (exact on free voxels; see ``_kernels.dilate``)."""
    c = _c()
    if c is None:
        from gatsbi_cli.inspect import _kernels

        return _kernels.dilate(obstacle, free, struct)
    out = np.empty(obstacle.shape, dtype=np.bool_)
    c.dilate(
        np.ascontiguousarray(obstacle, dtype=np.bool_),
        np.ascontiguousarray(free, dtype=np.bool_),
        np.ascontiguousarray(struct, dtype=np.int64).reshape(-1, 3),
        out,
    )
    return out


def search_clusters(
    state: NDArray[np.int8],
    passable: NDArray[np.bool_],
    vp_stage: NDArray[np.int8],
    face_vox: NDArray[np.int64],
    face_ptr: NDArray[np.int64],
    tab_off: NDArray[np.int64],
    tab_dir: NDArray[np.int64],
    row_order: NDArray[np.int64],
) -> tuple[NDArray[np.int64], NDArray[np.int64], NDArray[np.int64], NDArray[np.int64], NDArray[np.int8], NDArray[np.int64], NDArray[np.int64]]:  # fmt: skip
    """Viewpoints of every cluster, best view first: ``cluster, lin, face, row (V,)``, ``reach
    (C,) int8``, ``n_vis, n_los (C,)`` (see ``_kernels.search_clusters``)."""
    c = _c()
    if c is None:
        from gatsbi_cli.inspect import _kernels

        return _kernels.search_clusters(
            state, passable, vp_stage, face_vox, face_ptr, tab_off, tab_dir, row_order
        )
    n_clusters = (len(face_ptr) - 1) // 6
    reach = np.empty(n_clusters, dtype=np.int8)
    n_vis = np.empty(n_clusters, dtype=np.int64)
    n_los = np.empty(n_clusters, dtype=np.int64)
    q = np.ascontiguousarray
    parts = c.search_clusters(
        tuple(int(n) for n in state.shape),
        q(passable, dtype=np.bool_).reshape(-1),
        q(vp_stage, dtype=np.int8),
        q(face_vox, dtype=np.int64).reshape(-1, 3),
        q(face_ptr, dtype=np.int64),
        q(tab_off, dtype=np.int64).reshape(-1, 3),
        q(tab_dir, dtype=np.int64),
        q(row_order, dtype=np.int64),
        reach,
        n_vis,
        n_los,
    )
    cl, lin, face, row = (np.frombuffer(p, dtype=np.int64).copy() for p in parts)
    return cl, lin, face, row, reach, n_vis, n_los


def farthest_points(
    pos: NDArray[np.float64], starts: NDArray[np.int64], k: int
) -> NDArray[np.int64]:
    """Per group ``starts[g]:starts[g+1]`` of ``pos (M, 3)``, the rows kept by farthest-point
    sampling of ``k`` from the group's first row (ties: the earlier row), in pick order."""
    c = _c()
    if c is None:
        from gatsbi_cli.inspect import _kernels

        return _kernels.farthest_points(pos, starts, k)
    pos = np.ascontiguousarray(pos, dtype=np.float64).reshape(-1, 3)
    out = np.empty(len(pos), dtype=np.int64)
    n = c.farthest_points(pos, np.ascontiguousarray(starts, dtype=np.int64), int(k), out)
    return out[:n].copy()

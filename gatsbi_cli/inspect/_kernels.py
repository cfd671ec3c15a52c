"""Compiled kernels of the viewpoint search (numba, cached on disk; imported lazily): the twins
of the C extension ``_cview.c``, used where it was not built (see ``view_kernels``).

Grids are the dense ``state`` arrays of :class:`gatsbi_cli.sitemap.DenseVoxels`
(-1 unknown, 0 free, 1 occupied); indices are local to that box.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from gatsbi_cli.inspect.kernel_constants import (  # noqa: F401 - the stages, shared with the C twin
    VP_ALTITUDE,
    VP_CLEARANCE,
    VP_KEEP_OUT,
    VP_NOT_FREE,
    VP_OK,
    VP_SEALED,
    VP_VISIBLE,
)

_NORMALS = np.array(
    [[1, 0, 0], [-1, 0, 0], [0, 1, 0], [0, -1, 0], [0, 0, 1], [0, 0, -1]], dtype=np.int64
)


@njit(cache=True)
def dilate(obstacle: np.ndarray, free: np.ndarray, struct: np.ndarray) -> np.ndarray:
    """Boolean grid: True where some ``obstacle`` voxel lies at an offset in ``struct (S, 3)``.

    Only obstacle voxels with a ``free`` face neighbour are spread: the nearest obstacle point of
    a free point always lies on such a voxel (the union's boundary), so the result is exact on
    free voxels, which are the only ones it is used for.
    """
    nx, ny, nz = obstacle.shape
    out = np.zeros(obstacle.shape, dtype=np.bool_)
    for i in range(nx):
        for j in range(ny):
            for k in range(nz):
                if not obstacle[i, j, k]:
                    continue
                surface = (
                    (i > 0 and free[i - 1, j, k])
                    or (i + 1 < nx and free[i + 1, j, k])
                    or (j > 0 and free[i, j - 1, k])
                    or (j + 1 < ny and free[i, j + 1, k])
                    or (k > 0 and free[i, j, k - 1])
                    or (k + 1 < nz and free[i, j, k + 1])
                )
                if not surface:
                    continue
                for s in range(struct.shape[0]):
                    a = i + struct[s, 0]
                    b = j + struct[s, 1]
                    c = k + struct[s, 2]
                    if 0 <= a < nx and 0 <= b < ny and 0 <= c < nz:
                        out[a, b, c] = True
    return out


@njit(cache=True)
def _axis(d: float, first: float) -> tuple[int, float, float]:
    """Step, first crossing (``first`` voxels away) and crossing interval along one axis."""
    if d > 0:
        return 1, first / d, 1.0 / d
    if d < 0:
        return -1, first / -d, 1.0 / -d
    return 0, np.inf, np.inf


@njit(cache=True)
def line_of_sight(
    passable: np.ndarray, ny: int, nz: int, vp: np.ndarray, tgt: np.ndarray, face: int
) -> bool:
    """Whether the segment from the centre of face ``face`` of voxel ``tgt`` to the centre of voxel
    ``vp`` crosses only passable voxels, starting in the exposed neighbour ``tgt + normal``.

    ``passable`` is the flat (C-order) passability of the box; both ends lie inside it, so the
    segment does too. Exact voxel traversal (Amanatides-Woo), walked from the face outwards
    (blockers usually sit near the structure, so occluded lines end early); where the segment
    passes exactly through a voxel edge or corner, every voxel touching that edge or corner must
    be passable too (no grazing views).
    """
    n0 = _NORMALS[face, 0]
    n1 = _NORMALS[face, 1]
    n2 = _NORMALS[face, 2]
    # from the face centre (on the neighbour's inner face) to the viewpoint centre, voxel units;
    # along the normal the neighbour's far side is one voxel away, sideways half a voxel
    sx, tx, dx = _axis((vp[0] - tgt[0]) - 0.5 * n0, 1.0 if n0 != 0 else 0.5)
    sy, ty, dy = _axis((vp[1] - tgt[1]) - 0.5 * n1, 1.0 if n1 != 0 else 0.5)
    sz, tz, dz = _axis((vp[2] - tgt[2]) - 0.5 * n2, 1.0 if n2 != 0 else 0.5)
    ox = sx * ny * nz
    oy = sy * nz
    oz = sz
    cur = ((tgt[0] + n0) * ny + (tgt[1] + n1)) * nz + (tgt[2] + n2)
    end = (vp[0] * ny + vp[1]) * nz + vp[2]
    if not passable[cur]:
        return False
    eps = 1e-9
    for _ in range(1 << 20):
        if cur == end:
            return True
        t = min(tx, min(ty, tz))
        if t > 1.0 + eps:
            return False
        bx = tx <= t + eps
        by = ty <= t + eps
        bz = tz <= t + eps
        nt = int(bx) + int(by) + int(bz)
        step = 0
        if bx:
            step += ox
            tx += dx
        if by:
            step += oy
            ty += dy
        if bz:
            step += oz
            tz += dz
        if nt > 1:
            # the segment crosses an edge or a corner: the voxels touching it must be passable
            if bx and not passable[cur + ox]:
                return False
            if by and not passable[cur + oy]:
                return False
            if bz and not passable[cur + oz]:
                return False
            if nt == 3 and not (
                passable[cur + ox + oy] and passable[cur + ox + oz] and passable[cur + oy + oz]
            ):
                return False
        cur += step
        if not passable[cur]:
            return False
    return False


@njit(cache=True)
def _grow(a: np.ndarray, n: int) -> np.ndarray:
    b = np.empty(max(2 * a.shape[0], n + 1), dtype=a.dtype)
    for q in range(a.shape[0]):  # no slice copy: it compiles string code
        b[q] = a[q]
    return b


@njit(cache=True)
def search_clusters(
    state: np.ndarray,
    passable: np.ndarray,
    vp_stage: np.ndarray,
    face_vox: np.ndarray,
    face_ptr: np.ndarray,
    tab_off: np.ndarray,
    tab_dir: np.ndarray,
    row_order: np.ndarray,
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Viewpoints of every cluster: the visible candidate voxels, each with its best face.

    Faces are sorted by (cluster, direction); those of cluster ``c`` and direction ``d`` are rows
    ``face_ptr[6c + d] : face_ptr[6c + d + 1]`` of ``face_vox (F, 3)``. Table rows are visited in
    ``row_order`` (best view first: smallest angle off the normal, then distance), so the first
    face that sees a voxel is its best one and a visible voxel is never traced again. Output per
    cluster is in that order (best view first); :func:`farthest_points` thins it.

    Returns ``cluster (V,)``, ``lin (V,)`` flat voxel index, ``face (V,)`` face row, ``row (V,)``
    table row, ``reach (C,) int8`` (furthest stage any candidate reached; -1 no table row),
    ``n_vis (C,)`` visible voxels per cluster and ``n_los (C,)`` lines traced.
    """
    nx, ny, nz = state.shape
    nvox = nx * ny * nz
    n_clusters = (face_ptr.shape[0] - 1) // 6
    seen = np.zeros(nvox, dtype=np.bool_)
    reach = np.full(n_clusters, -1, dtype=np.int8)
    n_vis = np.zeros(n_clusters, dtype=np.int64)
    n_los = np.zeros(n_clusters, dtype=np.int64)
    osize = 1 << 14
    o_cl = np.empty(osize, dtype=np.int64)
    o_lin = np.empty(osize, dtype=np.int64)
    o_f = np.empty(osize, dtype=np.int64)
    o_t = np.empty(osize, dtype=np.int64)
    n_out = int(0)  # noqa: UP018 - not a literal for numba: _grow compiles once
    vp = np.empty(3, dtype=np.int64)
    for c in range(n_clusters):
        if face_ptr[6 * c + 6] == face_ptr[6 * c]:
            continue
        r = np.int8(VP_NOT_FREE)
        n_touch = 0
        checks = 0
        for oi in range(row_order.shape[0]):
            t = row_order[oi]
            d = tab_dir[t]
            for g in range(face_ptr[6 * c + d], face_ptr[6 * c + d + 1]):
                tgt = face_vox[g]
                for a in range(3):
                    vp[a] = tgt[a] + tab_off[t, a]
                if vp[0] < 0 or vp[1] < 0 or vp[2] < 0 or vp[0] >= nx or vp[1] >= ny or vp[2] >= nz:
                    continue
                s = vp_stage[vp[0], vp[1], vp[2]]
                if s < VP_OK:
                    if r < s:
                        r = np.int8(s)
                    continue
                if r < VP_OK:
                    r = np.int8(VP_OK)
                lin = (vp[0] * ny + vp[1]) * nz + vp[2]
                if seen[lin]:
                    continue
                checks += 1
                if line_of_sight(passable, ny, nz, vp, tgt, d):
                    seen[lin] = True
                    if n_out >= o_cl.shape[0]:
                        o_cl = _grow(o_cl, n_out)
                        o_lin = _grow(o_lin, n_out)
                        o_f = _grow(o_f, n_out)
                        o_t = _grow(o_t, n_out)
                    o_cl[n_out] = c
                    o_lin[n_out] = lin
                    o_f[n_out] = g
                    o_t[n_out] = t
                    n_out += 1
                    n_touch += 1
        if n_touch > 0:
            r = np.int8(VP_VISIBLE)
        reach[c] = r
        n_vis[c] = n_touch
        n_los[c] = checks
        for i in range(n_out - n_touch, n_out):
            seen[o_lin[i]] = False
    return (
        o_cl[:n_out].copy(),
        o_lin[:n_out].copy(),
        o_f[:n_out].copy(),
        o_t[:n_out].copy(),
        reach,
        n_vis,
        n_los,
    )


@njit(cache=True)
def farthest_points(pos: np.ndarray, starts: np.ndarray, k: int) -> np.ndarray:
    """Per group ``starts[g]:starts[g+1]`` of ``pos (M, 3)``, the rows kept by farthest-point
    sampling of ``k`` from the group's first row (ties: the earlier row), in pick order.

    Returns ``(K,) int64`` row indices, groups in order.
    """
    m = pos.shape[0]
    out = np.empty(m, dtype=np.int64)
    n_out = int(0)  # noqa: UP018 - not a literal for numba: _grow compiles once
    dmin = np.empty(m, dtype=np.float64)
    picked = np.zeros(m, dtype=np.bool_)
    for g in range(starts.shape[0] - 1):
        a = starts[g]
        b = starts[g + 1]
        if b - a <= k:
            for i in range(a, b):
                out[n_out] = i
                n_out += 1
            continue
        for i in range(a, b):
            dmin[i] = np.inf
        cur = a
        for _ in range(k):
            picked[cur] = True
            out[n_out] = cur
            n_out += 1
            px = pos[cur, 0]
            py = pos[cur, 1]
            pz = pos[cur, 2]
            bestd = -1.0
            nxt = -1
            for i in range(a, b):
                dx = pos[i, 0] - px
                dy = pos[i, 1] - py
                dz = pos[i, 2] - pz
                dd = dx * dx + dy * dy + dz * dz
                if dd < dmin[i]:
                    dmin[i] = dd
                if not picked[i] and dmin[i] > bestd:
                    bestd = dmin[i]
                    nxt = i
            if nxt < 0:
                break
            cur = nxt
    return out[:n_out].copy()

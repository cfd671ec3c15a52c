"""Compiled kernels of the safe grid (numba, cached on disk; imported lazily).

Exact Euclidean distance transform of the half-voxel node grid (Felzenszwalb & Huttenlocher's
lower envelope of parabolas, one axis at a time), straight from the voxel obstacle mask: a node
is an obstacle site when it lies in the closed box of an obstacle voxel.
"""

from __future__ import annotations

import numpy as np
from numba import njit, prange

from gatsbi_cli.numba_layer import prefer_quiet_layer

prefer_quiet_layer()  # before the first parallel call: no TBB warning on stderr

BIG = np.float32(1e20)


@njit(cache=True)
def _envelope(f: np.ndarray, d: np.ndarray, v: np.ndarray, z: np.ndarray, n: int) -> None:
    """1-D squared distance transform of ``f[:n]`` (BIG = no site) into ``d[:n]``."""
    big = 1e20
    k = -1
    s = 0.0
    for q in range(n):
        fq = f[q]
        if fq >= big:
            continue
        while k >= 0:
            p = v[k]
            s = ((fq + q * q) - (f[p] + p * p)) / (2.0 * q - 2.0 * p)
            if s <= z[k]:
                k -= 1
            else:
                break
        if k < 0:
            k = 0
            v[0] = q
            z[0] = -big
            z[1] = big
        else:
            k += 1
            v[k] = q
            z[k] = s
            z[k + 1] = big
    if k < 0:
        for q in range(n):
            d[q] = big
        return
    j = 0
    for q in range(n):
        while z[j + 1] < q:
            j += 1
        p = v[j]
        d[q] = (q - p) * (q - p) + f[p]


@njit(cache=True)
def node_sq_distance(obst: np.ndarray) -> np.ndarray:
    """Squared distance (node units) from every node of the ``(2nx+1, 2ny+1, 2nz+1)`` half-voxel
    grid to the nearest node inside an obstacle voxel box of ``obst (nx, ny, nz)`` bool."""
    nx, ny, nz = obst.shape
    out = np.full((2 * nx + 1, 2 * ny + 1, 2 * nz + 1), np.float32(1e20), dtype=np.float32)
    for a in range(nx):
        for b in range(ny):
            for c in range(nz):
                if obst[a, b, c]:
                    for i in range(2 * a, 2 * a + 3):
                        for j in range(2 * b, 2 * b + 3):
                            for k in range(2 * c, 2 * c + 3):
                                out[i, j, k] = 0.0
    sq_edt_inplace(out)
    return out


@njit(cache=True)
def voxel_sq_distance(obst: np.ndarray) -> np.ndarray:
    """Squared distance (voxel units) between voxel centres and the nearest ``obst`` centre."""
    # a loop, not np.where: its broadcasting compiled seconds of numba's own code on a cold start
    nx, ny, nz = obst.shape
    out = np.empty((nx, ny, nz), dtype=np.float32)
    for a in range(nx):
        for b in range(ny):
            for c in range(nz):
                out[a, b, c] = 0.0 if obst[a, b, c] else 1e20
    sq_edt_inplace(out)
    return out


@njit(cache=True, parallel=True)
def sq_edt_inplace(out: np.ndarray) -> None:
    """Exact squared Euclidean distance transform of ``out`` (0 at sites, 1e20 elsewhere).

    Each pass transforms independent 1-D lines (the z pass per x slab, the y pass per x slab,
    the x pass per y slab), so the slabs run on all threads; every line's arithmetic is the same
    as on one thread, so the result is bit-identical at any thread count.
    """
    mx, my, mz = out.shape
    m = max(mx, max(my, mz))
    for i in prange(mx):  # z pass: one x slab per task, its own buffers
        f = np.empty(m, dtype=np.float64)
        d = np.empty(m, dtype=np.float64)
        v = np.empty(m, dtype=np.int64)
        z = np.empty(m + 1, dtype=np.float64)
        for j in range(my):
            for k in range(mz):
                f[k] = out[i, j, k]
            _envelope(f, d, v, z, mz)
            for k in range(mz):
                out[i, j, k] = d[k]
    # the y and x passes work on a block of z columns at a time (cache-friendly strides)
    for i in prange(mx):
        _slab_pass(out[i], m)
    for j in prange(my):
        _slab_pass(out[:, j, :], m)


@njit(cache=True)
def _slab_pass(slab: np.ndarray, m: int) -> None:
    """1-D transforms of every column ``slab[:, t]`` of a 2-D view, in place, a block of 16
    columns at a time (its own buffers: one call per thread)."""
    n, nz = slab.shape
    blk = 16
    f = np.empty(m, dtype=np.float64)
    d = np.empty(m, dtype=np.float64)
    v = np.empty(m, dtype=np.int64)
    z = np.empty(m + 1, dtype=np.float64)
    fb = np.empty((m, blk), dtype=np.float64)
    for k0 in range(0, nz, blk):
        kk = min(blk, nz - k0)
        for a in range(n):
            for t in range(kk):
                fb[a, t] = slab[a, k0 + t]
        for t in range(kk):
            for a in range(n):
                f[a] = fb[a, t]
            _envelope(f, d, v, z, n)
            for a in range(n):
                fb[a, t] = d[a]
        for a in range(n):
            for t in range(kk):
                slab[a, k0 + t] = fb[a, t]


@njit(cache=True)
def node_codes(d2: np.ndarray, thr2: float, sure2: float) -> np.ndarray:
    """Flat ``uint8`` codes of squared distances: 2 at or above ``sure2``, 1 at or above ``thr2``."""
    flat = d2.reshape(-1)
    out = np.zeros(flat.size, dtype=np.uint8)
    for q in range(flat.size):
        x = flat[q]
        if x >= sure2:
            out[q] = 2
        elif x >= thr2:
            out[q] = 1
    return out

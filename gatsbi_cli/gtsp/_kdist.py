"""GTSP kernels, part 1: distances and random numbers (compiled with numba).

``dist(D, i, j)`` is the one way every kernel reads an edge cost: ``D`` is either a dense
(n, n) int64 matrix or a packed float64 coordinate array (TSPLIB formula on coordinates plus
sparse overrides, see :func:`formula_dist`); numba compiles each kernel once per kind of ``D``.
Random numbers: xorshift64* in a (1,) uint64 state ``st``, so results depend on the seed only.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit, types
from numba.extending import overload

_M1 = np.uint64(2685821657736338717)
_S12 = np.uint64(12)
_S25 = np.uint64(25)
_S27 = np.uint64(27)
_S11 = np.uint64(11)
_INV53 = 1.0 / 9007199254740992.0
BIG = np.int64(1) << np.int64(62)


@njit(cache=True)
def rand01(st: np.ndarray) -> float:
    x = st[0]
    x ^= x >> _S12
    x ^= x << _S25
    x ^= x >> _S27
    st[0] = x
    return float((x * _M1) >> _S11) * _INV53


@njit(cache=True)
def randint(st: np.ndarray, k: int) -> int:
    r = int(rand01(st) * k)
    return r if r < k else k - 1


def dist(D, i, j):  # type: ignore[no-untyped-def]
    """Cost of edge i -> j; compiled through the overload below (matrix or formula tuple)."""
    raise NotImplementedError("dist is only callable from compiled code")


def formula_dist(D, i, j):  # type: ignore[no-untyped-def]
    """TSPLIB distance from the packed coordinate array D (see pack_coords in solver.py).

    D rows 0..n-1: x, y, z, has-override flag; rows n..n+K-1: i, j, cost, i*n+j (sorted);
    last row: weight code, n, K. :func:`dense_matrix` inlines it; the kernels call it as one
    compiled function (:data:`_formula_call`) rather than inlining it at each of their ~100
    distance reads, which made numba re-type the body at every call site (minutes of compiling
    the on-the-fly kernels, against seconds now; the costs are the same).
    """
    res = np.int64(-1)
    last = D.shape[0] - 1
    if D[i, 3] != 0.0:
        n = D[last, 1]
        lo = int(n)
        hi = last
        key = i * n + j
        while lo < hi:
            mid = (lo + hi) >> 1
            if D[mid, 3] < key:
                lo = mid + 1
            else:
                hi = mid
        if lo < last and D[lo, 3] == key:
            res = np.int64(D[lo, 2])
    if res < 0:
        wt = D[last, 0]
        dx = D[i, 0] - D[j, 0]
        dy = D[i, 1] - D[j, 1]
        if wt == 4.0:  # GEO (radians already)
            q1 = math.cos(D[i, 1] - D[j, 1])
            q2 = math.cos(dx)
            q3 = math.cos(D[i, 0] + D[j, 0])
            a = min(1.0, max(-1.0, 0.5 * ((1.0 + q1) * q2 - (1.0 - q1) * q3)))
            res = np.int64(6378.388 * math.acos(a) + 1.0)
        elif wt == 3.0:  # ATT
            r = math.sqrt((dx * dx + dy * dy) / 10.0)
            t = math.floor(r + 0.5)
            res = np.int64(t + 1) if t < r else np.int64(t)
        else:
            dz = D[i, 2] - D[j, 2]
            r = math.sqrt(dx * dx + dy * dy + dz * dz)  # z is 0 for 2-D types
            res = np.int64(math.ceil(r)) if wt == 2.0 else np.int64(math.floor(r + 0.5))
    return res


_formula_jit = njit(cache=True, inline="always")(formula_dist)
#: the same distance compiled once and called (not inlined) from the kernels
_formula_call = njit(cache=True)(formula_dist)


@overload(dist, jit_options={"cache": True})  # type: ignore[typeddict-unknown-key]
def _dist_overload(D, i, j):  # type: ignore[no-untyped-def]
    if isinstance(D, types.Array) and isinstance(D.dtype, types.Integer):

        def impl_matrix(D, i, j):  # type: ignore[no-untyped-def]
            return np.int64(D[i, j])  # int32 matrices too: every sum is int64

        return impl_matrix

    def impl_formula(D, i, j):  # type: ignore[no-untyped-def]
        return _formula_call(D, i, j)

    return impl_formula


@njit(cache=True)
def tour_cost(D, seq, vsel, m):  # type: ignore[no-untyped-def]
    if m < 2:
        return np.int64(0)
    c = np.int64(0)
    for k in range(m):
        c += dist(D, vsel[seq[k]], vsel[seq[(k + 1) % m]])
    return c


@njit(cache=True)
def dense_matrix(D, n):  # type: ignore[no-untyped-def]
    out = np.empty((n, n), dtype=np.int64)
    for i in range(n):
        for j in range(n):
            out[i, j] = 0 if i == j else _formula_jit(D, i, j)
    return out


@njit(cache=True)
def set_neighbours_dense(D, set_ptr, set_vert, m, K):  # type: ignore[no-untyped-def]
    """(m, K) nearest sets by minimum vertex distance (both directions)."""
    sd = np.empty((m, m), dtype=np.int64)
    for a in range(m):
        for b in range(m):
            best = BIG
            if a != b:
                for p in range(set_ptr[a], set_ptr[a + 1]):
                    u = set_vert[p]
                    for q in range(set_ptr[b], set_ptr[b + 1]):
                        v = set_vert[q]
                        d = min(dist(D, u, v), dist(D, v, u))
                        if d < best:
                            best = d
            sd[a, b] = best
    # the kk nearest of each row, ties by lower index: a stable sort's first kk, by insertion
    # into a short sorted list (a sort here compiled numba's mergesort: seconds of a cold start)
    kk = min(K, m - 1)
    nbr = np.empty((m, kk), dtype=np.int64)
    bd = np.empty(max(kk, 1), dtype=np.int64)
    for a in range(m):
        c = 0
        for b in range(m):
            if b == a:
                continue
            d = sd[a, b]
            if c == kk and d >= bd[kk - 1]:
                continue
            j = c if c < kk else kk - 1
            while j > 0 and bd[j - 1] > d:
                bd[j] = bd[j - 1]
                nbr[a, j] = nbr[a, j - 1]
                j -= 1
            bd[j] = d
            nbr[a, j] = b
            if c < kk:
                c += 1
    return nbr


@njit(cache=True)
def edge_costs(D, seq, vsel):  # type: ignore[no-untyped-def]
    """(m,) costs of the tour's edges."""
    m = seq.shape[0]
    out = np.empty(m, dtype=np.int64)
    for k in range(m):
        out[k] = dist(D, vsel[seq[k]], vsel[seq[(k + 1) % m]])
    return out

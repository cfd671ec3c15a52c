"""Compiled kernels of the covering model's set cover: photo footprints and greedy choice.

Photos are (position, orientation) pairs: photo ``i * O + o`` is position ``i`` of a visibility
list (:func:`gatsbi_cli.inspect._surface_kernels.visibility_lists`) with orientation ``o``.
"""

from __future__ import annotations

import heapq
import math

import numpy as np
from numba import njit


@njit(cache=True)
def _elevation_bounds(
    axes: np.ndarray, tan_h: float, tan_v: float, n_edge: int = 64
) -> tuple[np.ndarray, np.ndarray]:
    """Bounds ``(O,)`` on the z component of the unit directions inside each frustum: the
    extremes of a linear function over a convex cone of directions lie on its boundary (the
    four edges, sampled ``n_edge`` times each, with a margin) unless the cone holds the pole."""
    n_o = axes.shape[0]
    lo = np.empty(n_o)
    hi = np.empty(n_o)
    for o in range(n_o):
        a = 2.0
        b = -2.0
        for e in range(4):
            for k in range(n_edge + 1):
                t = -1.0 + 2.0 * k / n_edge
                x = tan_h * (t if e < 2 else (1.0 if e == 2 else -1.0))
                y = tan_v * (t if e >= 2 else (1.0 if e == 0 else -1.0))
                vz = axes[o, 0, 2] + x * axes[o, 1, 2] + y * axes[o, 2, 2]
                vz /= math.sqrt(1.0 + x * x + y * y)
                a = min(a, vz)
                b = max(b, vz)
        # the pole inside the cone: straight up/down seen from the camera's axes
        for sgn in (-1.0, 1.0):
            z = sgn * axes[o, 0, 2]
            x = abs(sgn * axes[o, 1, 2])
            if z > 0 and x <= tan_h * z and abs(sgn * axes[o, 2, 2]) <= tan_v * z:
                if sgn < 0:
                    a = -1.0
                else:
                    b = 1.0
        lo[o] = a - 0.02
        hi[o] = b + 0.02
    return lo, hi


@njit(cache=True)
def photo_lists(
    ptr: np.ndarray,
    face: np.ndarray,
    dirs: np.ndarray,
    axes: np.ndarray,
    tan_h: float,
    tan_v: float,
) -> tuple[np.ndarray, np.ndarray]:
    """Faces in the frustum of every (position, orientation) photo: CSR over photo
    ``i * O + o``: ``pptr (P*O+1,)``, ``pface (K,)``.

    Only the orientations whose frustum spans the sight line's elevation
    (:func:`_elevation_bounds`) are tested."""
    n_p = ptr.shape[0] - 1
    n_o = axes.shape[0]
    s_lo, s_hi = _elevation_bounds(axes, tan_h, tan_v)
    pptr = np.zeros(n_p * n_o + 1, dtype=np.int64)
    cap = max(1024, face.shape[0] * 4)
    pface = np.empty(cap, dtype=np.int64)
    n = 0
    inside = np.zeros((0, n_o), dtype=np.bool_)
    for i in range(n_p):
        m = ptr[i + 1] - ptr[i]
        if inside.shape[0] < m:
            inside = np.zeros((2 * m, n_o), dtype=np.bool_)
        for t in range(m):
            q = ptr[i] + t
            dx = dirs[q, 0]
            dy = dirs[q, 1]
            dz = dirs[q, 2]
            for o in range(n_o):
                inside[t, o] = False
                if dz < s_lo[o] or dz > s_hi[o]:
                    continue
                z = dx * axes[o, 0, 0] + dy * axes[o, 0, 1] + dz * axes[o, 0, 2]
                if z <= 0:
                    continue
                x = dx * axes[o, 1, 0] + dy * axes[o, 1, 1] + dz * axes[o, 1, 2]
                if abs(x) > tan_h * z:
                    continue
                y = dx * axes[o, 2, 0] + dy * axes[o, 2, 1] + dz * axes[o, 2, 2]
                if abs(y) > tan_v * z:
                    continue
                inside[t, o] = True
        for o in range(n_o):
            for t in range(m):
                if inside[t, o]:
                    if n >= pface.shape[0]:
                        grown = np.empty(2 * pface.shape[0], dtype=np.int64)
                        for q in range(n):  # no slice copy: it compiles string code
                            grown[q] = pface[q]
                        pface = grown
                    pface[n] = face[ptr[i] + t]
                    n += 1
            pptr[i * n_o + o + 1] = n
    return pptr, pface[:n].copy()


@njit(cache=True)
def greedy_sets(
    pptr: np.ndarray,
    pface: np.ndarray,
    weight: np.ndarray,
    covered: np.ndarray,
    min_gain: float,
    max_photos: int,
) -> np.ndarray:
    """Greedy weighted set cover over the photo lists of :func:`photo_lists`: take the photo with
    the most uncovered weight (the lowest index among equals) until the best gain is below
    ``min_gain``. Gains are kept exact through a face -> photos index and only decrease, so a
    heap of possibly stale gains finds the best photo lazily. ``covered (F,)`` is updated in
    place; returns the photo indices."""
    n_ph = pptr.shape[0] - 1
    n_f = weight.shape[0]
    fcount = np.zeros(n_f + 1, dtype=np.int64)
    for q in range(pface.shape[0]):
        fcount[pface[q] + 1] += 1
    for f in range(n_f):
        fcount[f + 1] += fcount[f]
    fphoto = np.empty(pface.shape[0], dtype=np.int64)
    fill = fcount[:-1].copy()
    gain = np.zeros(n_ph, dtype=np.float64)
    for j in range(n_ph):
        for q in range(pptr[j], pptr[j + 1]):
            f = pface[q]
            fphoto[fill[f]] = j
            fill[f] += 1
            if not covered[f]:
                gain[j] += weight[f]
    heap = [(-gain[j], j) for j in range(n_ph) if gain[j] >= min_gain]
    heapq.heapify(heap)
    out = np.empty(max_photos, dtype=np.int64)
    n = 0
    while n < max_photos and len(heap) > 0:
        key, j = heapq.heappop(heap)
        if -key != gain[j]:  # stale: the photo lost gain since it was pushed
            if gain[j] >= min_gain:
                heapq.heappush(heap, (-gain[j], j))
            continue
        out[n] = j
        n += 1
        for q in range(pptr[j], pptr[j + 1]):
            f = pface[q]
            if covered[f]:
                continue
            covered[f] = True
            w = weight[f]
            for r in range(fcount[f], fcount[f + 1]):
                gain[fphoto[r]] -= w
        gain[j] = 0.0
    return out[:n].copy()


@njit(cache=True)
def alternatives(
    pptr: np.ndarray,
    pface: np.ndarray,
    weight: np.ndarray,
    cnt: np.ndarray,
    chosen: np.ndarray,
    nb_ptr: np.ndarray,
    nb_idx: np.ndarray,
    pos: np.ndarray,
    n_o: int,
    share: float,
    kmax: int,
) -> np.ndarray:
    """Per chosen photo ``chosen[c]``, up to ``kmax`` photos of other positions
    (``nb_idx[nb_ptr[c]:nb_ptr[c+1]]``, the best orientation of each) that see at least ``share``
    of the weight of the faces only that photo covers (``cnt == 1``), best share first, then
    nearest (positions ``pos (P, 3)``). Returns photo ids ``(C, kmax)``, -1 where none."""
    n_c = chosen.shape[0]
    out = np.full((n_c, kmax), -1, dtype=np.int64)
    mark = np.zeros(weight.shape[0], dtype=np.bool_)
    best_g = np.empty(kmax, dtype=np.float64)
    best_d = np.empty(kmax, dtype=np.float64)
    for c in range(n_c):
        j = chosen[c]
        p0 = j // n_o
        tot = 0.0
        for q in range(pptr[j], pptr[j + 1]):
            f = pface[q]
            if cnt[f] == 1 and weight[f] > 0:
                mark[f] = True
                tot += weight[f]
        if tot > 0:
            best_g[:] = -1.0
            best_d[:] = 0.0
            for r in range(nb_ptr[c], nb_ptr[c + 1]):
                p = nb_idx[r]
                if p == p0:
                    continue
                g_p = -1.0
                j_p = -1
                for o in range(n_o):
                    j2 = p * n_o + o
                    g = 0.0
                    for q in range(pptr[j2], pptr[j2 + 1]):
                        if mark[pface[q]]:
                            g += weight[pface[q]]
                    if g > g_p:
                        g_p = g
                        j_p = j2
                if g_p < share * tot:
                    continue
                dd = 0.0
                for a in range(3):
                    dd += (pos[p, a] - pos[p0, a]) ** 2
                # insert into the best list (share first, then distance)
                k = kmax
                while k > 0 and (
                    best_g[k - 1] < g_p or (best_g[k - 1] == g_p and best_d[k - 1] > dd)
                ):
                    k -= 1
                if k >= kmax:
                    continue
                for m in range(kmax - 1, k, -1):
                    best_g[m] = best_g[m - 1]
                    best_d[m] = best_d[m - 1]
                    out[c, m] = out[c, m - 1]
                best_g[k] = g_p
                best_d[k] = dd
                out[c, k] = j_p
        for q in range(pptr[j], pptr[j + 1]):
            mark[pface[q]] = False
    return out

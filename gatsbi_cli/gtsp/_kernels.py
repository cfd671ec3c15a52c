"""Compiled (numba) hot loops of the GTSP large-neighbourhood search.

Imported only by :mod:`gatsbi_cli.gtsp.solver`. Conventions: sets are 0..m-1, vertices 0..n-1;
a tour is ``seq`` (m,) int64 set order plus ``vsel`` (m,) int64 chosen vertex *per set*;
``pos`` (m,) int64 is the inverse of ``seq``. Distances go through ``dist(D, i, j)`` where
``D`` is either a dense (n, n) int64 matrix or a packed float64 coordinate array (TSPLIB
formula on coordinates plus sparse overrides, see :func:`formula_dist`). Each kernel is compiled
once per kind of ``D``; one plain array (no tuple of arrays) keeps calls cheap.
Random numbers: xorshift64* in a (1,) uint64 state, so results depend on the seed only.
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

#: Cap on the sets removed per trial, so a trial costs O(MAX_REMOVE^2), not O(m^2), on big m.
MAX_REMOVE = 80
#: Above this many sets, the full layered shortest path runs on REOPT_EVERY_M / m of the trials.
REOPT_EVERY_M = 400
# heuristic menu sizes (solver.py mirrors them)
N_REMOVAL = 3  # worst, segment, distance
N_INSERT = 8  # (random, cheapest, nearest, farthest) x (no noise, noise)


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
    last row: weight code, n, K. Inlined where used, with no calls inside: a numba call with an
    array argument costs more than the distance itself.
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


@overload(dist, inline="always", jit_options={"cache": True})  # type: ignore[typeddict-unknown-key]
def _dist_overload(D, i, j):  # type: ignore[no-untyped-def]
    if isinstance(D, types.Array) and isinstance(D.dtype, types.Integer):

        def impl_matrix(D, i, j):  # type: ignore[no-untyped-def]
            return D[i, j]

        return impl_matrix
    return formula_dist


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
    kk = min(K, m - 1)
    nbr = np.empty((m, kk), dtype=np.int64)
    for a in range(m):
        order = np.argsort(sd[a], kind="mergesort")
        c = 0
        for t in order:
            if t != a:
                nbr[a, c] = t
                c += 1
                if c == kk:
                    break
    return nbr


# ---------------------------------------------------------------------------------------------
# layered shortest path: best vertices for a fixed set order
# ---------------------------------------------------------------------------------------------
@njit(cache=True)
def reopt(D, seq, vsel, m, set_ptr, set_vert, dp, par):  # type: ignore[no-untyped-def]
    """Re-choose every set's vertex optimally for the order ``seq``; return the new cost.

    dp (n,) int64 and par (n,) int64 are work buffers indexed by vertex.
    """
    if m < 2:
        return np.int64(0)
    p0 = 0
    smin = set_ptr[seq[0] + 1] - set_ptr[seq[0]]
    for k in range(1, m):
        s = seq[k]
        sz = set_ptr[s + 1] - set_ptr[s]
        if sz < smin:
            smin = sz
            p0 = k
    s0 = seq[p0]
    best_total = BIG
    best = np.empty(m, dtype=np.int64)
    for a in range(set_ptr[s0], set_ptr[s0 + 1]):
        u = set_vert[a]
        prev_s = s0
        for k in range(1, m):
            s = seq[(p0 + k) % m]
            for q in range(set_ptr[s], set_ptr[s + 1]):
                v = set_vert[q]
                bv = BIG
                bp = -1
                if k == 1:
                    bv = dist(D, u, v)
                    bp = u
                else:
                    for p in range(set_ptr[prev_s], set_ptr[prev_s + 1]):
                        w = set_vert[p]
                        c = dp[w] + dist(D, w, v)
                        if c < bv:
                            bv = c
                            bp = w
                dp[v] = bv
                par[v] = bp
            prev_s = s
        bl = BIG
        bw = -1
        for p in range(set_ptr[prev_s], set_ptr[prev_s + 1]):
            w = set_vert[p]
            c = dp[w] + dist(D, w, u)
            if c < bl:
                bl = c
                bw = w
        if bl < best_total:
            best_total = bl
            w = bw
            for k in range(m - 1, 0, -1):
                best[k] = w
                w = par[w]
            best[0] = u
    for k in range(m):
        vsel[seq[(p0 + k) % m]] = best[k]
    return best_total


# ---------------------------------------------------------------------------------------------
# local search on the array tour: vertex moves, or-opt (1-3 sets, both orientations), 2-opt
# ---------------------------------------------------------------------------------------------
@njit(cache=True)
def _activate(s, active, stack, top):  # type: ignore[no-untyped-def]
    if not active[s]:
        active[s] = True
        stack[top] = s
        top += 1
    return top


@njit(cache=True)
def _reverse(seq, pos, m, i, j):  # type: ignore[no-untyped-def]
    """Reverse the cyclic segment of positions i..j (inclusive, going forward)."""
    ln = (j - i) % m + 1
    if 2 * ln > m:  # reversing the complement gives the same cycle (symmetric costs)
        i, j = (j + 1) % m, (i - 1) % m
        ln = m - ln
    for k in range(ln // 2):
        a = (i + k) % m
        b = (j - k) % m
        sa = seq[a]
        sb = seq[b]
        seq[a] = sb
        seq[b] = sa
        pos[sb] = a
        pos[sa] = b


@njit(cache=True, inline="always")
def _seg_cost(D, seq, vsel, m, i, L, rev):  # type: ignore[no-untyped-def]
    c = np.int64(0)
    for k in range(L - 1):
        a = vsel[seq[(i + k) % m]]
        b = vsel[seq[(i + k + 1) % m]]
        c += dist(D, b, a) if rev else dist(D, a, b)
    return c


@njit(cache=True)
def _move_segment(seq, pos, m, i, L, t_after, rev, tmp):  # type: ignore[no-untyped-def]
    """Move the L sets at positions i.. to just after set ``t_after`` (reversed if rev)."""
    seg = tmp[:L].copy()
    for k in range(L):
        seg[k] = seq[(i + k) % m]
    c = 0
    # the remaining sets in order starting after the segment
    for k in range(m - L):
        s = seq[(i + L + k) % m]
        tmp[c] = s
        c += 1
        if s == t_after:
            for q in range(L):
                tmp[c] = seg[L - 1 - q] if rev else seg[q]
                c += 1
    for k in range(m):
        seq[k] = tmp[k]
        pos[tmp[k]] = k


@njit(cache=True)
def local_search(  # type: ignore[no-untyped-def]
    D, seq, vsel, pos, m, cost, nbr, set_ptr, set_vert, sym, active, stack, top, tmp, max_moves
):
    """First-improvement local search over the active sets; returns the new cost."""
    kk = nbr.shape[1]
    moves = 0
    while top > 0 and moves < max_moves:
        top -= 1
        s = stack[top]
        active[s] = False
        if m < 3:
            continue
        improved = True
        while improved and moves < max_moves:
            improved = False
            i = pos[s]
            p = vsel[seq[(i - 1) % m]]
            q = vsel[seq[(i + 1) % m]]
            v0 = vsel[s]
            # vertex move
            base = dist(D, p, v0) + dist(D, v0, q)
            bv = v0
            bc = base
            for a in range(set_ptr[s], set_ptr[s + 1]):
                v = set_vert[a]
                c = dist(D, p, v) + dist(D, v, q)
                if c < bc:
                    bc = c
                    bv = v
            if bv != v0:
                vsel[s] = bv
                cost += bc - base
                moves += 1
                top = _activate(seq[(i - 1) % m], active, stack, top)
                top = _activate(seq[(i + 1) % m], active, stack, top)
                improved = True
                continue
            # 2-opt (symmetric only): s's successor edge / predecessor edge with neighbours' edges
            if sym and m >= 4:
                a = vsel[s]
                b = q
                dab = dist(D, a, b)
                pa = p
                dpa = dist(D, pa, a)
                for r in range(kk):
                    t = nbr[s, r]
                    j = pos[t]
                    c = vsel[t]
                    dn = vsel[seq[(j + 1) % m]]
                    g1 = dist(D, a, c) - dab
                    if g1 < 0 and j != (i + 1) % m and (j + 1) % m != i:
                        delta = g1 + dist(D, b, dn) - dist(D, c, dn)
                        if delta < 0:
                            # edges (i,i+1),(j,j+1) -> (a,c),(b,dn): reverse i+1..j
                            _reverse(seq, pos, m, (i + 1) % m, j)
                            cost += delta
                            improved = True
                    if not improved:
                        dp_ = vsel[seq[(j - 1) % m]]
                        g2 = dist(D, c, a) - dpa
                        if g2 < 0 and j != (i - 1) % m and (j - 1) % m != i:
                            delta = g2 + dist(D, dp_, pa) - dist(D, dp_, c)
                            if delta < 0:
                                # edges (i-1,i),(j-1,j) -> (c,a),(dp,pa): reverse j..i-1
                                _reverse(seq, pos, m, j, (i - 1) % m)
                                cost += delta
                                improved = True
                    if improved:
                        moves += 1
                        top = _activate(t, active, stack, top)
                        top = _activate(seq[(pos[t] - 1) % m], active, stack, top)
                        top = _activate(seq[(pos[t] + 1) % m], active, stack, top)
                        top = _activate(seq[(pos[s] - 1) % m], active, stack, top)
                        top = _activate(seq[(pos[s] + 1) % m], active, stack, top)
                        break
                if improved:
                    continue
            # or-opt: segments of 1..3 sets starting or ending at s
            for L in range(1, 4):
                if m - 2 < L:
                    break
                for side in range(2 if L > 1 else 1):
                    i0 = pos[s] if side == 0 else (pos[s] - L + 1) % m
                    sf = seq[i0]
                    sl = seq[(i0 + L - 1) % m]
                    pv = vsel[seq[(i0 - 1) % m]]
                    nv = vsel[seq[(i0 + L) % m]]
                    fv = vsel[sf]
                    lv = vsel[sl]
                    inner_f = _seg_cost(D, seq, vsel, m, i0, L, False)
                    rem_gain = dist(D, pv, fv) + inner_f + dist(D, lv, nv) - dist(D, pv, nv)
                    if rem_gain <= 0:
                        continue
                    inner_r = inner_f if sym else _seg_cost(D, seq, vsel, m, i0, L, True)
                    bdelta = np.int64(0)
                    bt = -1
                    brev = False
                    bvx = -1
                    for end in range(2):
                        src = sf if end == 0 else sl
                        for r in range(kk):
                            t = nbr[src, r]
                            jt = pos[t]
                            if (jt - i0) % m < L:
                                continue
                            for side2 in range(2):
                                # insert between x -> y in the tour without the segment
                                if side2 == 0:
                                    x = t
                                    y = seq[(jt + 1) % m]
                                    if (jt + 1 - i0) % m < L:
                                        continue
                                else:
                                    y = t
                                    x = seq[(jt - 1) % m]
                                    if (jt - 1 - i0) % m < L:
                                        continue
                                xv = vsel[x]
                                yv = vsel[y]
                                dxy = dist(D, xv, yv)
                                if L == 1:
                                    for a in range(set_ptr[sf], set_ptr[sf + 1]):
                                        v = set_vert[a]
                                        dl = dist(D, xv, v) + dist(D, v, yv) - dxy
                                        delta = dl - rem_gain
                                        if delta < bdelta:
                                            bdelta = delta
                                            bt = x
                                            brev = False
                                            bvx = v
                                else:
                                    for rv in range(2):
                                        if rv == 0:
                                            dl = dist(D, xv, fv) + inner_f + dist(D, lv, yv) - dxy
                                        else:
                                            dl = dist(D, xv, lv) + inner_r + dist(D, fv, yv) - dxy
                                        delta = dl - rem_gain
                                        if delta < bdelta:
                                            bdelta = delta
                                            bt = x
                                            brev = rv == 1
                    if bt >= 0:
                        if L == 1:
                            vsel[sf] = bvx
                        old_p = seq[(i0 - 1) % m]
                        old_n = seq[(i0 + L) % m]
                        _move_segment(seq, pos, m, i0, L, bt, brev, tmp)
                        cost += bdelta
                        moves += 1
                        top = _activate(old_p, active, stack, top)
                        top = _activate(old_n, active, stack, top)
                        top = _activate(bt, active, stack, top)
                        top = _activate(seq[(pos[sf] - 1) % m], active, stack, top)
                        top = _activate(seq[(pos[sf] + 1) % m], active, stack, top)
                        top = _activate(seq[(pos[sl] - 1) % m], active, stack, top)
                        top = _activate(seq[(pos[sl] + 1) % m], active, stack, top)
                        top = _activate(sf, active, stack, top)
                        top = _activate(sl, active, stack, top)
                        improved = True
                        break
                if improved:
                    break
    # drain any leftover activity (max_moves reached)
    while top > 0:
        top -= 1
        active[stack[top]] = False
    return cost


# ---------------------------------------------------------------------------------------------
# insertion on a linked-list partial tour
# ---------------------------------------------------------------------------------------------
@njit(cache=True, inline="always")
def _try_gap(  # type: ignore[no-untyped-def]
    D, s, a, b, vsel, set_ptr, set_vert, noise, st, bd, ba, bv, near
):
    """Try every vertex of set s between tour sets a and b: the running best (delta, after_set,
    vertex) and nearest distance, updated."""
    av = vsel[a]
    bvv = vsel[b]
    dab = dist(D, av, bvv)
    for q in range(set_ptr[s], set_ptr[s + 1]):
        v = set_vert[q]
        dd = dist(D, av, v)
        c = float(dd + dist(D, v, bvv) - dab)
        if noise > 0.0:
            c += abs(c) * noise * (2.0 * rand01(st) - 1.0)
        if c < bd:
            bd = c
            ba = a
            bv = v
        if dd < near:
            near = dd
    return bd, ba, bv, near


@njit(cache=True)
def _scan_set(  # type: ignore[no-untyped-def]
    D, s, nxt, prv, vsel, in_tour, ntour, head, nbr, set_ptr, set_vert, noise, st, out
):
    """Best insertion of set s: out = (delta, after_set, vertex, nearest_dist) (noisy delta)."""
    bd = 1e300
    ba = -1
    bv = -1
    near = BIG
    kk = nbr.shape[1]
    cnt = 0
    for r in range(kk):
        if in_tour[nbr[s, r]]:
            cnt += 1
    if ntour == 1:
        a = head
        av = vsel[a]
        for q in range(set_ptr[s], set_ptr[s + 1]):
            v = set_vert[q]
            dd = dist(D, av, v)
            c = float(dd + dist(D, v, av))
            if noise > 0.0:
                c *= 1.0 + noise * (2.0 * rand01(st) - 1.0)
            if c < bd:
                bd = c
                ba = a
                bv = v
            if dd < near:
                near = dd
    elif cnt >= 1 and ntour > 2 * kk:
        for r in range(kk):
            t = nbr[s, r]
            if not in_tour[t]:
                continue
            for side in range(2):
                a = prv[t] if side == 0 else t
                bd, ba, bv, near = _try_gap(
                    D, s, a, nxt[a], vsel, set_ptr, set_vert, noise, st, bd, ba, bv, near
                )
    else:
        a = head
        for _ in range(ntour):
            b = nxt[a]
            bd, ba, bv, near = _try_gap(
                D, s, a, b, vsel, set_ptr, set_vert, noise, st, bd, ba, bv, near
            )
            a = b
    out[0] = bd
    out[1] = ba
    out[2] = bv
    out[3] = near


@njit(cache=True)
def insert_sets(  # type: ignore[no-untyped-def]
    D, removed, nrem, nxt, prv, vsel, in_tour, ntour, head, nbr, set_ptr, set_vert, how, noise, st
):
    """Insert the ``nrem`` sets of ``removed`` into the linked tour by heuristic ``how``.

    how: 0 random order, 1 cheapest, 2 nearest, 3 farthest. Returns the new tour size.
    """
    out = np.empty(4)
    if how == 0:
        for k in range(nrem - 1, 0, -1):
            r = randint(st, k + 1)
            tmp = removed[k]
            removed[k] = removed[r]
            removed[r] = tmp
        for k in range(nrem):
            s = removed[k]
            if ntour == 0:
                vsel[s] = set_vert[set_ptr[s] + randint(st, set_ptr[s + 1] - set_ptr[s])]
                nxt[s] = s
                prv[s] = s
                head = s
            else:
                _scan_set(
                    D,
                    s,
                    nxt,
                    prv,
                    vsel,
                    in_tour,
                    ntour,
                    head,
                    nbr,
                    set_ptr,
                    set_vert,
                    noise,
                    st,
                    out,
                )
                a = np.int64(out[1])
                vsel[s] = np.int64(out[2])
                b = nxt[a]
                nxt[a] = s
                prv[s] = a
                nxt[s] = b
                prv[b] = s
            in_tour[s] = True
            ntour += 1
        return ntour
    key = np.empty(nrem)
    bdel = np.empty(nrem)
    ba = np.empty(nrem, dtype=np.int64)
    bvx = np.empty(nrem, dtype=np.int64)
    left = nrem
    if ntour == 0:
        k = randint(st, nrem)
        s = removed[k]
        vsel[s] = set_vert[set_ptr[s] + randint(st, set_ptr[s + 1] - set_ptr[s])]
        nxt[s] = s
        prv[s] = s
        head = s
        in_tour[s] = True
        ntour = 1
        removed[k] = removed[left - 1]
        left -= 1
    for k in range(left):
        s = removed[k]
        _scan_set(
            D, s, nxt, prv, vsel, in_tour, ntour, head, nbr, set_ptr, set_vert, noise, st, out
        )
        bdel[k] = out[0]
        ba[k] = np.int64(out[1])
        bvx[k] = np.int64(out[2])
        key[k] = out[3]
    while left > 0:
        pick = 0
        if how == 1:
            for k in range(1, left):
                if bdel[k] < bdel[pick]:
                    pick = k
        elif how == 2:
            for k in range(1, left):
                if key[k] < key[pick]:
                    pick = k
        else:
            for k in range(1, left):
                if key[k] > key[pick]:
                    pick = k
        s = removed[pick]
        a = ba[pick]
        v = bvx[pick]
        vsel[s] = v
        b = nxt[a]
        nxt[a] = s
        prv[s] = a
        nxt[s] = b
        prv[b] = s
        in_tour[s] = True
        ntour += 1
        left -= 1
        removed[pick] = removed[left]
        bdel[pick] = bdel[left]
        ba[pick] = ba[left]
        bvx[pick] = bvx[left]
        key[pick] = key[left]
        removed[left] = s
        av = vsel[a]
        bv_ = vsel[b]
        for k in range(left):
            r = removed[k]
            if ba[k] == a or ntour == 2:
                _scan_set(
                    D,
                    r,
                    nxt,
                    prv,
                    vsel,
                    in_tour,
                    ntour,
                    head,
                    nbr,
                    set_ptr,
                    set_vert,
                    noise,
                    st,
                    out,
                )
                bdel[k] = out[0]
                ba[k] = np.int64(out[1])
                bvx[k] = np.int64(out[2])
                key[k] = out[3]
                continue
            d_av = dist(D, av, v)
            d_vb = dist(D, v, bv_)
            for q in range(set_ptr[r], set_ptr[r + 1]):
                w = set_vert[q]
                dvw = dist(D, v, w)
                c1 = float(dist(D, av, w) + dist(D, w, v) - d_av)
                c2 = float(dvw + dist(D, w, bv_) - d_vb)
                if noise > 0.0:
                    c1 += abs(c1) * noise * (2.0 * rand01(st) - 1.0)
                    c2 += abs(c2) * noise * (2.0 * rand01(st) - 1.0)
                if c1 < bdel[k]:
                    bdel[k] = c1
                    ba[k] = a
                    bvx[k] = w
                if c2 < bdel[k]:
                    bdel[k] = c2
                    ba[k] = s
                    bvx[k] = w
                if dvw < key[k]:
                    key[k] = dvw
    return ntour


# ---------------------------------------------------------------------------------------------
# one LNS trial and a chunk of trials
# ---------------------------------------------------------------------------------------------
@njit(cache=True)
def _remove(  # type: ignore[no-untyped-def]
    D, seq, vsel, m, k, how, nbr, st, removed, is_rem, gains
):
    """Choose k sets to remove from the array tour; fills removed[:k], marks is_rem."""
    if how == 1 or m <= 3:  # segment
        i = randint(st, m)
        for q in range(k):
            s = seq[(i + q) % m]
            removed[q] = s
            is_rem[s] = True
        return
    if how == 0:  # worst: randomized by u^3 over the sorted removal gains
        for p in range(m):
            a = vsel[seq[(p - 1) % m]]
            v = vsel[seq[p]]
            b = vsel[seq[(p + 1) % m]]
            gains[p] = -float(dist(D, a, v) + dist(D, v, b) - dist(D, a, b))
        order = np.argsort(gains[:m])
        c = 0
        while c < k:
            u = rand01(st)
            idx = int(u * u * u * m)
            if idx >= m:
                idx = m - 1
            while is_rem[seq[order[idx]]]:
                idx = (idx + 1) % m
            s = seq[order[idx]]
            removed[c] = s
            is_rem[s] = True
            c += 1
        return
    # distance (related) removal around a random seed set
    s0 = seq[randint(st, m)]
    removed[0] = s0
    is_rem[s0] = True
    c = 1
    kk = nbr.shape[1]
    while c < k:
        r = removed[randint(st, c)]
        got = -1
        for q in range(kk):
            t = nbr[r, q]
            if not is_rem[t] and rand01(st) < 0.8:
                got = t
                break
        if got < 0:
            rv = vsel[r]
            bd = BIG
            for p in range(m):
                t = seq[p]
                if not is_rem[t]:
                    d = dist(D, rv, vsel[t])
                    if d < bd:
                        bd = d
                        got = t
        removed[c] = got
        is_rem[got] = True
        c += 1


@njit(cache=True)
def _pick(w, st):  # type: ignore[no-untyped-def]
    tot = 0.0
    for x in w:
        tot += x
    u = rand01(st) * tot
    acc = 0.0
    for k in range(w.shape[0]):
        acc += w[k]
        if u < acc:
            return k
    return w.shape[0] - 1


@njit(cache=True)
def lns_chunk(  # type: ignore[no-untyped-def]
    D,
    set_ptr,
    set_vert,
    nbr,
    sym,
    cur_seq,
    cur_vsel,
    best_seq,
    best_vsel,
    fstate,
    istate,
    wrem,
    wins,
    st,
    ntrials,
    work,
):
    """Run ``ntrials`` LNS trials from the current tour with simulated annealing.

    fstate: [temperature, cooling factor, cur_cost, best_cost, max_removal_frac, use local
    search (0/1), removal-size exponent p (k = 1 + u^p * kmax), noise of the noisy insertions];
    istate: [trials_done, improvements]. Weights wrem (3,), wins (8,) adapt in place.
    work: (seq, vsel, pos, nxt, prv, in_tour(uint8), is_rem(uint8), removed, active(uint8),
    stack, tmp, dp, par, gains) buffers.
    """
    m = cur_seq.shape[0]
    seq, vsel, pos, nxt, prv, in_tour, is_rem, removed, active, stack, tmp, dp, par, gains = work
    temp = fstate[0]
    cool = fstate[1]
    cur_cost = np.int64(fstate[2])
    best_cost = np.int64(fstate[3])
    kmax = max(1, min(int(fstate[4] * m), MAX_REMOVE))
    use_ls = fstate[5] > 0.0
    kpow = fstate[6]
    noise_hi = fstate[7]
    srem = np.zeros(wrem.shape[0])
    nrem_used = np.zeros(wrem.shape[0])
    sins = np.zeros(wins.shape[0])
    nins_used = np.zeros(wins.shape[0])
    for _trial in range(ntrials):
        u = rand01(st)
        k = 1 + int(u**kpow * kmax)
        if k > m - 1:
            k = m - 1
        if k < 1:
            k = 1
        hr = _pick(wrem, st)
        hi = _pick(wins, st)
        for q in range(m):
            vsel[q] = cur_vsel[q]
        _remove(D, cur_seq, vsel, m, k, hr, nbr, st, removed, is_rem, gains)
        # linked list of the remaining sets
        first = -1
        last = -1
        ntour = 0
        for q in range(m):
            s = cur_seq[q]
            if is_rem[s]:
                in_tour[s] = False
                continue
            in_tour[s] = True
            if first < 0:
                first = s
            else:
                nxt[last] = s
                prv[s] = last
            last = s
            ntour += 1
        if ntour > 0:
            nxt[last] = first
            prv[first] = last
        noise = 0.0 if hi < 4 else noise_hi
        ntour = insert_sets(
            D,
            removed,
            k,
            nxt,
            prv,
            vsel,
            in_tour,
            ntour,
            first if first >= 0 else 0,
            nbr,
            set_ptr,
            set_vert,
            hi % 4,
            noise,
            st,
        )
        # back to arrays
        s = removed[0]
        for q in range(m):
            seq[q] = s
            pos[s] = q
            s = nxt[s]
        cost = tour_cost(D, seq, vsel, m)
        top = 0
        for q in range(k):
            r = removed[q]
            is_rem[r] = False
            top = _activate(r, active, stack, top)
            top = _activate(prv[r], active, stack, top)
            top = _activate(nxt[r], active, stack, top)
        if use_ls:
            cost = local_search(
                D,
                seq,
                vsel,
                pos,
                m,
                cost,
                nbr,
                set_ptr,
                set_vert,
                sym,
                active,
                stack,
                top,
                tmp,
                50 * m,
            )
        else:
            while top > 0:
                top -= 1
                active[stack[top]] = False
        # the layered shortest path costs O(m) per trial: on big instances run it on a share
        # of the trials only (local vertex moves keep the other trials' vertices good)
        n_reopt = 3 if use_ls else 1
        if m > REOPT_EVERY_M and rand01(st) * m >= REOPT_EVERY_M:
            n_reopt = 0
        for _rep in range(n_reopt):
            for q in range(m):
                tmp[q] = vsel[q]
            c2 = reopt(D, seq, vsel, m, set_ptr, set_vert, dp, par)
            if c2 >= cost:
                for q in range(m):
                    vsel[q] = tmp[q]
                break
            cost = c2
            if not use_ls:
                break
            top = 0
            for q in range(m):
                if vsel[q] != tmp[q]:
                    top = _activate(q, active, stack, top)
            cost = local_search(
                D,
                seq,
                vsel,
                pos,
                m,
                cost,
                nbr,
                set_ptr,
                set_vert,
                sym,
                active,
                stack,
                top,
                tmp,
                50 * m,
            )
        score = 0.0
        accept = False
        if cost < cur_cost:
            accept = True
            score = 1.0
        elif temp > 0.0 and rand01(st) < math.exp(-(cost - cur_cost) / temp):
            accept = True
            score = 0.3 if cost != cur_cost else 0.05
        if accept:
            for q in range(m):
                cur_seq[q] = seq[q]
                cur_vsel[q] = vsel[q]
            cur_cost = cost
            if cost < best_cost:
                best_cost = cost
                score = 3.0
                istate[1] += 1
                for q in range(m):
                    best_seq[q] = seq[q]
                    best_vsel[q] = vsel[q]
        srem[hr] += score
        nrem_used[hr] += 1.0
        sins[hi] += score
        nins_used[hi] += 1.0
        temp *= cool
        istate[0] += 1
    for h in range(wrem.shape[0]):
        if nrem_used[h] > 0:
            wrem[h] = max(0.05, 0.8 * wrem[h] + 0.2 * srem[h] / nrem_used[h])
    for h in range(wins.shape[0]):
        if nins_used[h] > 0:
            wins[h] = max(0.05, 0.8 * wins[h] + 0.2 * sins[h] / nins_used[h])
    fstate[0] = temp
    fstate[2] = float(cur_cost)
    fstate[3] = float(best_cost)


@njit(cache=True)
def nearest_neighbour(D, set_ptr, set_vert, nbr, st, seq, vsel):  # type: ignore[no-untyped-def]
    """Greedy nearest-neighbour set order from a random set (neighbour lists, global fallback)."""
    m = seq.shape[0]
    seen = np.zeros(m, dtype=np.bool_)
    s = randint(st, m)
    v = set_vert[set_ptr[s] + randint(st, set_ptr[s + 1] - set_ptr[s])]
    for q in range(m):
        seq[q] = s
        vsel[s] = v
        seen[s] = True
        if q == m - 1:
            break
        bd = BIG
        bs = -1
        bv = -1
        for r in range(nbr.shape[1]):
            t = nbr[s, r]
            if seen[t]:
                continue
            for a in range(set_ptr[t], set_ptr[t + 1]):
                w = set_vert[a]
                d = dist(D, v, w)
                if d < bd:
                    bd = d
                    bs = t
                    bv = w
        if bs < 0:
            for t in range(m):
                if seen[t]:
                    continue
                for a in range(set_ptr[t], set_ptr[t + 1]):
                    w = set_vert[a]
                    d = dist(D, v, w)
                    if d < bd:
                        bd = d
                        bs = t
                        bv = w
        s = bs
        v = bv


@njit(cache=True)
def construct(D, set_ptr, set_vert, nbr, sym, how, st, work):  # type: ignore[no-untyped-def]
    """A new tour, then local search + layered shortest path; returns (seq, vsel, cost).

    how 0..3: insertion of every set in random/cheapest/nearest/farthest order (m <= 1000);
    larger instances start from a nearest-neighbour order (insertion would cost O(m^2)).
    """
    seq, vsel, pos, nxt, prv, in_tour, is_rem, removed, active, stack, tmp, dp, par, gains = work
    m = seq.shape[0]
    if m > 1000:
        nearest_neighbour(D, set_ptr, set_vert, nbr, st, seq, vsel)
        return polish(D, set_ptr, set_vert, nbr, sym, seq.copy(), vsel.copy(), work)
    for q in range(m):
        removed[q] = q
        in_tour[q] = False
    insert_sets(D, removed, m, nxt, prv, vsel, in_tour, 0, 0, nbr, set_ptr, set_vert, how, 0.0, st)
    s = 0
    for q in range(m):
        seq[q] = s
        pos[s] = q
        s = nxt[s]
    return polish(D, set_ptr, set_vert, nbr, sym, seq.copy(), vsel.copy(), work)


@njit(cache=True)
def polish(D, set_ptr, set_vert, nbr, sym, seq0, vsel0, work):  # type: ignore[no-untyped-def]
    """Full local search + layered shortest path on the tour (seq0, vsel0); returns the result."""
    seq, vsel, pos, nxt, prv, in_tour, is_rem, removed, active, stack, tmp, dp, par, gains = work
    m = seq0.shape[0]
    for q in range(m):
        seq[q] = seq0[q]
        vsel[q] = vsel0[q]
    for q in range(m):
        pos[seq[q]] = q
    cost = tour_cost(D, seq, vsel, m)
    for _rep in range(10):
        top = 0
        for q in range(m):
            top = _activate(seq[q], active, stack, top)
        cost = local_search(
            D,
            seq,
            vsel,
            pos,
            m,
            cost,
            nbr,
            set_ptr,
            set_vert,
            sym,
            active,
            stack,
            top,
            tmp,
            1000 * m,
        )
        c2 = reopt(D, seq, vsel, m, set_ptr, set_vert, dp, par)
        if c2 >= cost:
            c2 = tour_cost(D, seq, vsel, m)
            cost = c2
            break
        cost = c2
    return seq.copy(), vsel.copy(), tour_cost(D, seq, vsel, m)


@njit(cache=True)
def edge_costs(D, seq, vsel):  # type: ignore[no-untyped-def]
    """(m,) costs of the tour's edges."""
    m = seq.shape[0]
    out = np.empty(m, dtype=np.int64)
    for k in range(m):
        out[k] = dist(D, vsel[seq[k]], vsel[seq[(k + 1) % m]])
    return out

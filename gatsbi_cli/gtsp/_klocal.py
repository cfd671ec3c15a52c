"""GTSP kernels, part 2: improving a tour with a fixed set of sets (compiled with numba).

- :func:`reopt`: the layered shortest path, best vertex per set for a fixed set order;
- :func:`local_search`: first-improvement vertex moves, 2-opt (symmetric costs) and or-opt of
  1-3 sets in both orientations, driven by a stack of "active" sets.

A tour is ``seq`` (m,) set order, ``vsel`` (m,) chosen vertex per set, ``pos`` (m,) the inverse
of ``seq``; both kernels work on the tour held in ``work`` (the buffer tuple of
:data:`~gatsbi_cli.gtsp._klns.WORK_FIELDS`); ``prob`` is ``(D, set_ptr, set_vert, nbr, sym)``.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from gatsbi_cli.gtsp._kdist import BIG, dist


@njit(cache=True)
def _wrap(x, m):  # type: ignore[no-untyped-def]
    """``x % m`` for x in [-m, 2m): a compare instead of a 64-bit division (hot loops)."""
    if x >= m:
        return x - m
    if x < 0:
        return x + m
    return x


@njit(cache=True)
def reopt(prob, work):  # type: ignore[no-untyped-def]
    """Re-choose every set's vertex optimally for the order ``seq``; return the new cost.

    Uses ``work``'s seq, vsel and dp/par ((n,) int64 buffers indexed by vertex).
    """
    D, set_ptr, set_vert, nbr, sym = prob
    seq, vsel, pos, nxt, prv, in_tour, is_rem, removed, active, stack, tmp, dp, par, gains = work
    m = seq.shape[0]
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
            s = seq[_wrap(p0 + k, m)]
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
                        # symmetric: the same cost read along row v (one cache line)
                        c = dp[w] + (dist(D, v, w) if sym else dist(D, w, v))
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
        vsel[seq[_wrap(p0 + k, m)]] = best[k]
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
    ln = _wrap(j - i, m) + 1
    if 2 * ln > m:  # reversing the complement gives the same cycle (symmetric costs)
        i, j = _wrap(j + 1, m), _wrap(i - 1, m)
        ln = m - ln
    for k in range(ln // 2):
        a = _wrap(i + k, m)
        b = _wrap(j - k, m)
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
        a = vsel[seq[_wrap(i + k, m)]]
        b = vsel[seq[_wrap(i + k + 1, m)]]
        c += dist(D, b, a) if rev else dist(D, a, b)
    return c


@njit(cache=True)
def _move_segment(seq, pos, m, i, L, t_after, rev, tmp):  # type: ignore[no-untyped-def]
    """Move the L sets at positions i.. to just after set ``t_after`` (reversed if rev)."""
    seg = tmp[:L].copy()
    for k in range(L):
        seg[k] = seq[_wrap(i + k, m)]
    c = 0
    # the remaining sets in order starting after the segment
    for k in range(m - L):
        s = seq[_wrap(i + L + k, m)]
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
def local_search(prob, work, cost, top, max_moves):  # type: ignore[no-untyped-def]
    """First-improvement local search over the active sets; returns the new cost.

    The tour is ``work``'s seq/vsel/pos; the first ``top`` entries of its ``stack`` are the
    active sets (flagged in ``active``); at most ``max_moves`` improving moves are made.
    """
    D, set_ptr, set_vert, nbr, sym = prob
    seq, vsel, pos, nxt, prv, in_tour, is_rem, removed, active, stack, tmp, dp, par, gains = work
    m = seq.shape[0]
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
            p = vsel[seq[_wrap(i - 1, m)]]
            q = vsel[seq[_wrap(i + 1, m)]]
            v0 = vsel[s]
            # vertex move
            base = dist(D, p, v0) + dist(D, v0, q)
            bv = v0
            bc = base
            for a in range(set_ptr[s], set_ptr[s + 1]):
                v = set_vert[a]
                c = dist(D, p, v) + (dist(D, q, v) if sym else dist(D, v, q))
                if c < bc:
                    bc = c
                    bv = v
            if bv != v0:
                vsel[s] = bv
                cost += bc - base
                moves += 1
                top = _activate(seq[_wrap(i - 1, m)], active, stack, top)
                top = _activate(seq[_wrap(i + 1, m)], active, stack, top)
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
                    dn = vsel[seq[_wrap(j + 1, m)]]
                    g1 = dist(D, a, c) - dab
                    if g1 < 0 and j != _wrap(i + 1, m) and _wrap(j + 1, m) != i:
                        delta = g1 + dist(D, b, dn) - dist(D, c, dn)
                        if delta < 0:
                            # edges (i,i+1),(j,j+1) -> (a,c),(b,dn): reverse i+1..j
                            _reverse(seq, pos, m, _wrap(i + 1, m), j)
                            cost += delta
                            improved = True
                    if not improved:
                        dp_ = vsel[seq[_wrap(j - 1, m)]]
                        g2 = dist(D, c, a) - dpa
                        if g2 < 0 and j != _wrap(i - 1, m) and _wrap(j - 1, m) != i:
                            delta = g2 + dist(D, dp_, pa) - dist(D, dp_, c)
                            if delta < 0:
                                # edges (i-1,i),(j-1,j) -> (c,a),(dp,pa): reverse j..i-1
                                _reverse(seq, pos, m, j, _wrap(i - 1, m))
                                cost += delta
                                improved = True
                    if improved:
                        moves += 1
                        top = _activate(t, active, stack, top)
                        top = _activate(seq[_wrap(pos[t] - 1, m)], active, stack, top)
                        top = _activate(seq[_wrap(pos[t] + 1, m)], active, stack, top)
                        top = _activate(seq[_wrap(pos[s] - 1, m)], active, stack, top)
                        top = _activate(seq[_wrap(pos[s] + 1, m)], active, stack, top)
                        break
                if improved:
                    continue
            # or-opt: segments of 1..3 sets starting or ending at s
            for L in range(1, 4):
                if m - 2 < L:
                    break
                for side in range(2 if L > 1 else 1):
                    i0 = pos[s] if side == 0 else _wrap(pos[s] - L + 1, m)
                    sf = seq[i0]
                    sl = seq[_wrap(i0 + L - 1, m)]
                    pv = vsel[seq[_wrap(i0 - 1, m)]]
                    nv = vsel[seq[_wrap(i0 + L, m)]]
                    fv = vsel[sf]
                    lv = vsel[sl]
                    inner_f = _seg_cost(D, seq, vsel, m, i0, L, False)
                    rem_gain = dist(D, pv, fv) + inner_f + dist(D, lv, nv) - dist(D, pv, nv)
                    if rem_gain <= 0:
                        continue
                    inner_r = inner_f if sym else _seg_cost(D, seq, vsel, m, i0, L, True)
                    bdelta = np.int64(0)
                    bt = np.int64(-1)  # typed, not literal: callees compile once
                    brev = bool(False)  # noqa: UP018 - a bool, not a literal, for numba
                    bvx = -1
                    for end in range(2 if L > 1 else 1):  # L = 1: sf is sl
                        src = sf if end == 0 else sl
                        for r in range(kk):
                            t = nbr[src, r]
                            jt = pos[t]
                            if _wrap(jt - i0, m) < L:
                                continue
                            for side2 in range(2):
                                # insert between x -> y in the tour without the segment
                                if side2 == 0:
                                    x = t
                                    y = seq[_wrap(jt + 1, m)]
                                    if _wrap(jt + 1 - i0, m) < L:
                                        continue
                                else:
                                    y = t
                                    x = seq[_wrap(jt - 1, m)]
                                    if _wrap(jt - 1 - i0, m) < L:
                                        continue
                                xv = vsel[x]
                                yv = vsel[y]
                                dxy = dist(D, xv, yv)
                                if L == 1:
                                    for a in range(set_ptr[sf], set_ptr[sf + 1]):
                                        v = set_vert[a]
                                        dvy = dist(D, yv, v) if sym else dist(D, v, yv)
                                        dl = dist(D, xv, v) + dvy - dxy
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
                        old_p = seq[_wrap(i0 - 1, m)]
                        old_n = seq[_wrap(i0 + L, m)]
                        _move_segment(seq, pos, m, i0, L, bt, brev, tmp)
                        cost += bdelta
                        moves += 1
                        top = _activate(old_p, active, stack, top)
                        top = _activate(old_n, active, stack, top)
                        top = _activate(bt, active, stack, top)
                        top = _activate(seq[_wrap(pos[sf] - 1, m)], active, stack, top)
                        top = _activate(seq[_wrap(pos[sf] + 1, m)], active, stack, top)
                        top = _activate(seq[_wrap(pos[sl] - 1, m)], active, stack, top)
                        top = _activate(seq[_wrap(pos[sl] + 1, m)], active, stack, top)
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

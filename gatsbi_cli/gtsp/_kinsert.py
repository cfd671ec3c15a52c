"""GTSP kernels, part 3: inserting sets into a partial tour (compiled with numba).

The partial tour is a doubly linked cycle over sets (``nxt``/``prv`` (m,), ``in_tour`` (m,)
bool); :func:`insert_sets` adds removed sets one by one by a heuristic (random order, cheapest,
nearest, farthest), each at its best gap and vertex, optionally with noise on the costs.
``prob`` is the instance tuple ``(D, set_ptr, set_vert, nbr, sym)`` and ``work`` the buffer
tuple of :data:`~gatsbi_cli.gtsp._klns.WORK_FIELDS` (see :mod:`~gatsbi_cli.gtsp._kernels`).
"""

from __future__ import annotations

import numpy as np
from numba import njit

from gatsbi_cli.gtsp._kdist import BIG, dist, rand01, randint


# ---------------------------------------------------------------------------------------------
# insertion on a linked-list partial tour
# ---------------------------------------------------------------------------------------------
@njit(cache=True, inline="always")
def _try_gap(prob, vsel, s, a, b, noise, st, bd, ba, bv, near):  # type: ignore[no-untyped-def]
    """Try every vertex of set s between tour sets a and b: the running best (delta, after_set,
    vertex) and nearest distance, updated."""
    D, set_ptr, set_vert, nbr, sym = prob
    av = vsel[a]
    bvv = vsel[b]
    dab = dist(D, av, bvv)
    for q in range(set_ptr[s], set_ptr[s + 1]):
        v = set_vert[q]
        dd = dist(D, av, v)
        # symmetric: the same cost read along row bvv (consecutive vertices of a set)
        c = float(dd + (dist(D, bvv, v) if sym else dist(D, v, bvv)) - dab)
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
def _scan_set(prob, work, s, ntour, head, noise, st, out):  # type: ignore[no-untyped-def]
    """Best insertion of set s: out = (delta, after_set, vertex, nearest_dist) (noisy delta)."""
    D, set_ptr, set_vert, nbr, sym = prob
    seq, vsel, pos, nxt, prv, in_tour, is_rem, removed, active, stack, tmp, dp, par, gains = work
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
            c = float(dd + (dd if sym else dist(D, v, av)))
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
                bd, ba, bv, near = _try_gap(prob, vsel, s, a, nxt[a], noise, st, bd, ba, bv, near)
    else:
        a = head
        for _ in range(ntour):
            b = nxt[a]
            bd, ba, bv, near = _try_gap(prob, vsel, s, a, b, noise, st, bd, ba, bv, near)
            a = b
    out[0] = bd
    out[1] = ba
    out[2] = bv
    out[3] = near


@njit(cache=True)
def insert_sets(prob, work, nrem, ntour, head, how, noise, st):  # type: ignore[no-untyped-def]
    """Insert the ``nrem`` sets of ``work``'s ``removed`` into its linked tour by heuristic ``how``.

    how: 0 random order, 1 cheapest, 2 nearest, 3 farthest. Returns the new tour size.
    """
    D, set_ptr, set_vert, nbr, sym = prob
    seq, vsel, pos, nxt, prv, in_tour, is_rem, removed, active, stack, tmp, dp, par, gains = work
    out = np.empty(4)
    if how == 0:
        for k in range(nrem - 1, 0, -1):
            r = randint(st, k + 1)
            sw = removed[k]
            removed[k] = removed[r]
            removed[r] = sw
        for k in range(nrem):
            s = removed[k]
            if ntour == 0:
                vsel[s] = set_vert[set_ptr[s] + randint(st, set_ptr[s + 1] - set_ptr[s])]
                nxt[s] = s
                prv[s] = s
                head = s
            else:
                _scan_set(prob, work, s, ntour, head, noise, st, out)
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
        _scan_set(prob, work, s, ntour, head, noise, st, out)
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
                _scan_set(prob, work, r, ntour, head, noise, st, out)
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
                # symmetric: the same costs read along rows v and bv_
                dwv = dvw if sym else dist(D, w, v)
                dwb = dist(D, bv_, w) if sym else dist(D, w, bv_)
                c1 = float(dist(D, av, w) + dwv - d_av)
                c2 = float(dvw + dwb - d_vb)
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

"""GTSP kernels, part 4: the large-neighbourhood search loop (compiled with numba).

One trial removes k sets (:func:`_remove`: worst, segment or distance-related), re-inserts them
(:func:`~gatsbi_cli.gtsp._kinsert.insert_sets`), improves the result
(:func:`~gatsbi_cli.gtsp._klocal.local_search`, :func:`~gatsbi_cli.gtsp._klocal.reopt`) and
accepts it by simulated annealing; the heuristics' weights adapt to their scores.
:func:`lns_chunk` runs a chunk of trials; :func:`construct` and :func:`polish` make and finish
start tours.

State between chunks lives in two small arrays indexed by the named constants below: ``fstate``
(float64, ``F_*``) and ``istate`` (int64, ``I_*``); :func:`lns_state` builds ``fstate``. The work
buffers are one tuple in the order of :data:`WORK_FIELDS`.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from gatsbi_cli.gtsp._kdist import BIG, dist, rand01, randint, tour_cost
from gatsbi_cli.gtsp._kinsert import insert_sets
from gatsbi_cli.gtsp._klocal import _activate, _wrap, local_search, reopt

#: Cap on the sets removed per trial, so a trial costs O(MAX_REMOVE^2), not O(m^2), on big m.
MAX_REMOVE = 80
#: Above this many sets, the full layered shortest path runs on REOPT_EVERY_M / m of the trials.
REOPT_EVERY_M = 400
# heuristic menu sizes (solver.py mirrors them)
N_REMOVAL = 3  # worst, segment, distance
N_INSERT = 8  # (random, cheapest, nearest, farthest) x (no noise, noise)

# fstate (float64) slots
F_TEMP = 0  #: annealing temperature (updated)
F_COOL = 1  #: cooling factor per trial
F_CUR_COST = 2  #: cost of the current tour (updated)
F_BEST_COST = 3  #: cost of the best tour (updated)
F_MAX_REMOVAL = 4  #: largest share of the sets removed per trial
F_LOCAL_SEARCH = 5  #: 1.0 = run the local search after each insertion
F_REMOVAL_POWER = 6  #: removal size k = 1 + u**p * kmax
F_NOISE = 7  #: noise of the noisy insertion heuristics
N_FSTATE = 8
# istate (int64) slots
I_TRIALS = 0  #: trials done (updated)
I_IMPROVEMENTS = 1  #: new best tours found (updated)
N_ISTATE = 2

#: Order of the work-buffer tuple (``solver._work`` builds it).
WORK_FIELDS = (
    "seq", "vsel", "pos", "nxt", "prv", "in_tour", "is_rem", "removed", "active", "stack", "tmp",
    "dp", "par", "gains",
)  # fmt: skip


def lns_state(
    temp: float,
    cool: float,
    cost: float,
    max_removal: float,
    local_search: bool,
    removal_power: float,
    noise: float,
) -> np.ndarray:
    """A fresh ``fstate`` (current and best cost both ``cost``)."""
    f = np.zeros(N_FSTATE)
    f[F_TEMP] = temp
    f[F_COOL] = cool
    f[F_CUR_COST] = cost
    f[F_BEST_COST] = cost
    f[F_MAX_REMOVAL] = max_removal
    f[F_LOCAL_SEARCH] = 1.0 if local_search else 0.0
    f[F_REMOVAL_POWER] = removal_power
    f[F_NOISE] = noise
    return f


# ---------------------------------------------------------------------------------------------
# one LNS trial and a chunk of trials
# ---------------------------------------------------------------------------------------------
@njit(cache=True)
def _remove(prob, work, seq, k, how, st):  # type: ignore[no-untyped-def]
    """Choose k sets to remove from the array tour ``seq`` (vertices: ``work``'s vsel); fills
    ``work``'s removed[:k] and marks is_rem."""
    D, set_ptr, set_vert, nbr, sym = prob
    _s, vsel, _p, _n, _v, _t, is_rem, removed, _a, _k, _m, _d, _r, gains = work
    m = seq.shape[0]
    if how == 1 or m <= 3:  # segment
        i = randint(st, m)
        for q in range(k):
            s = seq[_wrap(i + q, m)]
            removed[q] = s
            is_rem[s] = True
        return
    if how == 0:  # worst: randomized by u^3 over the sorted removal gains
        for p in range(m):
            a = vsel[seq[_wrap(p - 1, m)]]
            v = vsel[seq[p]]
            b = vsel[seq[_wrap(p + 1, m)]]
            gains[p] = -float(dist(D, a, v) + dist(D, v, b) - dist(D, a, b))
        order = np.argsort(gains[:m])
        c = 0
        while c < k:
            u = rand01(st)
            idx = int(u * u * u * m)
            if idx >= m:
                idx = m - 1
            while is_rem[seq[order[idx]]]:
                idx = _wrap(idx + 1, m)
            s = seq[order[idx]]
            removed[c] = s
            is_rem[s] = True
            c += 1
        return
    # distance (related) removal around a random seed set
    s0 = seq[randint(st, m)]
    removed[0] = s0
    is_rem[s0] = True
    c = int(1)  # noqa: UP018 - not a literal for numba (randint compiles once)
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
def _link_remaining(cur_seq, m, is_rem, in_tour, nxt, prv):  # type: ignore[no-untyped-def]
    """Link the sets of ``cur_seq`` not marked ``is_rem`` into a cycle; (first set or -1, size)."""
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
    return first, ntour


@njit(cache=True)
def _to_array(start, nxt, seq, pos, m):  # type: ignore[no-untyped-def]
    """The linked cycle from set ``start`` back into ``seq`` and its inverse ``pos``."""
    s = start
    for q in range(m):
        seq[q] = s
        pos[s] = q
        s = nxt[s]


@njit(cache=True)
def lns_chunk(prob, tours, state, ntrials, work):  # type: ignore[no-untyped-def]
    """Run ``ntrials`` LNS trials from the current tour with simulated annealing.

    prob: ``(D, set_ptr, set_vert, nbr, sym)``; tours: ``(cur_seq, cur_vsel, best_seq,
    best_vsel)``, updated in place; state: ``(fstate, istate, wrem, wins, st)``: fstate
    (float64, slots ``F_*``) and istate (int64, slots ``I_*``) carry the annealing state between
    chunks, the weights wrem (N_REMOVAL,) and wins (N_INSERT,) adapt, st is the random state,
    all updated in place; work: the buffers in the order of :data:`WORK_FIELDS`.
    """
    cur_seq, cur_vsel, best_seq, best_vsel = tours
    fstate, istate, wrem, wins, st = state
    m = cur_seq.shape[0]
    seq, vsel, pos, nxt, prv, in_tour, is_rem, removed, active, stack, tmp, dp, par, gains = work
    temp = fstate[F_TEMP]
    cool = fstate[F_COOL]
    cur_cost = np.int64(fstate[F_CUR_COST])
    best_cost = np.int64(fstate[F_BEST_COST])
    kmax = max(1, min(int(fstate[F_MAX_REMOVAL] * m), MAX_REMOVE))
    use_ls = fstate[F_LOCAL_SEARCH] > 0.0
    kpow = fstate[F_REMOVAL_POWER]
    noise_hi = fstate[F_NOISE]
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
        _remove(prob, work, cur_seq, k, hr, st)
        first, ntour = _link_remaining(cur_seq, m, is_rem, in_tour, nxt, prv)
        noise = 0.0 if hi < 4 else noise_hi
        ntour = insert_sets(prob, work, k, ntour, first if first >= 0 else 0, hi % 4, noise, st)
        _to_array(removed[0], nxt, seq, pos, m)
        cost = tour_cost(prob[0], seq, vsel, m)
        top = np.int64(0)  # not a literal: the callees compile once, for int64
        for q in range(k):
            r = removed[q]
            is_rem[r] = False
            top = _activate(r, active, stack, top)
            top = _activate(prv[r], active, stack, top)
            top = _activate(nxt[r], active, stack, top)
        if use_ls:
            cost = local_search(prob, work, cost, top, 50 * m)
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
            c2 = reopt(prob, work)
            if c2 >= cost:
                for q in range(m):
                    vsel[q] = tmp[q]
                break
            cost = c2
            if not use_ls:
                break
            top = np.int64(0)  # not a literal: the callees compile once, for int64
            for q in range(m):
                if vsel[q] != tmp[q]:
                    top = _activate(q, active, stack, top)
            cost = local_search(prob, work, cost, top, 50 * m)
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
                istate[I_IMPROVEMENTS] += 1
                for q in range(m):
                    best_seq[q] = seq[q]
                    best_vsel[q] = vsel[q]
        srem[hr] += score
        nrem_used[hr] += 1.0
        sins[hi] += score
        nins_used[hi] += 1.0
        temp *= cool
        istate[I_TRIALS] += 1
    for h in range(wrem.shape[0]):
        if nrem_used[h] > 0:
            wrem[h] = max(0.05, 0.8 * wrem[h] + 0.2 * srem[h] / nrem_used[h])
    for h in range(wins.shape[0]):
        if nins_used[h] > 0:
            wins[h] = max(0.05, 0.8 * wins[h] + 0.2 * sins[h] / nins_used[h])
    fstate[F_TEMP] = temp
    fstate[F_CUR_COST] = float(cur_cost)
    fstate[F_BEST_COST] = float(best_cost)


@njit(cache=True)
def nearest_neighbour(prob, st, seq, vsel):  # type: ignore[no-untyped-def]
    """Greedy nearest-neighbour set order from a random set (neighbour lists, global fallback)."""
    D, set_ptr, set_vert, nbr, sym = prob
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
def construct(prob, how, st, work):  # type: ignore[no-untyped-def]
    """A new tour, then local search + layered shortest path; returns (seq, vsel, cost).

    how 0..3: insertion of every set in random/cheapest/nearest/farthest order (m <= 1000);
    larger instances start from a nearest-neighbour order (insertion would cost O(m^2)).
    """
    seq, vsel, pos, nxt, prv, in_tour, is_rem, removed, active, stack, tmp, dp, par, gains = work
    m = seq.shape[0]
    if m > 1000:
        nearest_neighbour(prob, st, seq, vsel)
        return polish(prob, seq.copy(), vsel.copy(), work)
    for q in range(m):
        removed[q] = q
        in_tour[q] = False
    zero = np.int64(0)  # not a literal: the callees compile once, for int64
    insert_sets(prob, work, m, zero, zero, how, 0.0, st)
    _to_array(zero, nxt, seq, pos, m)
    return polish(prob, seq.copy(), vsel.copy(), work)


@njit(cache=True)
def polish(prob, seq0, vsel0, work):  # type: ignore[no-untyped-def]
    """Full local search + layered shortest path on the tour (seq0, vsel0); returns the result."""
    D = prob[0]
    seq, vsel, pos, nxt, prv, in_tour, is_rem, removed, active, stack, tmp, dp, par, gains = work
    m = seq0.shape[0]
    for q in range(m):
        seq[q] = seq0[q]
        vsel[q] = vsel0[q]
    for q in range(m):
        pos[seq[q]] = q
    cost = tour_cost(D, seq, vsel, m)
    for _rep in range(10):
        top = np.int64(0)  # not a literal: the callees compile once, for int64
        for q in range(m):
            top = _activate(seq[q], active, stack, top)
        cost = local_search(prob, work, cost, top, 1000 * m)
        c2 = reopt(prob, work)
        if c2 >= cost:
            c2 = tour_cost(D, seq, vsel, m)
            cost = c2
            break
        cost = c2
    return seq.copy(), vsel.copy(), tour_cost(D, seq, vsel, m)

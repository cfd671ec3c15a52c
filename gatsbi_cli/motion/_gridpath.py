"""Compiled A* over the safe grid's nodes (numba, cached on disk; imported lazily).

The graph: nodes of a :class:`~gatsbi_cli.motion.grid.SafeGrid` whose code is not blocked,
26-connected. An edge joins two such nodes when every point of the segment between them keeps
the rule's distance ``req`` from each obstacle kind. With exact node distances ``d1``, ``d2``
(metres) a point ``t`` metres from the first node is at least ``d1 - t`` and ``d2 - (L - t)``
from the obstacles, so the segment keeps ``(d1 + d2 - L) / 2``: the edge test is
``d1 + d2 - L >= 2 req`` per kind. Paths found here are therefore collision-free by
construction, not just at samples.

Search state lives in three arrays the size of the grid (``g`` float32, ``parent`` int32,
``stamp`` int32: 12 bytes a node) reused from leg to leg: a node belongs to the current search
when its stamp is ``2 * sid`` (open) or ``2 * sid + 1`` (closed), so nothing is cleared between
searches.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from gatsbi_cli.motion.neighbours import LENGTHS, OFFSETS  # noqa: F401 - callers pass them


@njit(cache=True)
def _push(hf: np.ndarray, hn: np.ndarray, size: int, f: float, n: int) -> None:
    """Binary-heap push of ``(f, n)`` into ``hf``/``hn`` holding ``size`` items."""
    i = size
    hf[i] = f
    hn[i] = n
    while i > 0:
        p = (i - 1) >> 1
        if hf[p] < hf[i] or (hf[p] == hf[i] and hn[p] <= hn[i]):
            break
        hf[p], hf[i] = hf[i], hf[p]
        hn[p], hn[i] = hn[i], hn[p]
        i = p


@njit(cache=True)
def _pop(hf: np.ndarray, hn: np.ndarray, size: int) -> int:
    """Remove the smallest item of a heap of ``size`` items and return its node."""
    top = hn[0]
    last = size - 1
    hf[0] = hf[last]
    hn[0] = hn[last]
    i = 0
    while True:
        a = 2 * i + 1
        if a >= last:
            break
        b = a + 1
        c = a
        if b < last and (hf[b] < hf[a] or (hf[b] == hf[a] and hn[b] < hn[a])):
            c = b
        if hf[i] < hf[c] or (hf[i] == hf[c] and hn[i] <= hn[c]):
            break
        hf[c], hf[i] = hf[i], hf[c]
        hn[c], hn[i] = hn[i], hn[c]
        i = c
    return top


@njit(cache=True)
def _grow(hf: np.ndarray, hn: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The heap's arrays at twice the capacity, items kept."""
    hf2 = np.empty(2 * len(hf), dtype=np.float64)
    hn2 = np.empty(2 * len(hn), dtype=np.int64)
    for q in range(len(hf)):  # no slice copy: it compiles string code
        hf2[q] = hf[q]
        hn2[q] = hn[q]
    return hf2, hn2


@njit(cache=True)
def _edge_ok(d2a: np.ndarray, d2b: np.ndarray, reqs: np.ndarray, n: int, m: int, ln: float) -> bool:
    """Whether the segment between nodes ``n`` and ``m`` (``ln`` node steps) keeps twice the
    required distance ``reqs[0]`` from kind a and ``reqs[1]`` from kind b (node steps)."""
    if math.sqrt(d2a[n]) + math.sqrt(d2a[m]) - ln < reqs[0]:
        return False
    return math.sqrt(d2b[n]) + math.sqrt(d2b[m]) - ln >= reqs[1]


@njit(cache=True)
def _first_not_below(a: np.ndarray, x: int) -> int:
    """The first index of the ascending ``a`` whose value is not below ``x`` (``len(a)`` when
    none): ``np.searchsorted(a, x)``, whose compiled form cost a second of every cold start."""
    lo = 0
    hi = len(a)
    while lo < hi:
        mid = (lo + hi) >> 1
        if a[mid] < x:
            lo = mid + 1
        else:
            hi = mid
    return lo


@njit(cache=True)
def astar(
    code: np.ndarray,
    d2a: np.ndarray,
    d2b: np.ndarray,
    twice_req: np.ndarray,
    nx: int,
    ny: int,
    nz: int,
    src: np.ndarray,
    src_g: np.ndarray,
    goal: np.ndarray,
    goal_cost: np.ndarray,
    target: np.ndarray,
    g: np.ndarray,
    parent: np.ndarray,
    stamp: np.ndarray,
    sid: int,
    max_expand: int,
    offsets: np.ndarray,
    lengths: np.ndarray,
    weight: float,
    goal_reach: float,
) -> tuple[int, int, float]:
    """Shortest path over the node graph from any ``src`` node (start cost ``src_g``, node steps)
    to any ``goal`` node (end cost ``goal_cost``), A* with the straight distance to ``target``
    (node coordinates ``(3,)``) times ``weight`` as heuristic (1: the shortest path; above 1
    fewer nodes expanded for a path at most ``weight`` times the shortest). The goal nodes are
    distinct, sorted ascending, and lie within ``goal_reach`` node steps of ``target``.

    ``code`` (N,) uint8 (0 = blocked); ``d2a``, ``d2b`` (N,) float32 squared distances in node
    steps to the two obstacle kinds of the rule (the same array twice for a one-kind rule);
    ``twice_req`` (2,) twice the required distance per kind in node steps.
    Returns ``(end node or -1, nodes expanded, cost)``; ``parent`` holds the path back to a
    source (-1).
    """
    open_, closed = 2 * sid, 2 * sid + 1
    hf = np.empty(1024, dtype=np.float64)
    hn = np.empty(1024, dtype=np.int64)
    size = int(0)  # noqa: UP018 - not a literal for numba: _push/_pop compile once
    nyz = ny * nz
    # goal membership: a small table, sorted by the caller (a sort here compiled numba's
    # quicksort for int64 into this kernel: seconds of every cold start)
    gnodes = goal
    gcost = goal_cost
    tx, ty, tz = target[0], target[1], target[2]
    for s in range(len(src)):
        n = src[s]
        if stamp[n] == open_ and g[n] <= src_g[s]:
            continue
        stamp[n] = open_
        g[n] = src_g[s]
        parent[n] = -1
        i = n // nyz
        j = (n // nz) % ny
        k = n % nz
        h = math.sqrt((i - tx) ** 2 + (j - ty) ** 2 + (k - tz) ** 2)
        if size == len(hf):
            hf, hn = _grow(hf, hn)
        _push(hf, hn, size, g[n] + weight * h, n)
        size += 1
    expanded = 0
    best_end = -1
    best_cost = np.inf
    while size > 0:
        f = hf[0]
        if f >= best_cost:
            break
        n = _pop(hf, hn, size)
        size -= 1
        if stamp[n] == closed:
            continue
        stamp[n] = closed
        expanded += 1
        if expanded > max_expand:
            break
        gn = g[n]
        i = n // nyz
        j = (n // nz) % ny
        k = n % nz
        # reaching a goal node (all lie within goal_reach of the target): its end cost is
        # exact; the search goes on while something in the heap may still be cheaper
        if (i - tx) ** 2 + (j - ty) ** 2 + (k - tz) ** 2 <= goal_reach * goal_reach:
            pos = _first_not_below(gnodes, n)
            if pos < len(gnodes) and gnodes[pos] == n:
                c = gn + gcost[pos]
                if c < best_cost:
                    best_cost = c
                    best_end = n
        for o in range(len(offsets)):
            ii = i + offsets[o, 0]
            jj = j + offsets[o, 1]
            kk = k + offsets[o, 2]
            if ii < 0 or jj < 0 or kk < 0 or ii >= nx or jj >= ny or kk >= nz:
                continue
            m = ii * nyz + jj * nz + kk
            if code[m] == 0 or stamp[m] == closed:
                continue
            ln = lengths[o]
            if not _edge_ok(d2a, d2b, twice_req, n, m, ln):
                continue
            gm = gn + ln
            if stamp[m] == open_ and g[m] <= gm:
                continue
            stamp[m] = open_
            g[m] = gm
            parent[m] = n
            h = math.sqrt((ii - tx) ** 2 + (jj - ty) ** 2 + (kk - tz) ** 2)
            if size == len(hf):
                hf, hn = _grow(hf, hn)
            _push(hf, hn, size, gm + weight * h, m)
            size += 1
    return best_end, expanded, best_cost


@njit(cache=True, inline="always")
def _neighbour(
    i: int, j: int, k: int, o: int, offsets: np.ndarray, nx: int, ny: int, nz: int
) -> int:
    """Flat index of the node ``offsets[o]`` away from node ``(i, j, k)``; -1 outside the grid."""
    ii = i + offsets[o, 0]
    jj = j + offsets[o, 1]
    kk = k + offsets[o, 2]
    if ii < 0 or jj < 0 or kk < 0 or ii >= nx or jj >= ny or kk >= nz:
        return -1
    return (ii * ny + jj) * nz + kk


@njit(cache=True)
def label_graph(
    code: np.ndarray,
    d2a: np.ndarray,
    d2b: np.ndarray,
    twice_req: np.ndarray,
    nx: int,
    ny: int,
    nz: int,
    offsets: np.ndarray,
    lengths: np.ndarray,
) -> np.ndarray:
    """Connected components ``(N,)`` int32 of the search graph (:func:`astar`'s nodes and edges;
    0 = blocked node): two nodes share a label exactly when A* can join them."""
    n_all = nx * ny * nz
    labels = np.zeros(n_all, dtype=np.int32)
    queue = np.empty(n_all, dtype=np.int32)
    nyz = ny * nz
    nxt = 0
    for seed in range(n_all):
        if code[seed] == 0 or labels[seed] != 0:
            continue
        nxt += 1
        labels[seed] = nxt
        head, tail = 0, 1
        queue[0] = seed
        while head < tail:
            n = int(queue[head])  # int64 like every other caller of _edge_ok
            head += 1
            i = n // nyz
            j = (n // nz) % ny
            k = n % nz
            for o in range(len(offsets)):
                m = _neighbour(i, j, k, o, offsets, nx, ny, nz)
                if m < 0 or code[m] == 0 or labels[m] != 0:
                    continue
                if not _edge_ok(d2a, d2b, twice_req, n, m, lengths[o]):
                    continue
                labels[m] = nxt
                queue[tail] = m
                tail += 1
    return labels


@njit(cache=True)
def flood_meet(
    code: np.ndarray,
    d2a: np.ndarray,
    d2b: np.ndarray,
    twice_req: np.ndarray,
    nx: int,
    ny: int,
    nz: int,
    seeds_a: np.ndarray,
    seeds_b: np.ndarray,
    offsets: np.ndarray,
    lengths: np.ndarray,
    limit: int,
) -> int:
    """Whether the search graph (:func:`label_graph`'s nodes and edges) joins a node of
    ``seeds_a`` to one of ``seeds_b``, by two breadth-first floods taking turns: 1 when they
    meet, 0 when one side runs out of nodes first (its components hold no node of the other:
    proved apart), -1 when ``limit`` nodes were taken off the queues without either (unknown).
    Seeds whose code is blocked are not part of the graph and are ignored."""
    n_all = nx * ny * nz
    mark = np.zeros(n_all, dtype=np.int8)  # 1: reached from a, 2: from b
    # each node taken pushes at most 26: the queues never outgrow the seeds plus 26 x limit
    cap = min(n_all, len(seeds_a) + len(seeds_b) + 26 * limit + 1)
    qa = np.empty(cap, dtype=np.int32)
    qb = np.empty(cap, dtype=np.int32)
    ta = 0
    tb = 0
    for s in seeds_a:
        if code[s] != 0 and mark[s] == 0:
            mark[s] = 1
            qa[ta] = s
            ta += 1
    for s in seeds_b:
        if code[s] == 0:
            continue
        if mark[s] == 1:
            return 1
        if mark[s] == 0:
            mark[s] = 2
            qb[tb] = s
            tb += 1
    if ta == 0 or tb == 0:
        return 0
    ha = 0
    hb = 0
    nyz = ny * nz
    taken = 0
    while True:
        for side in range(2):
            if side == 0:
                if ha >= ta:
                    return 0
                n = int(qa[ha])
                ha += 1
                own = 1
            else:
                if hb >= tb:
                    return 0
                n = int(qb[hb])
                hb += 1
                own = 2
            taken += 1
            if taken > limit:
                return -1
            i = n // nyz
            j = (n // nz) % ny
            k = n % nz
            for o in range(len(offsets)):
                m = _neighbour(i, j, k, o, offsets, nx, ny, nz)
                if m < 0 or code[m] == 0 or mark[m] == own:
                    continue
                if not _edge_ok(d2a, d2b, twice_req, n, m, lengths[o]):
                    continue
                if mark[m] != 0:
                    return 1
                mark[m] = own
                if own == 1:
                    qa[ta] = m
                    ta += 1
                else:
                    qb[tb] = m
                    tb += 1

"""Nearest sets of a large coordinate instance (no distance matrix): a k-d tree over vertices."""

from __future__ import annotations

import numpy as np

from gatsbi_cli.gtsp.instance import GtspInstance


def coordinate_neighbours(inst: GtspInstance, set_of: np.ndarray, K: int) -> np.ndarray:
    """(m, K) nearest sets of a large coordinate instance via a k-d tree over vertices."""
    from scipy.spatial import cKDTree

    coords = inst.solver_coords()
    assert coords is not None
    m = inst.m
    tree = cKDTree(coords)
    kq = min(inst.n, 48)
    dists, idx = tree.query(coords, k=kq)
    best: list[dict[int, float]] = [dict() for _ in range(m)]
    so = set_of
    for v in range(inst.n):
        a = int(so[v])
        row = best[a]
        for d, u in zip(dists[v].tolist(), idx[v].tolist(), strict=True):
            b = int(so[u])
            if b != a and (b not in row or d < row[b]):
                row[b] = d
    kk = min(K, m - 1)
    nbr = np.empty((m, kk), dtype=np.int64)
    centroids = np.array([coords[s].mean(axis=0) for s in inst.sets])
    ctree = cKDTree(centroids)
    for a in range(m):
        got = sorted(best[a], key=lambda b, r=best[a]: r[b])[:kk]  # type: ignore[misc]
        if len(got) < kk:
            _, cand = ctree.query(centroids[a], k=min(m, kk + len(got) + 1))
            for b in np.atleast_1d(cand).tolist():
                if b != a and b not in got:
                    got.append(int(b))
                if len(got) == kk:
                    break
        nbr[a] = got
    return nbr

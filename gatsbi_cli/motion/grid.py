"""The planner's precomputed "safe" grid: free space eroded by the clearance, looked up per state.

Nodes sit every half voxel (``h = res / 2``) on voxel corners, edge and face midpoints and
centres. For such a node the nearest point of any voxel box is itself a node, so the Euclidean
distance transform (``scipy.ndimage.distance_transform_edt``) of the node grid, with every node
lying in an obstacle voxel box marked, gives the *exact* distance from each node to the obstacle
voxels (occupied, and unknown by default). Computed once per map (box).

A state ``p`` with nearest node ``q`` is valid when ``dist(q) - |p - q| >= clearance + res/8``:
the true clearance of ``p`` is then at least ``clearance + res/8``, so every point of a motion
sampled every quarter voxel keeps the clearance between samples too. Nodes far enough from
obstacles are marked "surely valid" so most lookups are one byte read.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from gatsbi_cli.errors import RouteError
from gatsbi_cli.sitemap import STATE_OCCUPIED, STATE_UNKNOWN, SiteMap, keys_of

CODE_BLOCKED = 0
CODE_CHECK = 1
CODE_SAFE = 2
#: Refuse grids larger than this many nodes (memory ~ 6 bytes per node).
MAX_NODES = 60_000_000


@dataclass
class SafeGrid:
    """Half-voxel node grid with exact obstacle distances, validity codes and components.

    origin: map-frame position of node (0, 0, 0); h: node spacing (m); dist: (Nx, Ny, Nz) float32
    metres to the nearest obstacle box; code: flattened bytes of ``CODE_*`` per node;
    labels: (Nx, Ny, Nz) int32 26-connected component of valid nodes (0 = not valid);
    lower/upper: planning bounds (map frame, node-aligned); threshold: clearance + res/8.
    """

    res: float
    origin: NDArray[np.float64]
    h: float
    dist: NDArray[np.float32]
    code: bytes
    labels: NDArray[np.int32]
    lower: NDArray[np.float64]
    upper: NDArray[np.float64]
    clearance: float
    threshold: float
    build_s: float = 0.0

    @property
    def shape(self) -> tuple[int, int, int]:
        s = self.dist.shape
        return (int(s[0]), int(s[1]), int(s[2]))

    def node_of(self, points: NDArray[np.floating[Any]]) -> NDArray[np.int64]:
        """Nearest node index ``(N, 3)`` of points ``(N, 3)`` (clipped into the grid)."""
        p = np.asarray(points, dtype=np.float64).reshape(-1, 3)
        idx = np.floor((p - self.origin) / self.h + 0.5).astype(np.int64)
        return np.clip(idx, 0, np.asarray(self.shape) - 1)

    def in_bounds(self, points: NDArray[np.floating[Any]]) -> NDArray[np.bool_]:
        p = np.asarray(points, dtype=np.float64).reshape(-1, 3)
        return np.all((p >= self.lower - 1e-9) & (p <= self.upper + 1e-9), axis=1)

    def valid(self, points: NDArray[np.floating[Any]]) -> NDArray[np.bool_]:
        """Vectorised version of the per-state rule ``(N,)``."""
        p = np.asarray(points, dtype=np.float64).reshape(-1, 3)
        idx = self.node_of(p)
        q = self.origin + idx * self.h
        d = self.dist[idx[:, 0], idx[:, 1], idx[:, 2]] - np.linalg.norm(p - q, axis=1)
        return np.asarray((d >= self.threshold) & self.in_bounds(p))

    def labels_near(self, point: NDArray[np.floating[Any]]) -> set[int]:
        """Component labels a point can reach: its nearest node's, else its 27 neighbours'."""
        i, j, k = (int(v) for v in self.node_of(np.asarray(point).reshape(1, 3))[0])
        lab = int(self.labels[i, j, k])
        if lab:
            return {lab}
        sl = tuple(slice(max(v - 1, 0), v + 2) for v in (i, j, k))
        return {int(v) for v in np.unique(self.labels[sl]) if v}


def build_safe_grid(
    sm: SiteMap,
    lo: NDArray[np.floating[Any]],
    hi: NDArray[np.floating[Any]],
    clearance: float,
    unknown_is_obstacle: bool = True,
    z_limits: tuple[float | None, float | None] = (None, None),
    keep_out: list[tuple[Any, Any]] | None = None,
) -> SafeGrid:
    """Safe grid for planning inside the box ``lo``..``hi`` (map frame ``(3,)``), clipped to the
    altitude limits ``z_limits`` (map-frame z; None = no limit), avoiding ``keep_out`` boxes
    ``[(lo (3,), hi (3,)), ...]``."""
    import time

    from scipy import ndimage

    t0 = time.perf_counter()
    res = float(sm.res)
    h = 0.5 * res
    threshold = clearance + res / 8.0
    sure = threshold + math.sqrt(3.0) * 0.5 * h
    lo = np.asarray(lo, dtype=np.float64).copy()
    hi = np.asarray(hi, dtype=np.float64).copy()
    if z_limits[0] is not None:
        lo[2] = max(lo[2], float(z_limits[0]))
    if z_limits[1] is not None:
        hi[2] = min(hi[2], float(z_limits[1]))
    if np.any(hi <= lo):
        raise RouteError(
            f"empty planning box {lo.round(2).tolist()}..{hi.round(2).tolist()}: the altitude limits "
            f"{z_limits!r} (map frame z) leave no room; widen --min-alt/--max-alt of the plan"
        )
    # planning box in voxel keys, then grown so that every obstacle within reach is included
    pad = int(math.ceil((sure + res) / res)) + 1
    plo_key = keys_of(lo.reshape(1, 3), res)[0]
    phi_key = keys_of(hi.reshape(1, 3), res)[0]
    lo_key = plo_key - pad
    hi_key = phi_key + pad
    n_vox = hi_key - lo_key + 1
    n_nodes = int(np.prod(2 * n_vox + 1))
    if n_nodes > MAX_NODES:
        raise RouteError(
            f"planning box {lo.round(1).tolist()}..{hi.round(1).tolist()} at {res} m needs {n_nodes} grid "
            f"nodes (limit {MAX_NODES}); plan a smaller site or use a coarser map"
        )
    dv = sm.dense(lo_key=lo_key, hi_key=hi_key)
    obst = dv.state == STATE_OCCUPIED
    if unknown_is_obstacle:
        obst |= dv.state == STATE_UNKNOWN
    nx, ny, nz = (int(v) for v in n_vox)
    nodes_obst = np.zeros((2 * nx + 1, 2 * ny + 1, 2 * nz + 1), dtype=np.bool_)
    for a in range(3):
        for b in range(3):
            for c in range(3):
                nodes_obst[a : a + 2 * nx : 2, b : b + 2 * ny : 2, c : c + 2 * nz : 2] |= obst
    if nodes_obst.any():
        dist = ndimage.distance_transform_edt(~nodes_obst, sampling=h).astype(np.float32)
    else:
        dist = np.full(nodes_obst.shape, np.float32(1e9), dtype=np.float32)
    del nodes_obst
    origin = lo_key.astype(np.float64) * res
    # planning bounds: node-aligned, inside the requested box
    ilo = np.ceil((lo - origin) / h - 1e-9).astype(np.int64)
    ihi = np.floor((hi - origin) / h + 1e-9).astype(np.int64)
    inside = np.zeros(dist.shape, dtype=np.bool_)
    inside[ilo[0] : ihi[0] + 1, ilo[1] : ihi[1] + 1, ilo[2] : ihi[2] + 1] = True
    code = np.where(dist >= sure, CODE_SAFE, np.where(dist >= threshold, CODE_CHECK, CODE_BLOCKED))
    valid_nodes = (dist >= threshold) & inside
    # keep-out boxes: block every node whose cell (or a quarter-voxel motion step) may touch one
    grow = math.sqrt(3.0) * 0.5 * h + res / 8.0
    for box_lo, box_hi in keep_out or []:
        blo = np.asarray(box_lo, dtype=np.float64) - grow
        bhi = np.asarray(box_hi, dtype=np.float64) + grow
        a = np.clip(np.floor((blo - origin) / h).astype(np.int64), 0, np.asarray(dist.shape))
        b = np.clip(np.ceil((bhi - origin) / h).astype(np.int64) + 1, 0, np.asarray(dist.shape))
        sl = (slice(a[0], b[0]), slice(a[1], b[1]), slice(a[2], b[2]))
        inside[sl] = False
        valid_nodes[sl] = False
    code = np.where(inside, code, CODE_BLOCKED).astype(np.uint8)
    labels, _ = ndimage.label(valid_nodes, structure=np.ones((3, 3, 3), dtype=np.bool_))
    return SafeGrid(
        res=res,
        origin=origin,
        h=h,
        dist=dist,
        code=code.tobytes(),
        labels=labels.astype(np.int32),
        lower=origin + ilo * h,
        upper=origin + ihi * h,
        clearance=float(clearance),
        threshold=float(threshold),
        build_s=time.perf_counter() - t0,
    )

"""The planner's precomputed "safe" grid: free space eroded by the clearance, looked up per state.

Nodes sit every half voxel (``h = res / 2``) on voxel corners, edge and face midpoints and
centres. For such a node the nearest point of any voxel box is itself a node, so the Euclidean
distance transform (``scipy.ndimage.distance_transform_edt``) of the node grid, with every node
lying in an obstacle voxel box marked, gives the *exact* distance from each node to the obstacle
voxels (occupied, and unknown by default). Computed once per map (box).

The transform is a compiled exact EDT (:mod:`gatsbi_cli.motion.kernels`: C, or numba; same result as
``scipy.ndimage.distance_transform_edt`` of the node mask, several times faster).

A state ``p`` with nearest node ``q`` is valid when ``dist(q) - |p - q| >= clearance + res/8``:
the true clearance of ``p`` is then at least ``clearance + res/8``, so every point of a motion
sampled every quarter voxel keeps the clearance between samples too. Nodes far enough from
obstacles are marked "surely valid" so most lookups are one byte read.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from gatsbi_cli.errors import RouteError
from gatsbi_cli.sitemap import STATE_OCCUPIED, STATE_UNKNOWN, SiteMap, keys_of

CODE_BLOCKED = 0
CODE_CHECK = 1
CODE_SAFE = 2
#: Refuse grids larger than this many nodes (the grid itself ~ 6 bytes per node). Measured: the
#: 500 m box girder's 61 M-node planning box ran `gatsbi run` in 2.0 GiB peak (about 33 bytes a
#: node for the whole process), so this limit keeps a run near 5 GiB, under the 8 GiB asked.
MAX_NODES = 160_000_000


@dataclass
class SafeGrid:
    """Half-voxel node grid with exact obstacle distances and validity codes.

    origin: map-frame position of node (0, 0, 0); h: node spacing (m); d2s: per obstacle kind of
    the clearance rule, (Nx, Ny, Nz) float32 squared distance to the nearest obstacle box in node
    units (metres = sqrt(d2) * h); thresholds: the matching required distance + res/8;
    code: flattened bytes of ``CODE_*`` per node (the worst over kinds); lower/upper: planning
    bounds (map frame, node-aligned).
    """

    res: float
    origin: NDArray[np.float64]
    h: float
    d2s: list[NDArray[np.float32]]
    thresholds: list[float]
    code: bytes
    lower: NDArray[np.float64]
    upper: NDArray[np.float64]
    build_s: float = 0.0

    @property
    def shape(self) -> tuple[int, int, int]:
        """Node counts ``(nx, ny, nz)``."""
        s = self.d2s[0].shape
        return (int(s[0]), int(s[1]), int(s[2]))

    def node_of(self, points: ArrayLike) -> NDArray[np.int64]:
        """Nearest node index ``(N, 3)`` of points ``(N, 3)`` (clipped into the grid)."""
        p = np.asarray(points, dtype=np.float64).reshape(-1, 3)
        idx = np.floor((p - self.origin) / self.h + 0.5).astype(np.int64)
        return np.clip(idx, 0, np.asarray(self.shape) - 1)

    def in_bounds(self, points: ArrayLike) -> NDArray[np.bool_]:
        """Which points ``(N, 3)`` lie inside the grid's box."""
        p = np.asarray(points, dtype=np.float64).reshape(-1, 3)
        return np.all((p >= self.lower - 1e-9) & (p <= self.upper + 1e-9), axis=1)

    def valid(self, points: ArrayLike) -> NDArray[np.bool_]:
        """Vectorised version of the per-state rule ``(N,)``."""
        p = np.asarray(points, dtype=np.float64).reshape(-1, 3)
        idx = self.node_of(p)
        q = self.origin + idx * self.h
        off = np.linalg.norm(p - q, axis=1)
        ok = self.in_bounds(p)
        for d2, thr in zip(self.d2s, self.thresholds, strict=True):
            dist = np.sqrt(d2[idx[:, 0], idx[:, 1], idx[:, 2]].astype(np.float64)) * self.h
            ok &= dist - off >= thr
        return np.asarray(ok)


def build_safe_grid(
    sm: SiteMap,
    lo: ArrayLike,
    hi: ArrayLike,
    clearance: float,
    unknown_is_obstacle: bool = True,
    z_limits: tuple[float | None, float | None] = (None, None),
    keep_out: Sequence[tuple[ArrayLike, ArrayLike]] | None = None,
    unknown_clearance: float | None = None,
) -> SafeGrid:
    """Safe grid for planning inside the box ``lo``..``hi`` (map frame ``(3,)``), clipped to the
    altitude limits ``z_limits`` (map-frame z; None = no limit), avoiding ``keep_out`` boxes
    ``[(lo (3,), hi (3,)), ...]``; ``unknown_clearance`` (default ``clearance``) is kept from
    unknown voxels when they are obstacles."""
    import time

    from gatsbi_cli.motion.safety import ClearanceRule

    t0 = time.perf_counter()
    res = float(sm.res)
    h = 0.5 * res
    rule = ClearanceRule.of(clearance, unknown_is_obstacle, unknown_clearance)
    reach = max(req for _, req in rule.parts())
    sure_reach = reach + res / 8.0 + math.sqrt(3.0) * 0.5 * h + 1e-6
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
    pad = int(math.ceil((sure_reach + res) / res)) + 1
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
    from gatsbi_cli.motion import kernels as K

    d2s: list[NDArray[np.float32]] = []
    thresholds: list[float] = []
    code: NDArray[np.uint8] | None = None
    for kinds, req in rule.parts():
        obst = _kind_mask(dv.state, kinds)
        if obst.any():
            d2 = K.node_sq_distance(obst)
        else:
            d2 = np.full(tuple(int(2 * v + 1) for v in n_vox), np.float32(1e20), dtype=np.float32)
        thr = req + res / 8.0
        sure = thr + math.sqrt(3.0) * 0.5 * h + 1e-6
        c = K.node_codes(d2, (thr / h) ** 2, (sure / h) ** 2).reshape(d2.shape)
        code = c if code is None else np.minimum(code, c)
        d2s.append(d2)
        thresholds.append(thr)
    assert code is not None
    del dv
    origin = lo_key.astype(np.float64) * res
    # planning bounds: node-aligned, inside the requested box
    ilo = np.ceil((lo - origin) / h - 1e-9).astype(np.int64)
    ihi = np.floor((hi - origin) / h + 1e-9).astype(np.int64)
    shape = d2s[0].shape
    outside = np.ones(shape, dtype=np.bool_)
    outside[ilo[0] : ihi[0] + 1, ilo[1] : ihi[1] + 1, ilo[2] : ihi[2] + 1] = False
    # keep-out boxes: block every node whose cell (or a quarter-voxel motion step) may touch one
    grow = math.sqrt(3.0) * 0.5 * h + res / 8.0
    for box_lo, box_hi in keep_out or []:
        blo = np.asarray(box_lo, dtype=np.float64) - grow
        bhi = np.asarray(box_hi, dtype=np.float64) + grow
        a = np.clip(np.floor((blo - origin) / h).astype(np.int64), 0, np.asarray(shape))
        b = np.clip(np.ceil((bhi - origin) / h).astype(np.int64) + 1, 0, np.asarray(shape))
        outside[a[0] : b[0], a[1] : b[1], a[2] : b[2]] = True
    code[outside] = CODE_BLOCKED
    return SafeGrid(
        res=res,
        origin=origin,
        h=h,
        d2s=d2s,
        thresholds=thresholds,
        code=code.tobytes(),
        lower=origin + ilo * h,
        upper=origin + ihi * h,
        build_s=time.perf_counter() - t0,
    )


def _kind_mask(state: NDArray[np.int8], kinds: str) -> NDArray[np.bool_]:
    """Obstacle voxels of a dense ``state`` box for kinds occupied / unknown / both."""
    if kinds == "occupied":
        return np.asarray(state == STATE_OCCUPIED)
    if kinds == "unknown":
        return np.asarray(state == STATE_UNKNOWN)
    return np.asarray(state != 0)

"""Grid search for blocked legs: A* over the safe grid's nodes, then shortcuts.

RRT-Connect is a sampling planner: on a leg through a narrow gap it may spend its whole time
budget and find nothing although a path exists, and it cannot tell the two cases apart. The
grid search here is complete on its graph (the non-blocked nodes of the planner's
:class:`~gatsbi_cli.motion.grid.SafeGrid`, 26-connected, an edge only where the whole segment
keeps the clearance: see :mod:`gatsbi_cli.motion._gridpath` and its C twin), deterministic, and its cost is
bounded by a number of node expansions rather than by a wall-clock time.

A leg ``a -> b`` is found in four steps:

1. **ends**: ``a`` joins every non-blocked node within two node steps whose segment to ``a``
   keeps the clearance (``c_a + d_n - L >= 2 req`` per obstacle kind, ``c_a`` the exact
   clearance of ``a``); the same for ``b``;
2. **parts**: the graph's connected components are labelled once per grid (a compiled
   breadth-first pass); when ``a``'s nodes and ``b``'s share none, there is no path and nothing
   is searched (RRT-Connect's states need more room than the graph's edges, so the route stage
   does not try it either);
3. **search**: A* from ``a``'s nodes to ``b``'s, :data:`WEIGHT` x the straight distance as
   heuristic (a path at most that much longer than the graph's shortest, found with far fewer
   nodes expanded behind obstacles), at most ``max_expand`` nodes expanded (:data:`MAX_EXPAND`);
4. **shortcuts**: the node chain is pulled tight: from each kept point, the farthest later point
   whose segment passes the planner's own state rule every quarter voxel (the rule RRT-Connect's
   motions pass, :func:`gatsbi_cli.motion.planner.make_validity`) is kept next.

The result is then checked exactly like an RRT-Connect path (every quarter voxel against the
exact clearance field) by the caller.

Memory: 12 bytes per grid node of search state and 8 while labelling (4 kept), allocated on the
first search and reused: at most 20 bytes a node, 1.2 GB for the largest grid
:data:`gatsbi_cli.motion.grid.MAX_NODES` allows.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

from gatsbi_cli.motion.grid import CODE_BLOCKED, CODE_CHECK, CODE_SAFE, SafeGrid

#: Node expansions allowed per leg (a few tenths of a second of compiled search).
MAX_EXPAND = 2_000_000
#: Why a leg has no grid path when its ends' nodes lie in separate components of the graph.
SEPARATE = (
    "its ends lie in separate parts of the safe grid's search graph (no passage keeps the "
    "clearance)"
)
#: A*'s heuristic weight: paths at most this much longer than the graph's shortest (before the
#: shortcuts pull them tight), for far fewer nodes expanded around obstacles.
WEIGHT = 2.0
#: Nodes the two floods of :meth:`GridPaths._flood` may take before the whole graph is labelled
#: instead (a flood takes nodes at about the labelling pass's rate per node).
FLOOD_LIMIT = 400_000
#: How far (node steps, per axis) a leg's end may join the node graph.
END_REACH = 2

_BLOCK = np.stack(
    np.meshgrid(*[np.arange(-END_REACH, END_REACH + 1)] * 3, indexing="ij"), axis=-1
).reshape(-1, 3)


@dataclass
class GridLeg:
    """A grid-search result: ``points (P, 3)`` from ``a`` to ``b`` (ends included), or None."""

    points: NDArray[np.float64] | None
    length: float
    expanded: int
    time_s: float
    reason: str = ""
    proved: bool = False  # the ends lie in separate components of the search graph


@dataclass
class GridPaths:
    """A* over one safe grid; the search arrays are kept from leg to leg.

    ``clearance_of(points)`` gives the exact distance ``(N, K)`` of points to each obstacle
    kind of the grid's rule, in the order of ``grid.d2s``.
    """

    grid: SafeGrid
    reqs: tuple[float, ...]
    max_expand: int = MAX_EXPAND
    weight: float = WEIGHT
    searches: int = 0
    expanded: int = 0
    time_s: float = 0.0
    _code: NDArray[np.uint8] = field(init=False, repr=False)
    _d2: tuple[NDArray[np.float32], NDArray[np.float32]] = field(init=False, repr=False)
    _state: tuple[NDArray[np.float32], NDArray[np.int32], NDArray[np.int32]] | None = field(
        default=None, init=False, repr=False
    )
    _labels: NDArray[np.int32] | None = field(default=None, init=False, repr=False)
    label_s: float = 0.0
    #: prove a leg's ends apart (or not) by two floods from them before labelling the whole
    #: graph: the online horizon asks for a few legs per map, the route stage for many
    flood_first: bool = False
    floods: int = 0

    def __post_init__(self) -> None:
        self._code = np.frombuffer(self.grid.code, dtype=np.uint8)
        flat = [d2.reshape(-1) for d2 in self.grid.d2s]
        self._d2 = (flat[0], flat[-1])

    @classmethod
    def of(cls, grid: SafeGrid, max_expand: int = MAX_EXPAND) -> GridPaths:
        """The search over ``grid``; the required distances are its thresholds less res/8."""
        reqs = tuple(float(t) - grid.res / 8.0 for t in grid.thresholds)
        return cls(grid, reqs, max_expand)

    # ---- pieces -------------------------------------------------------------------------------
    def _twice(self) -> NDArray[np.float64]:
        return np.array([2.0 * self.reqs[0], 2.0 * self.reqs[-1]]) / self.grid.h

    def labels(self) -> NDArray[np.int32]:
        """Components of the search graph ``(N,)`` (0 = blocked), labelled on first use."""
        if self._labels is None:
            from gatsbi_cli.motion import kernels as K

            t0 = time.perf_counter()
            nx, ny, nz = self.grid.shape
            self._labels = K.label_graph(
                self._code, self._d2[0], self._d2[1], self._twice(), nx, ny, nz,
                K.OFFSETS, K.LENGTHS,
            )  # fmt: skip
            self.label_s = time.perf_counter() - t0
        return self._labels

    def _arrays(self) -> tuple[NDArray[np.float32], NDArray[np.int32], NDArray[np.int32]]:
        if self._state is None:
            n = len(self._code)
            self._state = (
                np.zeros(n, dtype=np.float32),
                np.full(n, -1, dtype=np.int32),
                np.zeros(n, dtype=np.int32),
            )
        return self._state

    def node_dist(self, flat: NDArray[np.int64]) -> NDArray[np.float64]:
        """Exact distance (metres) ``(N, K)`` of nodes ``flat (N,)`` to each obstacle kind."""
        h = self.grid.h
        cols = [np.sqrt(d2.reshape(-1)[flat].astype(np.float64)) * h for d2 in self.grid.d2s]
        return np.stack(cols, axis=1)

    def end_nodes(
        self, p: NDArray[np.float64], clear: NDArray[np.float64], loose: bool = False
    ) -> tuple[NDArray[np.int64], NDArray[np.float64]]:
        """Nodes ``(M,)`` the point ``p (3,)`` (exact clearance ``clear (K,)``) joins with a safe
        segment, and the segments' lengths in node steps. ``loose``: also the nodes a planner
        motion leaving ``p`` may pass first (the rule less a quarter node step), for proofs."""
        grid = self.grid
        shape = np.asarray(grid.shape)
        idx = grid.node_of(p)[0][None, :] + _BLOCK
        idx = idx[np.all((idx >= 0) & (idx < shape), axis=1)]
        flat = (idx[:, 0] * shape[1] + idx[:, 1]) * shape[2] + idx[:, 2]
        keep = self._code[flat] != CODE_BLOCKED
        idx, flat = idx[keep], flat[keep]
        if len(flat) == 0:
            return flat, np.zeros(0)
        q = grid.origin + idx * grid.h
        ln = np.linalg.norm(q - p[None, :], axis=1)
        dn = self.node_dist(flat)
        ok = np.all(
            clear[None, :] + dn - ln[:, None] >= 2.0 * np.asarray(self.reqs)[None, :], axis=1
        )
        return flat[ok], ln[ok] / grid.h

    def parts_near(self, p: NDArray[np.float64], clear: NDArray[np.float64]) -> frozenset[int]:
        """Components of the search graph the point ``p (3,)`` (exact clearance ``clear (K,)``)
        may join through its loose end nodes (:meth:`end_nodes`)."""
        flat, _ = self.end_nodes(p, clear, loose=True)
        lab = self.labels()[flat]
        return frozenset(int(v) for v in lab[lab > 0])

    def rule_ok(self, points: NDArray[np.float64]) -> NDArray[np.bool_]:
        """The planner's state rule ``(N,)`` (a byte lookup, exact near obstacles)."""
        grid = self.grid
        idx = grid.node_of(points)
        shape = grid.shape
        flat = (idx[:, 0] * shape[1] + idx[:, 1]) * shape[2] + idx[:, 2]
        c = self._code[flat]
        ok = c == CODE_SAFE
        near = np.flatnonzero(c == CODE_CHECK)
        if len(near):
            off = np.linalg.norm(points[near] - (grid.origin + idx[near] * grid.h), axis=1)
            fine = np.ones(len(near), dtype=np.bool_)
            for d2, thr in zip(grid.d2s, grid.thresholds, strict=True):
                d = np.sqrt(d2.reshape(-1)[flat[near]].astype(np.float64)) * grid.h
                fine &= d - off >= thr
            ok[near] = fine
        return np.asarray(ok & grid.in_bounds(points))

    def segment_ok(self, a: NDArray[np.float64], b: NDArray[np.float64]) -> bool:
        """Whether every quarter-voxel inner sample of ``a -> b`` passes :meth:`rule_ok`."""
        n = int(math.ceil(float(np.linalg.norm(b - a)) / (self.grid.res / 4.0)))
        if n <= 1:
            return True
        t = np.arange(1, n, dtype=np.float64)[:, None] / n
        return bool(np.all(self.rule_ok(a[None, :] + t * (b - a)[None, :])))

    def shortcut(self, pts: NDArray[np.float64]) -> NDArray[np.float64]:
        """``pts (P, 3)`` pulled tight: consecutive points always stay joined, longer jumps
        are taken when :meth:`segment_ok` allows (probed at doubling strides, then bisected)."""
        out = [pts[0]]
        i, last = 0, len(pts) - 1
        while i < last:
            good, step = i + 1, 1
            bad = last + 1
            while True:  # doubling probe
                j = min(i + 2 * step, last)
                if j <= good:
                    break
                if self.segment_ok(pts[i], pts[j]):
                    good, step = j, 2 * step
                    if j == last:
                        break
                else:
                    bad = j
                    break
            while bad - good > 1:  # bisect between the last good and the first bad stride
                mid = (good + bad) // 2
                if self.segment_ok(pts[i], pts[mid]):
                    good = mid
                else:
                    bad = mid
            out.append(pts[good])
            i = good
        return np.asarray(out)

    def _flood(
        self,
        a: NDArray[np.float64],
        clear_a: NDArray[np.float64],
        b: NDArray[np.float64],
        clear_b: NDArray[np.float64],
    ) -> int:
        """With :attr:`flood_first`: 1 when the graph joins the loose end nodes of ``a`` and
        ``b`` (those :meth:`parts_near` labels), 0 when it proves them apart, -1 when the floods
        gave up (:data:`FLOOD_LIMIT` nodes) or were not run: then label the graph."""
        if not self.flood_first:
            return -1
        from gatsbi_cli.motion import kernels as K

        self.floods += 1
        fa, _ = self.end_nodes(a, clear_a, loose=True)
        fb, _ = self.end_nodes(b, clear_b, loose=True)
        nx, ny, nz = self.grid.shape
        return int(
            K.flood_meet(
                self._code,
                self._d2[0],
                self._d2[1],
                self._twice(),
                nx,
                ny,
                nz,
                fa.astype(np.int64),
                fb.astype(np.int64),
                K.OFFSETS,
                K.LENGTHS,
                FLOOD_LIMIT,
            )  # fmt: skip
        )

    # ---- a leg --------------------------------------------------------------------------------
    def find(
        self,
        a: NDArray[np.float64],
        b: NDArray[np.float64],
        clear_a: NDArray[np.float64],
        clear_b: NDArray[np.float64],
    ) -> GridLeg:
        """The shortest node path from ``a (3,)`` to ``b (3,)`` (exact clearances ``clear_a``,
        ``clear_b`` ``(K,)`` per obstacle kind), pulled tight; points None when there is none
        within :attr:`max_expand` expansions."""
        from gatsbi_cli.motion import kernels as K

        t0 = time.perf_counter()
        joined = self._flood(a, clear_a, b, clear_b) if self._labels is None else -1
        if joined == 0 or (
            joined < 0 and not self.parts_near(a, clear_a) & self.parts_near(b, clear_b)
        ):
            dt = time.perf_counter() - t0
            self.time_s += dt
            return GridLeg(None, math.inf, 0, dt, SEPARATE, proved=True)
        src, src_g = self.end_nodes(a, clear_a)
        dst, dst_g = self.end_nodes(b, clear_b)
        order = np.argsort(dst)  # the kernel's goal table is sorted (the nodes are distinct)
        dst, dst_g = dst[order], dst_g[order]
        if (
            self._labels is not None
            and not np.intersect1d(self._labels[src], self._labels[dst]).size
        ):
            dt = time.perf_counter() - t0
            self.time_s += dt
            return GridLeg(None, math.inf, 0, dt, "the leg's ends join the grid only too tightly")
        g, parent, stamp = self._arrays()
        self.searches += 1
        if self.searches >= 2**30 - 1:  # stamps wrap: start over
            stamp[:] = 0
            self.searches = 1
        nx, ny, nz = self.grid.shape
        twice = self._twice()
        target = (b - self.grid.origin) / self.grid.h
        end, expanded, _cost = K.astar(
            self._code,
            self._d2[0],
            self._d2[1],
            twice,
            nx,
            ny,
            nz,
            src,
            src_g,
            dst,
            dst_g,
            target,
            g,
            parent,
            stamp,
            self.searches,
            self.max_expand,
            K.OFFSETS,
            K.LENGTHS,
            self.weight,
            END_REACH * math.sqrt(3.0) + 1e-6,
        )
        self.expanded += int(expanded)
        if end < 0:
            why = (
                f"no grid path within {self.max_expand} node expansions"
                if expanded > self.max_expand
                else "no path over the safe grid's nodes"
            )
            dt = time.perf_counter() - t0
            self.time_s += dt
            return GridLeg(None, math.inf, int(expanded), dt, why)
        chain = []
        n = int(end)
        while n >= 0:
            chain.append(n)
            n = int(parent[n])
        chain.reverse()
        flat = np.asarray(chain, dtype=np.int64)
        ijk = np.stack(np.unravel_index(flat, (nx, ny, nz)), axis=1)
        nodes = self.grid.origin + ijk * self.grid.h
        pts = self.shortcut(np.vstack([a[None, :], nodes, b[None, :]]))
        length = float(np.linalg.norm(np.diff(pts, axis=0), axis=1).sum())
        dt = time.perf_counter() - t0
        self.time_s += dt
        return GridLeg(pts, length, int(expanded), dt)

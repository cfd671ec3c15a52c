"""The lazy loop of the route stage: plan the tour's legs, correct edge costs, re-solve.

:class:`LazyLoop` owns the state the loop shares between rounds: the planned legs (cached by
vertex pair), the edge-cost overrides handed to the solver, the counters and timings, and the
viewpoints dropped so far. Each round

1. repairs the tour (a vertex that became unreachable is replaced by the nearest reachable
   vertex of its cluster, or its cluster is removed) and re-solves if it changed;
2. plans every leg of the tour not planned yet (:meth:`LazyLoop.evaluate`: straight line first;
   when it is blocked, the grid search of :mod:`gatsbi_cli.motion.gridpath` and RRT-Connect in
   the order ``--leg-planner`` says); a leg longer than ``dd`` x its straight line gets its planned
   length as the edge cost, a leg without a path is forbidden; re-solve warm and repeat until no
   cost changes or the iteration cap is hit;
3. if legs the planner could not fly are still in the tour, gives up one viewpoint of each
   (:meth:`LazyLoop.drop_unflyable`) and goes back to 1.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import NDArray

from gatsbi_cli.errors import RouteError
from gatsbi_cli.motion.safety import TOLERANCE, ClearanceField, sample_polyline
from gatsbi_cli.route_file import DroppedSummary

if TYPE_CHECKING:
    from gatsbi_cli.gtsp import GtspInstance
    from gatsbi_cli.motion.config import RouteConfig
    from gatsbi_cli.motion.grid import SafeGrid
    from gatsbi_cli.motion.gridpath import GridPaths
    from gatsbi_cli.motion.limits import RouteLimits
    from gatsbi_cli.motion.reach import LazyLegCheck, LegCheck

#: Why a proved leg has no path.
NO_PATH = "its ends lie in separate components of the safe grid"
#: Vertex pair ``(i, j)`` with ``i < j``: the key of a leg in both directions.
LegKey = tuple[int, int]


@dataclass
class Leg:
    """A planned leg: ``points (P, 3)`` from the smaller vertex id to the larger, or None."""

    points: NDArray[np.float64] | None
    length: float
    straight: float
    how: str  # "straight" | "rrt" | "grid" | "none"
    time_s: float = 0.0
    reason: str = ""
    proved: bool = False  # no path can exist (told by the safe grid's components, not RRT)


@dataclass
class LegStats:
    """Counters of the lazy loop (legs by how they were flown, RRT-Connect effort)."""

    straight: int = 0
    rrt: int = 0
    grid: int = 0
    grid_expanded: int = 0
    none: int = 0
    proved: int = 0
    over_dd: int = 0
    iterations: int = 0
    wall_capped: int = 0


@dataclass
class Dropped:
    """A viewpoint given up, with why and what became of its cluster."""

    vertex: int
    position: list[float]
    reason: str

    def to_json(self) -> DroppedSummary:
        """The ``summary.dropped`` entry."""
        return {"vertex": self.vertex, "position": self.position, "reason": self.reason}


def fmt_point(p: NDArray[np.float64] | list[float]) -> str:
    """``(x, y, z)`` with centimetres, for messages."""
    return "(" + ", ".join(f"{float(v):.2f}" for v in p) + ")"


def cyc_legs(tour: list[int]) -> list[tuple[int, int]]:
    """The legs of the closed tour, in flight order."""
    return [(tour[i], tour[(i + 1) % len(tour)]) for i in range(len(tour))]


def leg_key(u: int, v: int) -> LegKey:
    """The direction-free key of the leg between ``u`` and ``v``."""
    return (min(u, v), max(u, v))


def rotate(tour: list[int], start: int) -> list[int]:
    """``tour`` rotated to begin at ``start``.

    Raises
    ------
    RouteError
        The tour does not visit ``start``.
    """
    if start not in tour:
        raise RouteError(f"the tour does not visit the start vertex {start + 1} (1-based)")
    i = tour.index(start)
    return tour[i:] + tour[:i]


def subinstance(
    inst: GtspInstance, keep: NDArray[np.int64]
) -> tuple[GtspInstance, NDArray[np.int64]]:
    """The instance restricted to vertices ``keep`` (sorted); also old -> new id map (-1 = gone)."""
    from gatsbi_cli.gtsp import GtspInstance

    old2new = np.full(inst.n, -1, dtype=np.int64)
    old2new[keep] = np.arange(len(keep))
    sets = [old2new[s][old2new[s] >= 0] for s in inst.sets]
    sets = [s for s in sets if len(s)]
    matrix = inst.matrix[np.ix_(keep, keep)] if inst.matrix is not None else None
    coords = inst.coords[keep] if inst.coords is not None else None
    ov = {
        (int(old2new[a]), int(old2new[b])): c
        for (a, b), c in inst.overrides.items()
        if old2new[a] >= 0 and old2new[b] >= 0
    }
    sub = GtspInstance(
        name=inst.name,
        n=len(keep),
        sets=sets,
        weight_type=inst.weight_type,
        matrix=matrix,
        coords=coords,
        comment=inst.comment,
        symmetric=inst.symmetric,
        overrides=ov,
    )
    return sub, old2new


@dataclass
class _Sub:
    """The instance over the reachable vertices, with the id maps both ways."""

    inst: GtspInstance
    old2new: NDArray[np.int64]
    new2old: NDArray[np.int64]


@dataclass
class LazyLoop:
    """State and steps of the lazy evaluation (see the module docstring).

    ``safe_grid`` builds (once) the planner's grid; ``reach``/``reasons`` come from the
    reachability step and are extended here when viewpoints are given up.
    """

    inst: GtspInstance
    pos: NDArray[np.float64]
    start: int
    cfg: RouteConfig
    limits: RouteLimits
    fld: ClearanceField
    res: float
    safe_grid: Callable[[], SafeGrid]
    reach: NDArray[np.bool_]
    reasons: dict[int, str]
    rrt_range: float
    leg_check: LegCheck | LazyLegCheck | None = None
    #: the grid search proves a leg's ends apart by flooding from them before it labels its
    #: whole graph (:attr:`gatsbi_cli.motion.gridpath.GridPaths.flood_first`)
    grid_flood_first: bool = False
    say: Callable[[str], None] = lambda _m: None
    legs: dict[LegKey, Leg] = field(default_factory=dict)
    overrides: dict[LegKey, int | None] = field(default_factory=dict)
    stats: LegStats = field(default_factory=LegStats)
    dropped: list[Dropped] = field(default_factory=list)
    resolves: int = 0
    resolves_after_drops: int = 0  # not under max_iterations: the cap bounds the lazy loop only
    capped: bool = False
    pruned: int = 0
    plan_s: float = 0.0
    solve_s: float = 0.0
    _grid_paths: GridPaths | None = field(default=None, init=False, repr=False)
    _parts: dict[int, frozenset[int]] = field(default_factory=dict, init=False, repr=False)

    @property
    def step(self) -> float:
        """Sampling step of the straight-line and planned-path checks (a quarter voxel)."""
        return self.res / 4.0

    # ---- legs --------------------------------------------------------------------------------
    def straight_clear(self, keys: list[LegKey]) -> list[bool]:
        """Batch test of straight legs: every inner sample keeps clearance + res/8."""
        if not keys:
            return []
        parts = []
        owner = []
        for n_, (i, j) in enumerate(keys):
            smp, _ = sample_polyline(np.stack([self.pos[i], self.pos[j]]), self.step)
            parts.append(smp[1:-1])
            owner.append(np.full(len(smp) - 2, n_, dtype=np.int64))
        inner = np.concatenate(parts)
        own = np.concatenate(owner)
        bad = ~self.limits.in_fly_box(inner)
        bad |= self.limits.in_keep_out(inner, self.res / 8.0)
        bad |= self.fld.slack(inner, extra=self.res / 8.0) < -TOLERANCE
        blocked = np.zeros(len(keys), dtype=np.bool_)
        blocked[own[bad]] = True
        return [not x for x in blocked.tolist()]

    def plan_blocked(self, i: int, j: int, straight: float) -> Leg:
        """Plan the blocked leg from vertex ``i`` to ``j`` with the planners of
        ``cfg.leg_planner`` in turn (:data:`gatsbi_cli.motion.config.LEG_PLANNERS`); the first
        path that passes the exact clearance check is kept."""
        from gatsbi_cli.motion.config import LEG_PLANNERS

        whys: list[str] = []
        for how in LEG_PLANNERS[self.cfg.leg_planner]:
            proved = False
            if how == "grid":
                pts, length, why, proved = self._grid_leg(i, j)
            else:
                pts, length, why = self._rrt_leg(i, j, 4.0 if how == "rrt4" else 1.0)
            if pts is None:
                whys.append(why)
                if proved:  # RRT-Connect's states need more room than the graph's edges
                    break
                continue
            if self._exact_ok(i, j, pts, how):
                return Leg(pts, length, straight, "grid" if how == "grid" else "rrt")
            whys.append(f"the {how} path failed the exact clearance check")
        reason = "; ".join(dict.fromkeys(whys))
        return Leg(None, math.inf, straight, "none", reason=reason, proved=proved)

    def _rrt_leg(
        self, i: int, j: int, factor: float
    ) -> tuple[NDArray[np.float64] | None, float, str]:
        """RRT-Connect for ``factor`` x the planner time: points or None, length, why not."""
        from gatsbi_cli.motion import planner

        res = planner.plan_leg(
            self.safe_grid(),
            self.pos[i],
            self.pos[j],
            self.cfg.planner_time * factor,
            planner.leg_seed(self.cfg.seed, i, j),
            rrt_range=self.rrt_range,
        )
        self.stats.iterations += res.iterations
        self.stats.wall_capped += int(res.wall_capped)
        t = self.cfg.planner_time * factor
        return res.points, res.length, f"RRT-Connect found no path in {t:g} s"

    def grid_paths(self) -> GridPaths:
        """The grid search over the planner's safe grid (built on first use)."""
        if self._grid_paths is None:
            from gatsbi_cli.motion.gridpath import GridPaths

            self._grid_paths = GridPaths.of(self.safe_grid())
            self._grid_paths.flood_first = self.grid_flood_first
        return self._grid_paths

    def _grid_leg(self, i: int, j: int) -> tuple[NDArray[np.float64] | None, float, str, bool]:
        """A* over the safe grid (:mod:`gatsbi_cli.motion.gridpath`): points or None, length,
        why not, and whether the search graph proves there is no path."""
        a, b = self.pos[i], self.pos[j]
        d = self.fld.distances(np.stack([a, b]))
        clear = np.stack(list(d.values()), axis=1)
        res = self.grid_paths().find(a, b, clear[0], clear[1])
        self.stats.grid_expanded += res.expanded
        return res.points, res.length, res.reason, res.proved

    def _exact_ok(self, i: int, j: int, pts: NDArray[np.float64], how: str) -> bool:
        """Every quarter-voxel sample of the planned path keeps the exact clearance."""
        chk, _ = sample_polyline(pts, self.step)
        bad_s = self.fld.slack(chk)
        if np.all(bad_s >= -TOLERANCE):
            return True
        w_ = int(np.argmin(bad_s))
        self.say(
            f"leg {i + 1}-{j + 1}: {how} path fails the exact check at {fmt_point(chk[w_])} "
            f"(slack {bad_s[w_]:.3f} m, sample {w_} of {len(chk)})"
        )
        return False

    def evaluate(self, keys: list[LegKey]) -> list[Leg]:
        """Plan the legs ``keys``: the straight line when it is clear, else RRT-Connect."""
        t0 = time.perf_counter()
        clear = self.straight_clear(keys)
        out = []
        for (i, j), ok_line in zip(keys, clear, strict=True):
            t1 = time.perf_counter()
            a, b = self.pos[i], self.pos[j]
            straight = float(np.linalg.norm(b - a))
            if ok_line:
                self.stats.straight += 1
                out.append(Leg(np.stack([a, b]), straight, straight, "straight"))
                continue
            if self.leg_check is not None and not self.leg_check.may_connect(a, b):
                self.stats.none += 1
                self.stats.proved += 1
                out.append(Leg(None, math.inf, straight, "none", reason=NO_PATH, proved=True))
                continue
            leg = self.plan_blocked(i, j, straight)
            if leg.how == "rrt":
                self.stats.rrt += 1
            elif leg.how == "grid":
                self.stats.grid += 1
            else:
                self.stats.none += 1
                self.stats.proved += int(leg.proved)
            leg.time_s = time.perf_counter() - t1
            out.append(leg)
        self.plan_s += time.perf_counter() - t0
        return out

    # ---- tours -------------------------------------------------------------------------------
    def sub(self) -> _Sub:
        """The instance over the currently reachable vertices."""
        keep = np.flatnonzero(self.reach)
        inst, old2new = subinstance(self.inst, keep)
        return _Sub(inst, old2new, keep)

    def resolve(self, tour: list[int], sub: _Sub) -> list[int]:
        """Re-solve ``sub`` warm from ``tour`` with the current edge-cost overrides."""
        from gatsbi_cli.gtsp import solve

        ov = {
            (int(sub.old2new[a]), int(sub.old2new[b])): c
            for (a, b), c in self.overrides.items()
            if sub.old2new[a] >= 0 and sub.old2new[b] >= 0
        }
        t0 = time.perf_counter()
        res = solve(
            sub.inst.with_overrides(ov) if ov else sub.inst,
            mode=self.cfg.solve_mode,
            time_limit=self.cfg.solve_time,
            seed=self.cfg.seed if self.cfg.seed > 0 else 1,
            init_tour=[int(sub.old2new[v]) for v in tour],
            budget_scale=self.cfg.solve_budget,
        )
        self.solve_s += time.perf_counter() - t0
        self.resolves += 1
        return rotate([int(sub.new2old[v]) for v in res.tour], self.start)

    def repair(self, tour: list[int]) -> tuple[list[int], bool]:
        """Replace unreachable vertices of ``tour`` within their cluster, or drop the cluster.

        Returns the repaired tour and whether anything changed; records every drop.
        """
        set_of = self.inst.set_of
        repaired: list[int] = []
        changed = False
        for v in tour:
            if self.reach[v]:
                repaired.append(v)
                continue
            changed = True
            members = self.inst.sets[int(set_of[v])]
            alive = members[self.reach[members]]
            if len(alive):
                w = int(alive[np.argmin(np.linalg.norm(self.pos[alive] - self.pos[v], axis=1))])
                repaired.append(w)
                what = f"cluster {int(set_of[v]) + 1} is served by vertex {w + 1} instead"
            else:
                what = f"cluster {int(set_of[v]) + 1} removed: none of its {len(members)} viewpoints is reachable"
            d = Dropped(
                int(v),
                [float(x) for x in self.pos[v]],
                f"{self.reasons.get(v, 'unreachable')}; {what}",
            )
            self.dropped.append(d)
            self.say(f"dropped viewpoint {v + 1} at {fmt_point(self.pos[v])}: {d.reason}")
        return repaired, changed

    def settle(self, tour: list[int], sub: _Sub) -> list[int]:
        """Plan the tour's new legs and re-solve until no edge cost changes (or the cap)."""
        while True:
            updated = False
            todo = sorted({leg_key(u, v) for u, v in cyc_legs(tour)} - set(self.legs))
            n_over = n_none = 0
            for key, leg in zip(todo, self.evaluate(todo), strict=True):
                self.legs[key] = leg
                if leg.points is None:
                    self.overrides[key] = None
                    n_none += 1
                    updated = True
                elif leg.length > self.cfg.dd * leg.straight + 1e-9:
                    self.overrides[key] = int(round(leg.length * 100.0))
                    self.stats.over_dd += 1
                    n_over += 1
                    updated = True
            self.say(
                f"lazy round {self.resolves}: {len(todo)} new legs, {n_over} longer than "
                f"{self.cfg.dd:g} x straight, {n_none} without a path"
            )
            if not updated:
                return tour
            if self.resolves >= self.cfg.max_iterations:
                self.capped = True
                return tour
            tour = self.resolve(tour, sub)

    def failed_legs(self, tour: list[int]) -> list[tuple[int, int]]:
        """Legs of ``tour`` the planner found no path for."""
        return [(u, v) for u, v in cyc_legs(tour) if self.legs[leg_key(u, v)].points is None]

    def drop_unflyable(self, failed: list[tuple[int, int]]) -> None:
        """Give up one viewpoint of each failed leg, all at once (one re-solve per round).

        Prefers viewpoints that touch several failed legs of the tour, then those with more
        failed legs overall; never the take-off.
        """
        fails: dict[int, int] = {}
        for key, leg in self.legs.items():
            if leg.points is None:
                for w in key:
                    fails[w] = fails.get(w, 0) + 1
        in_tour: dict[int, int] = {}
        for key in failed:
            for w in key:
                in_tour[w] = in_tour.get(w, 0) + 1
        chosen: set[int] = set()
        for u, v in failed:
            if u in chosen or v in chosen:
                continue
            cands = [w for w in (u, v) if w != self.start]
            w = max(cands, key=lambda x: (self.cut_off(x), in_tour.get(x, 0), fails.get(x, 0), x))
            chosen.add(w)
            self.reach[w] = False
            leg = self.legs[leg_key(u, v)]
            self.reasons[w] = (
                f"no collision-free leg to it can exist ({leg.reason})"
                if leg.proved and leg.reason == NO_PATH
                else f"no collision-free leg to it ({leg.reason})"
                if leg.proved
                else f"no collision-free leg found to it ({leg.reason}); raise --planner-time "
                "or lower --clearance"
            )

    def cut_off(self, v: int) -> bool:
        """Whether the grid search already showed that vertex ``v`` lies in another part of its
        graph than the take-off (False when the graph was never needed)."""
        gp = self._grid_paths
        if gp is None or gp._labels is None:
            return False
        if v not in self._parts:
            d = self.fld.distances(self.pos[v][None, :])
            clear = np.array([float(x[0]) for x in d.values()])
            self._parts[v] = gp.parts_near(self.pos[v], clear)
        if self.start not in self._parts:
            self.cut_off(self.start)
        return not (self._parts[v] & self._parts[self.start])

    def prune_cut_off(self) -> int:
        """With the grid search first (``--leg-planner grid``): give up, before any leg is
        planned, the viewpoints in another part of the search graph than the take-off that no
        clear straight line joins to one of their 8 nearest viewpoints in the take-off's part.
        A leg that the graph cannot join would otherwise only fail later, one re-solve at a time.
        Returns how many were given up."""
        if self.cfg.leg_planner != "grid":
            return 0
        from scipy.spatial import cKDTree

        alive = np.flatnonzero(self.reach)
        gp = self.grid_paths()
        d = self.fld.distances(self.pos[alive])
        clear = np.stack(list(d.values()), axis=1)
        for k, v in enumerate(alive.tolist()):
            self._parts[v] = gp.parts_near(self.pos[v], clear[k])
        home = self._parts.get(self.start, frozenset())
        if not home:
            return 0
        cut = [v for v in alive.tolist() if not (self._parts[v] & home)]
        joined = [v for v in alive.tolist() if self._parts[v] & home]
        if not cut:
            return 0
        tree = cKDTree(self.pos[joined])
        k = min(8, len(joined))
        _, nb = tree.query(self.pos[cut], k=k)
        nb = np.asarray(nb).reshape(len(cut), k)
        keys = [(v, joined[int(n)]) for v, row in zip(cut, nb, strict=True) for n in row]
        ok = self.straight_clear(keys)
        rescued = {v for (v, _), c in zip(keys, ok, strict=True) if c}
        n_drop = 0
        for v in cut:
            if v in rescued or v == self.start:
                continue
            self.reach[v] = False
            self.reasons[v] = (
                "no collision-free leg to it (it lies in another part of the safe grid's search "
                "graph than the take-off, and no clear straight line joins it to the take-off's "
                "part); lower --clearance"
            )
            n_drop += 1
        self.say(f"{n_drop} viewpoints cut off from the take-off by the grid search's graph")
        return n_drop

    def run(self, tour0: list[int], clearance: float) -> list[int]:
        """The loop: repair, settle, drop unflyable viewpoints, until every leg is flyable.

        Raises
        ------
        RouteError
            Fewer than two clusters can be reached from the take-off.
        """
        tour = list(tour0)
        self.pruned = self.prune_cut_off()
        while True:
            sub = self.sub()
            tour, changed = self.repair(tour)
            if sub.inst.m < 2:
                first = self.dropped[0].reason if self.dropped else ""
                raise RouteError(
                    "no viewpoint can be reached from the take-off with "
                    f"{clearance:g} m clearance ({len(self.dropped)} dropped: {first})"
                )
            if changed:
                tour = self.resolve(tour, sub)
                self.resolves_after_drops += 1
            tour = self.settle(tour, sub)
            failed = self.failed_legs(tour)
            if not failed:
                return tour
            self.drop_unflyable(failed)

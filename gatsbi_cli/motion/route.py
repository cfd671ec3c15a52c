"""Route stage: collision-free legs for a GTSP tour, with lazy evaluation of edge costs.

Walk the tour; every leg is first tried as a straight line (sampled every quarter voxel, exact
clearance), and only when that is blocked planned with RRT-Connect on the safe grid. A planned
leg longer than ``dd`` times its straight line gets its real length (centimetres) as the edge
cost; a leg without a path is forbidden; then the GTSP is re-solved warm from the current
tour. This repeats until every leg of the tour is planned (cached by vertex pair) or the
iteration cap is reached. Viewpoints that cannot be reached from the take-off are dropped
before that (their cluster is served by another vertex, or removed when it has none).

:func:`route_tour` is the entry point; :class:`RouteStage` runs it as named steps, each
callable alone::

    stage = RouteStage(sm, plan, cfg)      # limits: clearance, altitude, flyable box
    stage.build_fields()                   # exact obstacle distances, safe grid, its components
    reach = stage.reachability()           # which viewpoints the take-off can reach, and why not
    loop = stage.lazy_loop(reach)          # plan legs, correct costs, re-solve (motion/lazy.py)
    tour = loop.run(stage.tour0, stage.limits.clearance)
    wps = stage.waypoints(tour, loop.legs) # take-off, photos and path points, landing
    route = stage.finish(tour, loop, wps)  # params, independent safety check, summary
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any, Protocol

import numpy as np
from numpy.typing import NDArray

from gatsbi_cli.clearance import surface_bound
from gatsbi_cli.errors import RouteError
from gatsbi_cli.motion.config import RouteConfig, config_json
from gatsbi_cli.motion.lazy import LazyLoop, Leg, LegKey, cyc_legs, fmt_point, leg_key, rotate
from gatsbi_cli.motion.limits import PlanVertices, RouteLimits, plan_vertices, route_limits
from gatsbi_cli.route_file import (
    ROUTE_KIND,
    ROUTE_VERSION,
    Route,
    RouteSummary,
    Waypoint,
    make_waypoint,
)
from gatsbi_cli.sitemap import SiteMap

if TYPE_CHECKING:
    from gatsbi_cli.documents import PlanMeta
    from gatsbi_cli.gtsp import GtspInstance
    from gatsbi_cli.motion.grid import SafeGrid
    from gatsbi_cli.motion.reach import LazyLegCheck
    from gatsbi_cli.motion.safety import ClearanceField, ClearanceRule, SafetyReport

__all__ = [
    "ROUTE_KIND",
    "ROUTE_VERSION",
    "PlanLike",
    "Reachability",
    "Route",
    "RouteConfig",
    "RouteStage",
    "config_json",
    "route_tour",
]


class PlanLike(Protocol):
    """What the route stage needs of a plan: the instance and the sidecar body."""

    instance: GtspInstance
    meta: PlanMeta


@dataclass
class Reachability:
    """Which vertices can be reached from the take-off (``reach (n,) bool``), and why not."""

    reach: NDArray[np.bool_]
    reasons: dict[int, str]


def _too_close(v: int, dist: dict[str, NDArray[np.float64]], rule: ClearanceRule) -> str:
    """Why vertex ``v`` breaks the clearance rule (distances per obstacle kind)."""
    names = {"occupied": "occupied", "unknown": "unknown", "both": "occupied or unknown"}
    need = {"occupied": rule.occupied_m, "unknown": rule.unknown_m, "both": rule.occupied_m}
    for kinds, d in dist.items():
        if d[v] <= 0:
            return f"inside an {names[kinds]} voxel"
    for kinds, d in dist.items():
        if d[v] < (need[kinds] or 0.0) - 1e-9:
            return f"only {d[v]:.2f} m from an {names[kinds]} voxel (needs {need[kinds]:g} m)"
    return "too close to an obstacle"


class RouteStage:
    """The route stage of one plan and tour, as named steps (see the module docstring).

    Parameters
    ----------
    sm : SiteMap
        The map the plan was made on.
    plan : PlanLike
        The plan: ``instance`` and its sidecar ``meta``.
    tour : list of int
        0-based vertices of ``plan.instance``, one per set.
    cfg : RouteConfig
        Options.
    progress : callable, optional
        ``(message: str) -> None`` for stage notes.

    Raises
    ------
    RouteError
        The plan sidecar lacks positions, the tour misses the take-off, or the altitude limits
        leave no room.
    """

    def __init__(
        self,
        sm: SiteMap,
        plan: PlanLike,
        tour: list[int],
        cfg: RouteConfig,
        progress: Callable[[str], None] | None = None,
    ) -> None:
        self.t_start = time.perf_counter()
        self.sm = sm
        self.inst = plan.instance
        self.meta = plan.meta
        self.cfg = cfg
        self.say: Callable[[str], None] = progress or (lambda _m: None)
        self.verts: PlanVertices = plan_vertices(self.meta, self.inst.n)
        self.limits: RouteLimits = route_limits(sm, self.meta, self.verts.pos, cfg)
        self.tour0 = rotate(self.inst.check_tour(tour), self.verts.start)
        self.rrt_range = cfg.rrt_range if cfg.rrt_range is not None else 8.0 * sm.res
        self.grid_s = 0.0
        self.check_s = 0.0
        self._fld: ClearanceField | None = None
        self._legs: LazyLegCheck | None = None
        self._grid: SafeGrid | None = None

    # ---- fields --------------------------------------------------------------------------------
    def build_fields(self) -> None:
        """Exact obstacle distances over the planning box; the planner's safe grid and its
        components (:mod:`gatsbi_cli.motion.reach`, labelled when a blocked leg first asks)."""
        from gatsbi_cli.motion.reach import LazyLegCheck
        from gatsbi_cli.motion.safety import ClearanceField

        t0 = time.perf_counter()
        lim = self.limits
        self._fld = ClearanceField(self.sm, lim.lo, lim.hi, lim.rule, extra=self.sm.res / 8.0)
        self.grid_s += time.perf_counter() - t0
        self.safe_grid()
        self._legs = LazyLegCheck(self.safe_grid, self._add_grid_s)

    def _add_grid_s(self, seconds: float) -> None:
        self.grid_s += seconds

    @property
    def fld(self) -> ClearanceField:
        """The exact clearance field (built by :meth:`build_fields` on first use)."""
        if self._fld is None:
            self.build_fields()
        assert self._fld is not None
        return self._fld

    @property
    def leg_check(self) -> LazyLegCheck:
        """Components of the planner's safe grid (built by :meth:`build_fields` on first use)."""
        if self._legs is None:
            self.build_fields()
        assert self._legs is not None
        return self._legs

    def safe_grid(self) -> SafeGrid:
        """The planner's safe grid (built once, by :meth:`build_fields`)."""
        from gatsbi_cli.motion.grid import build_safe_grid

        if self._grid is None:
            lim, cfg = self.limits, self.cfg
            t0 = time.perf_counter()
            g = build_safe_grid(
                self.sm,
                lim.lo,
                lim.hi,
                lim.clearance,
                cfg.unknown_is_obstacle,
                (lim.z_lo, lim.z_hi),
                lim.keep_out,
                cfg.unknown_clearance,
            )
            self.grid_s += time.perf_counter() - t0
            self.say(
                f"safe grid {g.shape[0]}x{g.shape[1]}x{g.shape[2]} nodes at {g.h:g} m "
                f"({lim.rule.describe()}) in {g.build_s:.2f} s"
            )
            self._grid = g
        return self._grid

    # ---- reachability --------------------------------------------------------------------------
    def reachability(self) -> Reachability:
        """Which vertices are flyable and connected to the take-off through free space.

        Raises
        ------
        RouteError
            The take-off itself is outside the flyable box, in a keep-out box or too close to
            an obstacle.
        """
        from gatsbi_cli.motion.reach import reachable_in
        from gatsbi_cli.motion.safety import TOLERANCE

        pos, start, lim, n = self.verts.pos, self.verts.start, self.limits, self.verts.n
        vslack = self.fld.slack(pos)
        vdist = self.fld.distances(pos)
        inb = lim.in_fly_box(pos)
        kept_out = lim.in_keep_out(pos)
        reasons: dict[int, str] = {}
        for v in range(n):
            if not inb[v]:
                reasons[v] = (
                    f"outside the flyable box (altitude limits z {lim.z_lo}..{lim.z_hi} m in the "
                    "map frame, or beyond the map)"
                )
            elif kept_out[v]:
                reasons[v] = "inside a keep-out box"
            elif vslack[v] < -TOLERANCE:
                reasons[v] = _too_close(v, vdist, lim.rule)
        if start in reasons:
            raise RouteError(
                f"the take-off (start vertex {start + 1}) at {fmt_point(pos[start])} is "
                f"{reasons[start]}; choose another --start for 'gatsbi plan' or a smaller --clearance"
            )
        t0 = time.perf_counter()
        joined = reachable_in(self.safe_grid(), pos, pos[start], lim.keep_out)
        self.grid_s += time.perf_counter() - t0
        reach = np.zeros(n, dtype=np.bool_)
        for v in range(n):
            if v in reasons:
                continue
            if joined[v]:
                reach[v] = True
            else:
                reasons[v] = (
                    "sealed off: no collision-free connection to the take-off (enclosed by "
                    "obstacles" + (" or unknown space)" if self.cfg.unknown_is_obstacle else ")")
                )
        if n > 1 and not reach[np.arange(n) != start].any():  # fail now, not after lazy rounds
            sealed = sum(1 for r in reasons.values() if r.startswith("sealed off"))
            raise RouteError(
                f"no viewpoint can be reached from the take-off at {fmt_point(pos[start])}: "
                f"{sealed} of the {n - 1} are sealed off from it by obstacles"
                + (
                    " or unknown space (--unknown-free flies through it)"
                    if self.cfg.unknown_is_obstacle
                    else ""
                )
                + f", {n - 1 - sealed} unusable for other reasons; choose another "
                "--start for 'gatsbi plan' or a smaller --clearance"
            )
        return Reachability(reach, reasons)

    # ---- lazy loop -----------------------------------------------------------------------------
    def lazy_loop(self, reach: Reachability) -> LazyLoop:
        """A :class:`~gatsbi_cli.motion.lazy.LazyLoop` over this stage's fields and limits."""
        return LazyLoop(
            inst=self.inst,
            pos=self.verts.pos,
            start=self.verts.start,
            cfg=self.cfg,
            limits=self.limits,
            fld=self.fld,
            res=self.sm.res,
            safe_grid=self.safe_grid,
            reach=reach.reach,
            reasons=reach.reasons,
            rrt_range=self.rrt_range,
            leg_check=self.leg_check,
            say=self.say,
        )

    # ---- waypoints -----------------------------------------------------------------------------
    def photo(self, v: int) -> Waypoint:
        """The photo waypoint of vertex ``v`` (camera yaw, pitch and target from the plan)."""
        vt = self.verts
        return make_waypoint(
            vt.pos[v], "photo", vertex=v, yaw=vt.yaw[v], pitch=vt.pitch[v], target=vt.target[v]
        )

    def waypoints(self, tour: list[int], legs: dict[LegKey, Leg]) -> list[Waypoint]:
        """Take-off, then per leg of ``tour`` its inner path points and its end (photo or land)."""
        pos, start = self.verts.pos, self.verts.start
        wps = [make_waypoint(pos[start], "takeoff", start)]
        for u, v in cyc_legs(tour):
            leg = legs[leg_key(u, v)]
            if leg.points is None:
                raise RouteError(f"leg {u + 1}-{v + 1} of the final tour has no path")
            pts = leg.points if u < v else leg.points[::-1]
            for p in pts[1:-1]:
                wps.append(make_waypoint(p, "path"))
            wps.append(make_waypoint(pos[start], "land", start) if v == start else self.photo(v))
        return wps

    # ---- summary -------------------------------------------------------------------------------
    def params(self) -> dict[str, Any]:
        """The effective parameters written into the route file."""
        from gatsbi_cli.motion import planner

        cfg, lim, sm = self.cfg, self.limits, self.sm
        return {
            "dd": cfg.dd,
            "clearance": lim.clearance,
            "planner": "RRTConnect",
            "ompl": planner.ompl_version(),
            "planner_time": cfg.planner_time,
            "leg_planner": cfg.leg_planner,
            "rrt_range": self.rrt_range,
            "solve_mode": cfg.solve_mode,
            "solve_budget": cfg.solve_budget,
            "seed": cfg.seed,
            "unknown_is_obstacle": cfg.unknown_is_obstacle,
            "unknown_clearance": lim.rule.unknown_m,
            "max_iterations": cfg.max_iterations,
            "min_alt": lim.min_alt,
            "max_alt": lim.max_alt,
            "alt_reference_z": lim.alt_reference_z,
            "check_step": sm.res / 4.0,
            "instance": self.inst.name,
            "map_source": sm.source,
            "res": sm.res,
        }

    def check(self, route: Route) -> SafetyReport:
        """The independent safety check of ``route`` (not using the planner's grid)."""
        from gatsbi_cli.motion.safety import check_route

        t0 = time.perf_counter()
        lim, cfg = self.limits, self.cfg
        report = check_route(
            route,
            self.sm,
            lim.clearance,
            cfg.unknown_is_obstacle,
            lim.keep_out,
            cfg.unknown_clearance,
        )
        self.check_s += time.perf_counter() - t0
        return report

    def summary(
        self, tour: list[int], loop: LazyLoop, wps: list[Waypoint], report: SafetyReport
    ) -> RouteSummary:
        """The route's ``summary``: lengths, leg counts, drops, clearance, timings."""
        pos = self.verts.pos
        legs = loop.legs
        used = {leg_key(u, v) for u, v in cyc_legs(tour)}
        detours = sum(
            legs[k].how in ("rrt", "grid") for k in (leg_key(u, v) for u, v in cyc_legs(tour))
        )
        straight_len = float(sum(np.linalg.norm(pos[v] - pos[u]) for u, v in cyc_legs(tour)))
        input_len = float(sum(np.linalg.norm(pos[v] - pos[u]) for u, v in cyc_legs(self.tour0)))
        wpos = np.array([w["position"] for w in wps])
        flown = float(np.linalg.norm(np.diff(wpos, axis=0), axis=1).sum())
        st = loop.stats
        return {
            "tour_length_m": round(straight_len, 3),
            "input_tour_length_m": round(input_len, 3),
            "flown_length_m": round(flown, 3),
            "photos": sum(1 for w in wps if w["kind"] == "photo"),
            "waypoints": len(wps),
            "legs_planned": len(legs),
            "legs_straight": st.straight,
            "legs_replanned": st.rrt + st.grid,
            "legs_rrt": st.rrt,
            "legs_grid": st.grid,
            "grid_expanded": st.grid_expanded,
            "legs_over_dd": st.over_dd,
            "legs_forbidden": st.none,
            "legs_no_path_proved": st.proved,
            "legs_detour_in_route": int(detours),
            "rrt_iterations": st.iterations,
            "rrt_wall_capped": st.wall_capped,
            "resolves": loop.resolves,
            "resolves_after_drops": loop.resolves_after_drops,
            "iteration_cap_hit": loop.capped,
            "unreachable_vertices": int(self.verts.n - loop.reach.sum()),
            "cut_off_vertices": loop.pruned,
            "dropped": [d.to_json() for d in loop.dropped],
            "legs": [
                {
                    "from": int(i),
                    "to": int(j),
                    "how": leg.how,
                    "straight_m": round(leg.straight, 3),
                    "planned_m": None if leg.points is None else round(leg.length, 3),
                    "in_route": (i, j) in used,
                }
                for (i, j), leg in legs.items()
            ],
            "min_clearance_m": round(report.min_clearance_m, 4),
            "min_unknown_clearance_m": None
            if report.min_unknown_clearance_m is None
            else round(report.min_unknown_clearance_m, 4),
            "min_surface_clearance_bound_m": round(
                surface_bound(report.min_clearance_m, self.sm.res), 4
            ),
            "clearance_rule": self.limits.rule.describe(),
            "safety_samples": report.samples,
            "time_s": round(time.perf_counter() - self.t_start, 3),
            "time_grid_s": round(self.grid_s, 3),
            "safe_grid_built": self._grid is not None,
            "time_planning_s": round(loop.plan_s, 3),
            "time_solve_s": round(loop.solve_s, 3),
            "time_check_s": round(self.check_s, 3),
        }

    def finish(self, tour: list[int], loop: LazyLoop, wps: list[Waypoint]) -> Route:
        """The checked route: params, safety check, summary.

        Raises
        ------
        RouteError
            The route fails the independent safety check.
        """
        from gatsbi_cli.motion import planner

        home = self.meta.get("home")
        if home is None and self.sm.home is not None:
            home = self.sm.home.to_json()
        route = Route(
            frame=str(self.meta.get("frame", self.sm.frame)),
            home=home,
            params=self.params(),
            waypoints=wps,
        )
        report = self.check(route)
        planner.release()
        route.summary = self.summary(tour, loop, wps, report)
        if not report.ok:
            raise RouteError(f"the route fails the independent safety check: {report.message()}")
        return route

    def run(self) -> Route:
        """All steps in order: fields, reachability, lazy loop, waypoints, checked route."""
        self.build_fields()
        loop = self.lazy_loop(self.reachability())
        tour = loop.run(self.tour0, self.limits.clearance)
        return self.finish(tour, loop, self.waypoints(tour, loop.legs))


def route_tour(
    sm: SiteMap,
    plan: PlanLike,
    tour: list[int],
    cfg: RouteConfig | None = None,
    progress: Callable[[str], None] | None = None,
) -> Route:
    """Turn ``tour`` into a collision-free, independently checked route.

    Parameters
    ----------
    sm : SiteMap
        The map the plan was made on.
    plan : PlanLike
        ``instance`` (a :class:`~gatsbi_cli.gtsp.GtspInstance`) and its sidecar ``meta``.
    tour : list of int
        0-based vertices of ``plan.instance``, one per set.
    cfg : RouteConfig, optional
        Options (defaults: ``RouteConfig()``).
    progress : callable, optional
        ``(message: str) -> None`` for stage notes.

    Returns
    -------
    Route
        Waypoints from take-off to landing and the stage summary.

    Raises
    ------
    RouteError
        The take-off is not in free space, nothing is reachable, or the finished route fails
        the independent safety check.
    """
    return RouteStage(sm, plan, tour, cfg or RouteConfig(), progress).run()

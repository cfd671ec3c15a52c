"""Route only what a round will fly: the receding-horizon part of the online loop.

A round flies the first RPT seconds of its tour and then replans from wherever the drone is, so
the collision-free route is needed for that stretch only. :func:`route_horizon` walks the solved
tour from the drone with the route stage's own pieces (:class:`gatsbi_cli.motion.route.RouteStage`:
exact clearance field from occupied *and* unknown voxels, reachability through free space,
straight line first and RRT-Connect when it is blocked) until the estimated flight time (planned
legs at cruise speed plus the stop at every photo point) passes the horizon (RPT times a margin),
and runs the route stage's independent safety check on the result. A viewpoint that cannot be
reached is replaced by another viewpoint of its cluster or skipped (its voxels stay in V_BN and
are planned again next round). Legs are evaluated in tour order without the paper's re-solve on
long detours: the next round re-solves anyway, from the drone's new position. ``motion/`` is used as is (this module is the hook, living in ``sim/``).
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from gatsbi_cli.errors import RouteError

if TYPE_CHECKING:
    from gatsbi_cli.inspect.plan import Plan
    from gatsbi_cli.motion import RouteConfig
    from gatsbi_cli.motion.lazy import LazyLoop
    from gatsbi_cli.motion.route import RouteStage
    from gatsbi_cli.route_file import Route, Waypoint
    from gatsbi_cli.sitemap import SiteMap

#: the horizon is RPT times this (the route must outlast the round even when legs detour)
HORIZON_FACTOR = 1.5
#: seconds added to the horizon, and the least number of photo points routed
HORIZON_EXTRA_S = 10.0
MIN_PHOTOS = 3
#: legs RRT-Connect found no path for after which the horizon ends where it is (each costs the
#: planner's full time twice; the rest of the tour is planned again next round) once it holds
#: MIN_PHOTOS photo points; with fewer, up to MAX_FAILED_LEGS_SHORT (the box girder's first
#: round ended after 3 failed legs with one photo point, a 12 s round instead of 60 s)
MAX_FAILED_LEGS = 3
MAX_FAILED_LEGS_SHORT = 8
#: A* node expansions the horizon's grid searches may spend in a round (the iron truss's legs
#: between members took up to 2 M, about 14 s at load 4): past it the horizon ends once it holds
#: MIN_PHOTOS photo points, and each further leg gets at most the rest, but no less than
#: MIN_LEG_EXPAND (then RRT-Connect tries it, as for any leg the grid search cannot join)
ROUND_EXPAND = 400_000
MIN_LEG_EXPAND = 100_000


def photo_stop_s(yaw_rate_deg: float, hold_s: float) -> float:
    """Estimated seconds a photo point costs beyond the straight leg: a quarter turn and the hold."""
    return 90.0 / yaw_rate_deg + hold_s


def route_horizon(
    sm: SiteMap,
    plan: Plan,
    tour: list[int],
    rcfg: RouteConfig,
    horizon_s: float,
    speed: float,
    stop_s: float,
) -> tuple[Route, list[int]]:
    """Route the part of ``tour`` flown within ``horizon_s``; returns the checked route (take-off,
    path and photo points, no landing) and the plan vertices it visits, in order.

    Raises
    ------
    RouteError
        The take-off is not in free space, or no vertex of the prefix can be reached.
    """
    from gatsbi_cli.motion.route import RouteStage

    start = int(plan.meta.get("start_vertex", 0))
    tour = tour[tour.index(start) :] + tour[: tour.index(start)]
    stage = RouteStage(sm, plan, tour, rcfg)
    stage.build_fields()
    loop = stage.lazy_loop(stage.reachability())
    loop.grid_flood_first = True  # a few blocked legs per map: flood, do not label the graph
    visited = _walk(loop, tour, horizon_s, speed, stop_s)
    if not visited:
        raise RouteError("no viewpoint of the tour can be reached from the drone")
    route = _checked(stage, _waypoints(stage, loop, [start] + visited))
    ls = loop.stats
    rs = route.summary
    rs["legs_straight"], rs["legs_grid"], rs["legs_rrt"] = ls.straight, ls.grid, ls.rrt
    rs["legs_no_path"], rs["legs_no_path_proved"] = ls.none, ls.proved
    rs["grid_expanded"] = ls.grid_expanded
    rs["time_grid_s"] = round(stage.grid_s, 3)  # fields, safe grid, components
    rs["time_planning_s"] = round(loop.plan_s, 3)
    rs["time_check_s"] = round(stage.check_s, 3)
    return route, visited


def _walk(
    loop: LazyLoop, tour: list[int], horizon_s: float, speed: float, stop_s: float
) -> list[int]:
    """Evaluate the legs of ``tour`` in order from its first vertex until the horizon is flown;
    an unreachable vertex is replaced within its cluster (nearest reachable member with a path)
    or skipped. Returns the visited vertices after the start."""
    from gatsbi_cli.motion.lazy import leg_key

    inst = loop.inst
    cur = tour[0]
    out: list[int] = []
    t = 0.0
    failed = 0
    for v in tour[1:]:
        if t >= horizon_s and len(out) >= MIN_PHOTOS:
            break
        if out and failed >= (MAX_FAILED_LEGS if len(out) >= MIN_PHOTOS else MAX_FAILED_LEGS_SHORT):
            break
        spent = loop.stats.grid_expanded
        if spent >= ROUND_EXPAND and len(out) >= MIN_PHOTOS:
            break
        members = inst.sets[int(inst.set_of[v])]
        alive = members[loop.reach[members]]
        if len(alive) == 0:
            continue
        cands = sorted(
            alive.tolist(), key=lambda w: (w != v, float(np.linalg.norm(loop.pos[w] - loop.pos[v])))
        )
        for w in cands[:3]:
            key = leg_key(cur, w)
            if key not in loop.legs:
                rest = ROUND_EXPAND - loop.stats.grid_expanded
                loop.grid_paths().max_expand = max(MIN_LEG_EXPAND, rest)
                loop.legs[key] = loop.evaluate([key])[0]
                failed += loop.legs[key].points is None
            leg = loop.legs[key]
            if leg.points is not None:
                t += leg.length / speed + stop_s
                out.append(int(w))
                cur = int(w)
                break
    return out


def _waypoints(stage: RouteStage, loop: LazyLoop, path: list[int]) -> list[Waypoint]:
    """Take-off, then per leg its inner path points and its photo point."""
    from gatsbi_cli.motion.lazy import leg_key
    from gatsbi_cli.route_file import make_waypoint

    pos = stage.verts.pos
    wps = [make_waypoint(pos[path[0]], "takeoff", path[0])]
    for u, v in zip(path[:-1], path[1:], strict=True):
        leg = loop.legs[leg_key(u, v)]
        assert leg.points is not None
        pts = leg.points if u < v else leg.points[::-1]
        for p in pts[1:-1]:
            wps.append(make_waypoint(p, "path"))
        wps.append(stage.photo(v))
    return wps


def _checked(stage: RouteStage, wps: list[Waypoint]) -> Route:
    """The route of ``wps`` after the route stage's independent safety check."""
    from gatsbi_cli.motion import planner
    from gatsbi_cli.route_file import Route

    home = stage.meta.get("home")
    if home is None and stage.sm.home is not None:
        home = stage.sm.home.to_json()
    route = Route(
        frame=str(stage.meta.get("frame", stage.sm.frame)),
        home=home if isinstance(home, dict) else None,
        params=stage.params(),
        waypoints=wps,
    )
    report = stage.check(route)
    planner.release()
    if not report.ok:
        raise RouteError(
            f"the horizon route fails the independent safety check: {report.message()}"
        )
    flown = float(np.linalg.norm(np.diff([w["position"] for w in wps], axis=0), axis=1).sum())
    route.summary = {
        "flown_length_m": round(flown, 3),
        "photos": sum(1 for w in wps if w["kind"] == "photo"),
        "waypoints": len(wps),
        "min_clearance_m": round(report.min_clearance_m, 4),
        "safety_samples": report.samples,
    }
    return route

"""Route only what a round will fly: the receding-horizon part of the online loop.

A round flies the first RPT seconds of its tour and then replans from wherever the drone is, so
the collision-free route is needed for that stretch only. :func:`horizon_prefix` cuts the solved
tour where its estimated flight time (straight legs at cruise speed plus the stop at every photo
point) passes the horizon (RPT times a margin); :func:`route_horizon` routes that prefix with the
route stage's own pieces (:class:`gatsbi_cli.motion.route.RouteStage`: exact clearance field from
occupied *and* unknown voxels, reachability through free space, straight line first and
RRT-Connect when it is blocked) and runs the route stage's independent safety check on the
result. A viewpoint of the prefix that cannot be reached is replaced by another viewpoint of its
cluster or skipped (its voxels stay in V_BN and are planned again next round). Legs are evaluated
in tour order without the paper's re-solve on long detours: the next round re-solves anyway, from
the drone's new position. ``motion/`` is used as is (this module is the hook, living in ``sim/``).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import NDArray

from gatsbi_cli.errors import RouteError

if TYPE_CHECKING:
    from gatsbi_cli.gtsp import GtspInstance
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
#: planner's full time twice; the rest of the tour is planned again next round)
MAX_FAILED_LEGS = 2


@dataclass
class SubPlan:
    """A plan restricted to some vertices (the route stage's :class:`PlanLike`)."""

    instance: GtspInstance
    meta: dict[str, object]


def photo_stop_s(yaw_rate_deg: float, hold_s: float) -> float:
    """Estimated seconds a photo point costs beyond the straight leg: a quarter turn and the hold."""
    return 90.0 / yaw_rate_deg + hold_s


def horizon_prefix(
    pos: NDArray[np.float64],
    tour: list[int],
    start: int,
    speed: float,
    stop_s: float,
    horizon_s: float,
) -> list[int]:
    """The vertices of ``tour`` (rotated to ``start``, without it) flown within ``horizon_s``.

    Legs at ``speed`` (m/s, plus the time to accelerate) and ``stop_s`` per photo point; at least
    :data:`MIN_PHOTOS` vertices when the tour has them.
    """
    i = tour.index(start)
    order = tour[i + 1 :] + tour[:i]
    out: list[int] = []
    t = 0.0
    cur = pos[start]
    for v in order:
        if t >= horizon_s and len(out) >= MIN_PHOTOS:
            break
        d = float(np.linalg.norm(pos[v] - cur))
        t += d / speed + stop_s
        out.append(v)
        cur = pos[v]
    return out


def sub_plan(plan: Plan, keep: NDArray[np.int64]) -> tuple[SubPlan, NDArray[np.int64]]:
    """``plan`` restricted to vertices ``keep`` (sorted, holding the start); old -> new ids."""
    from gatsbi_cli.motion.lazy import subinstance

    inst, old2new = subinstance(plan.instance, keep)
    meta = dict(plan.meta)
    cols = dict(plan.meta["vertices"])
    for name, col in plan.meta["vertices"].items():
        if isinstance(col, list) and len(col) == plan.instance.n:
            cols[name] = [col[int(v)] for v in keep]
    meta["vertices"] = cols
    meta["start_vertex"] = int(old2new[int(plan.meta.get("start_vertex", 0))])
    return SubPlan(inst, meta), old2new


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
    pos = plan.positions
    prefix = horizon_prefix(pos, tour, start, speed, stop_s, horizon_s)
    inst = plan.instance
    clusters = {int(inst.set_of[v]) for v in prefix} | {int(inst.set_of[start])}
    keep = np.unique(np.concatenate([inst.sets[k] for k in sorted(clusters)]))
    sub, old2new = sub_plan(plan, keep)
    sub_tour = [int(old2new[start])] + [int(old2new[v]) for v in prefix]
    stage = RouteStage(sm, sub, sub_tour, rcfg)
    stage.build_fields()
    loop = stage.lazy_loop(stage.reachability())
    visited = _walk(loop, sub_tour, pos[start], horizon_s, speed, stop_s)
    if not visited:
        raise RouteError("no viewpoint of this round's horizon can be reached from the drone")
    wps = _waypoints(stage, loop, [sub_tour[0]] + visited)
    route = _checked(stage, wps)
    return route, [int(keep[v]) for v in visited]


def _walk(
    loop: LazyLoop,
    tour: list[int],
    p0: NDArray[np.float64],
    horizon_s: float,
    speed: float,
    stop_s: float,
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
        if (t >= horizon_s and len(out) >= MIN_PHOTOS) or failed >= MAX_FAILED_LEGS:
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

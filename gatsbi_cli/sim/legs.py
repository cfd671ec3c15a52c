"""What the online loop flies and how a planner proposes it: :class:`Leg`, :class:`Proposal`,
and the route from a point to the nearest reachable goal (shared by the GATSBI loop in
:mod:`gatsbi_cli.sim.online` and the frontier baseline in :mod:`gatsbi_cli.sim.frontier`)."""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import NDArray

if TYPE_CHECKING:
    from gatsbi_cli.documents import PlanMeta
    from gatsbi_cli.gtsp import GtspInstance, SolveResult
    from gatsbi_cli.inspect.plan import Plan
    from gatsbi_cli.motion import RouteConfig
    from gatsbi_cli.route_file import Route
    from gatsbi_cli.sim.online_types import OnlineConfig
    from gatsbi_cli.sitemap import SiteMap


@dataclass
class Leg:
    """A route to fly: waypoints ``(W, 3)`` from the current position, kinds (``path`` | ``photo``),
    yaw (rad, NaN = face the travel direction), pitch (deg), target voxel centres (or None).
    ``explore``: a frontier explorer's leg (camera level along the direction of travel, a photo
    every ``photo_interval`` seconds; at its end it turns to the end's yaw, when finite, and
    shoots once)."""

    points: NDArray[np.float64]
    kinds: list[str]
    yaw: NDArray[np.float64]
    pitch: NDArray[np.float64]
    targets: list[NDArray[np.float64] | None]
    explore: bool = False


@dataclass
class Proposal:
    """A planner's answer for one round: a leg to fly, or ``None`` and why it stops."""

    leg: Leg | None
    stop: str = ""
    plan_s: float = 0.0
    solve_s: float = 0.0
    route_s: float = 0.0
    inspectable_left: int = 0
    note: str = ""
    retry: bool = False  # the route stage failed: backing off along the flown path may help
    #: what the round planned, for ``rounds/NNN/`` (the plan and tour of GATSBI; the route)
    plan: Plan | None = None
    tour: SolveResult | None = None
    route: Route | None = None


def route_to_leg(route: Route, upto_vertex: int | None = None) -> Leg:
    """The waypoints of a route after its take-off, up to (not including) its final ``land`` leg,
    or up to the first photo of vertex ``upto_vertex``."""
    wps = route.waypoints
    last = len(wps)
    for i in range(len(wps) - 1, 0, -1):
        if wps[i]["kind"] == "photo":
            last = i + 1
            break
    else:
        last = 1
    if upto_vertex is not None:
        for i, w in enumerate(wps):
            if w["kind"] == "photo" and w.get("vertex") == upto_vertex:
                last = i + 1
                break
    body = wps[1:last]
    pts = np.array([w["position"] for w in body], dtype=np.float64).reshape(-1, 3)
    return Leg(
        points=pts,
        kinds=[str(w["kind"]) for w in body],
        yaw=np.array([_num(w.get("yaw")) for w in body], dtype=np.float64),
        pitch=np.array([_num(w.get("pitch")) for w in body], dtype=np.float64),
        targets=[None] * len(body),
    )


def _num(v: float | None) -> float:
    return math.nan if v is None else float(v)


def point_route(
    sm: SiteMap, start: NDArray[np.float64], goals: NDArray[np.float64], cfg: OnlineConfig
) -> Route:
    """Route from ``start`` to the nearest reachable of ``goals (G, 3)`` (one GTSP set holding all
    of them; the route stage drops the unreachable ones and re-solves with the real leg lengths)."""
    from gatsbi_cli.gtsp import GtspInstance
    from gatsbi_cli.inspect.plan import cost_matrix
    from gatsbi_cli.motion import route_tour

    pos = np.vstack([np.asarray(start, dtype=np.float64)[None, :], goals])
    n = len(pos)
    inst = GtspInstance(
        "goal",
        n,
        [np.array([0], dtype=np.int64), np.arange(1, n, dtype=np.int64)],
        "EXPLICIT",
        matrix=cost_matrix(pos),
        comment="start + candidate goals",
    )
    plan = _PointPlan(
        inst,
        {
            "name": "goal",
            "frame": sm.frame,
            "res": sm.res,
            "home": sm.home.to_json() if sm.home else None,
            "start_vertex": 0,
            "view": {"clearance": cfg.clearance_m, "alt_reference_z": 0.0, "keep_out": []},
            "vertices": {
                "position": pos.tolist(),
                "cluster": [0] + [1] * (n - 1),
                "yaw": [None] * n,
                "pitch": [None] * n,
                "target": [None] * n,
            },
        },
    )
    d = np.linalg.norm(goals - start, axis=1)
    tour = [0, 1 + int(np.argmin(d))]
    return route_tour(sm, plan, tour, _route_config(cfg))


def _route_config(cfg: OnlineConfig) -> RouteConfig:
    from gatsbi_cli.motion import RouteConfig

    return RouteConfig(
        seed=cfg.seed + 1,
        clearance=cfg.clearance_m,
        planner_time=cfg.planner_time,
        max_iterations=cfg.route_iterations,
    )


@dataclass
class _PointPlan:
    instance: GtspInstance
    meta: PlanMeta

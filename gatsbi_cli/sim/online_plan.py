"""GATSBI's proposal for one round of the online loop: plan over V_BN - V_BI, solve warm from the
previous tour, route."""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import NDArray

from gatsbi_cli.errors import PlanError, RouteError
from gatsbi_cli.sim.legs import Proposal, _route_config, route_to_leg
from gatsbi_cli.sim.online_drone import Drone
from gatsbi_cli.sim.online_map import bridge_voxel_keys
from gatsbi_cli.sim.online_types import OnlineConfig
from gatsbi_cli.sitemap import SiteMap

if TYPE_CHECKING:
    from gatsbi_cli.inspect.plan import Plan
    from gatsbi_cli.route_file import Route


#: how the planners say that nothing inspectable is left (not a failure to back off from)
DONE_MESSAGES = ("none of the", "no photo sees any of the")


def _quiet(_msg: str) -> None:
    return None


@dataclass
class PlannerMemory:
    """What a planner carries from one round to the next: the progress callback and the target
    voxel centres of the previous tour, in flight order (for the warm start)."""

    say: Callable[[str], None] = _quiet
    prev_targets: list[NDArray[np.float64]] = field(default_factory=list)
    #: the frontier explorer: the view point it flew to last, and the view points it reached
    #: whose frontier stayed (seen from there, it did not resolve: not a goal again)
    frontier_goal: NDArray[np.float64] | None = None
    frontier_passed: list[NDArray[np.float64]] = field(default_factory=list)


@dataclass
class LoopState:
    """What a planner may read: the map, the drone, the config, V_BI, the previous tour."""

    sm: SiteMap
    drone: Drone
    cfg: OnlineConfig
    start: NDArray[np.float64]
    home_ground: NDArray[np.float64]
    site_lo: NDArray[np.float64]
    site_hi: NDArray[np.float64]
    round: int
    memory: PlannerMemory = field(default_factory=PlannerMemory)
    #: the map the routes keep their clearance in (every voxel a return fell in occupied:
    #: :meth:`gatsbi_cli.sim.online_map.Mapper.obstacle_map`); None: ``sm``
    route_sm: SiteMap | None = None

    @property
    def obstacles(self) -> SiteMap:
        return self.sm if self.route_sm is None else self.route_sm


def gatsbi_propose(st: LoopState) -> Proposal:
    """Plan over V_BN - V_BI from the drone's position, solve warm, route."""
    from gatsbi_cli.gtsp import solve
    from gatsbi_cli.inspect import ViewConfig, plan_viewpoints

    cfg = st.cfg
    t0 = time.perf_counter()
    view = ViewConfig(
        view_min=cfg.view_min,
        view_max=cfg.view_max,
        cone_deg=cfg.cone_deg,
        max_incidence=cfg.max_incidence,
        clearance=cfg.clearance_m,
        gimbal_pitch=cfg.gimbal_pitch,
        max_candidates=cfg.max_candidates,
        start=(float(st.drone.pos[0]), float(st.drone.pos[1]), float(st.drone.pos[2])),
    )
    if len(bridge_voxel_keys(st.sm)) == 0:
        return Proposal(None, "nothing inspectable left", plan_s=time.perf_counter() - t0)
    try:
        plan = plan_viewpoints(st.sm, view, name=f"round{st.round}")
    except PlanError as exc:
        msg = str(exc)
        # the paper model's "none of the N clusters", the covering model's "no photo sees any":
        # nothing is left that a photo from the free space reachable from here could inspect
        done = msg.startswith(DONE_MESSAGES)
        stop = "nothing inspectable left" if done else f"plan: {msg}"
        return Proposal(None, stop, plan_s=time.perf_counter() - t0, retry=not done)
    t1 = time.perf_counter()
    s0 = plan.positions[int(plan.meta.get("start_vertex", 0))]
    if float(np.linalg.norm(s0 - st.drone.pos)) > 0.5 * st.sm.res:
        # the plan moved the start up its column (the drone is too close to something the map
        # now holds): that climb would be an unchecked leg, so back off along the flown path
        msg = f"plan: the drone's spot lacks clearance (start moved to {_fmt(s0)})"
        return Proposal(None, msg, plan_s=t1 - t0, retry=True)
    c = plan.counts
    st.memory.say(
        f"round {st.round}: plan {c['inspectable']} clusters, {c['vertices']} vertices, "
        f"{c['uninspectable']} uninspectable ({t1 - t0:.1f} s)"
    )
    init = warm_tour(plan, st.memory.prev_targets)
    res = solve(
        plan.instance,
        mode=cfg.solve_mode,
        seed=cfg.seed + 1,
        init_tour=init,
        budget_scale=1.0 if init is None else cfg.warm_solve_budget,
    )
    t2 = time.perf_counter()
    # the paper model counts inspectable voxels, the covering model inspectable faces
    left = int(plan.counts.get("inspectable_voxels", plan.counts.get("inspectable", 0)))
    out = Proposal(
        None, plan_s=t1 - t0, solve_s=t2 - t1, inspectable_left=left, plan=plan, tour=res
    )
    st.memory.prev_targets = _targets(plan, res.tour)
    try:
        route, visited = _route(st, plan, res.tour)
    except RouteError as exc:
        out.stop, out.retry = f"route: {exc}", True
        out.route_s = time.perf_counter() - t2
        return out
    out.route_s = time.perf_counter() - t2
    out.route = route
    rs = route.summary
    if "legs_no_path" in rs:
        st.memory.say(
            f"round {st.round}: route {out.route_s:.1f} s (fields {rs.get('time_grid_s', 0):.1f}, "
            f"legs {rs.get('time_planning_s', 0):.1f}, check {rs.get('time_check_s', 0):.1f}): "
            f"{rs.get('legs_straight', 0)} straight, {rs.get('legs_grid', 0)} grid search, "
            f"{rs.get('legs_rrt', 0)} RRT-Connect, {rs['legs_no_path']} without a path "
            f"({rs.get('legs_no_path_proved', 0)} proved), {rs.get('grid_expanded', 0)} nodes "
            "expanded"
        )
    leg = route_to_leg(route)
    if visited is None:  # the whole tour's waypoints name their plan vertices
        vs = [w.get("vertex") for w in route.waypoints[1 : 1 + len(leg.kinds)]]
        leg.targets = [None if v is None else _vox(plan, v) for v in vs]
    else:  # a horizon route's waypoints name sub-plan vertices: use the visited plan vertices
        it = iter(visited)
        leg.targets = [None if k != "photo" else _vox(plan, next(it)) for k in leg.kinds]
    if not any(k == "photo" for k in leg.kinds):
        out.stop = "no inspectable viewpoint reachable"
        return out
    out.leg = leg
    out.note = f"{plan.counts['inspectable']} clusters, tour {res.cost / 100:.0f} m"
    return out


def _route(st: LoopState, plan: Plan, tour: list[int]) -> tuple[Route, list[int] | None]:
    """The round's route: the horizon (what RPT flies, plus a margin) or, with ``full_route``,
    the whole tour through :func:`gatsbi_cli.motion.route_tour`. Also the plan vertices of the
    horizon route's photo points (None for the whole tour: its waypoints name them)."""
    from gatsbi_cli.motion import route_tour
    from gatsbi_cli.sim.online_horizon import (
        HORIZON_EXTRA_S,
        HORIZON_FACTOR,
        photo_stop_s,
        route_horizon,
    )

    cfg = st.cfg
    if cfg.full_route:
        return route_tour(
            st.obstacles, plan, tour, _route_config(cfg), progress=st.memory.say
        ), None
    horizon = HORIZON_FACTOR * cfg.rpt + HORIZON_EXTRA_S
    stop = photo_stop_s(cfg.yaw_rate_deg, cfg.hold_s)
    route, visited = route_horizon(
        st.obstacles, plan, tour, _route_config(cfg), horizon, cfg.speed, stop
    )
    return route, visited


def _vox(plan: Plan, v: int) -> NDArray[np.float64] | None:
    vox = plan.meta["vertices"]["voxel"][v]
    return None if vox is None else np.asarray(vox, dtype=np.float64)


def _targets(plan: Plan, tour: list[int]) -> list[NDArray[np.float64]]:
    """The target voxel centres of ``tour``'s vertices, in tour order (for the next warm start)."""
    out = [_vox(plan, v) for v in tour]
    return [t for t in out if t is not None]


def warm_tour(plan: Plan, prev_targets: list[NDArray[np.float64]] | None) -> list[int] | None:
    """A tour of the new instance in the order the previous tour visited the same voxels (sets whose
    voxel it did not visit go after, nearest first); None without a previous tour."""
    from scipy.spatial import cKDTree

    if not prev_targets:
        return None
    inst = plan.instance
    vox = plan.meta["vertices"]["voxel"]
    pos = plan.positions
    prev = np.asarray(prev_targets, dtype=np.float64).reshape(-1, 3)
    first = [int(s[0]) for s in inst.sets[1:]]
    cent = np.array(
        [vox[v] if vox[v] is not None else pos[v] for v in first], dtype=np.float64
    ).reshape(-1, 3)
    d, j = cKDTree(prev).query(cent)
    rank = np.where(d < 1e-6, j, j + len(prev))
    order = np.lexsort((np.arange(len(first)), d, rank))
    return [int(inst.sets[0][0])] + [first[k] for k in order]


def _fmt(p: NDArray[np.float64]) -> str:
    return "(" + ", ".join(f"{float(v):.1f}" for v in p) + ")"

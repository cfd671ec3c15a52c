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


def _quiet(_msg: str) -> None:
    return None


@dataclass
class PlannerMemory:
    """What a planner carries from one round to the next: the progress callback and the target
    voxel centres of the previous tour, in flight order (for the warm start)."""

    say: Callable[[str], None] = _quiet
    prev_targets: list[NDArray[np.float64]] = field(default_factory=list)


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


def gatsbi_propose(st: LoopState) -> Proposal:
    """Plan over V_BN - V_BI from the drone's position, solve warm, route."""
    from gatsbi_cli.gtsp import solve
    from gatsbi_cli.inspect import ViewConfig, plan_viewpoints
    from gatsbi_cli.motion import route_tour

    cfg = st.cfg
    t0 = time.perf_counter()
    view = ViewConfig(
        view_min=cfg.view_min,
        view_max=cfg.view_max,
        cone_deg=cfg.cone_deg,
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
        done = msg.startswith("none of the")
        stop = "nothing inspectable left" if done else f"plan: {msg}"
        return Proposal(None, stop, plan_s=time.perf_counter() - t0, retry=not done)
    t1 = time.perf_counter()
    c = plan.counts
    st.memory.say(
        f"round {st.round}: plan {c['inspectable']} clusters, {c['vertices']} vertices, "
        f"{c['uninspectable']} uninspectable ({t1 - t0:.1f} s)"
    )
    init = warm_tour(plan, st.memory.prev_targets)
    res = solve(plan.instance, mode=cfg.solve_mode, seed=cfg.seed + 1, init_tour=init)
    t2 = time.perf_counter()
    left = int(plan.counts.get("inspectable_voxels", 0))
    try:
        route = route_tour(st.sm, plan, res.tour, _route_config(cfg), progress=st.memory.say)
    except RouteError as exc:
        return Proposal(
            None,
            f"route: {exc}",
            plan_s=t1 - t0,
            solve_s=t2 - t1,
            route_s=time.perf_counter() - t2,
            inspectable_left=left,
            retry=True,
        )
    t3 = time.perf_counter()
    leg = route_to_leg(route)
    vox = plan.meta["vertices"]["voxel"]
    leg.targets = [
        None
        if w.get("vertex") is None or vox[w["vertex"]] is None
        else np.asarray(vox[w["vertex"]])
        for w in route.waypoints[1 : 1 + len(leg.kinds)]
    ]
    st.memory.prev_targets = [t for t in leg.targets if t is not None]
    if not any(k == "photo" for k in leg.kinds):
        return Proposal(
            None,
            "no inspectable viewpoint reachable",
            plan_s=t1 - t0,
            solve_s=t2 - t1,
            route_s=t3 - t2,
            inspectable_left=left,
        )
    return Proposal(
        leg,
        plan_s=t1 - t0,
        solve_s=t2 - t1,
        route_s=t3 - t2,
        inspectable_left=left,
        note=f"{plan.counts['inspectable']} clusters, tour {res.cost / 100:.0f} m",
    )


def warm_tour(plan: Plan, prev_targets: list[NDArray[np.float64]] | None) -> list[int] | None:
    """A tour of the new instance in the order the previous tour visited the same voxels (sets whose
    voxel it did not visit go after, nearest first); None without a previous tour."""
    if not prev_targets:
        return None
    inst = plan.instance
    vox = plan.meta["vertices"]["voxel"]
    pos = plan.positions
    prev = np.asarray(prev_targets, dtype=np.float64).reshape(-1, 3)
    rank = []
    for k, s in enumerate(inst.sets):
        if k == 0:
            continue
        v = int(s[0])
        c = np.asarray(vox[v] if vox[v] is not None else pos[v], dtype=np.float64)
        d = np.linalg.norm(prev - c, axis=1)
        j = int(np.argmin(d))
        rank.append((j + (0 if d[j] < 1e-6 else len(prev)), float(d[j]), k))
    rank.sort()
    tour = [int(inst.sets[0][0])]
    for _, _, k in rank:
        s = inst.sets[k]
        tour.append(int(s[0]))
    return tour

"""The classical 3D frontier explorer the GATSBI paper compares against (``--planner frontier``).

A frontier voxel is a known-free voxel with an unknown 6-neighbour inside the site box (the
bridge's bounding box grown by ``site_margin``). Frontier voxels are grouped into 26-connected
clusters (clusters under ``MIN_CLUSTER`` voxels are noise); each cluster's view point is the
safe free voxel nearest its centroid (the distance field keeps the clearance from occupied *and*
unknown voxels, as the route stage requires). The drone flies (RRT-Connect, through
:func:`gatsbi_cli.sim.legs.point_route`) to the nearest reachable cluster's view point, the
camera facing the direction of travel and level, a photo every ``photo_interval`` seconds; same
RPT, speed, budget and clearance rules as GATSBI. A view point the drone reached whose frontier
is still there (the sensor cannot resolve it from there: a pocket behind a flange, a gap too
narrow to look into) is not a goal again, as classical explorers blacklist goals that made no
progress; without that the drone hovers between a few such points. It stops when no frontier
is reachable.
"""

from __future__ import annotations

import math
import time
from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import NDArray

from gatsbi_cli.errors import RouteError

if TYPE_CHECKING:
    from gatsbi_cli.sim.legs import Proposal
    from gatsbi_cli.sim.online_plan import LoopState
    from gatsbi_cli.sitemap import DenseVoxels

MIN_CLUSTER = 3
#: clusters are cut into pieces of at most this extent per axis (metres), one goal each
CELL_M = 4.0
MAX_GOALS = 24
#: batches of MAX_GOALS nearest goals tried in one round before the explorer gives up
MAX_BATCHES = 4
#: view points farther than this from their cluster's centroid are not used (metres)
MAX_VIEW_OFFSET = 6.0
#: the drone within this of its goal reached it (metres)
REACHED = 1.0
#: a view point within this of one reached before is the same goal (metres)
SAME_GOAL = 1.5


def frontier_clusters(
    dense: DenseVoxels,
) -> tuple[NDArray[np.bool_], list[NDArray[np.int64]]]:
    """Frontier mask of a dense box and its clusters (local indices ``(k, 3)`` each, largest first)."""
    from scipy import ndimage

    from gatsbi_cli.sitemap import STATE_FREE, STATE_UNKNOWN

    free = dense.state == STATE_FREE
    unk = dense.state == STATE_UNKNOWN
    nb = np.zeros_like(free)
    for ax in range(3):
        for sh in (1, -1):
            rolled = np.roll(unk, sh, axis=ax)
            edge = [slice(None)] * 3
            edge[ax] = slice(0, 1) if sh == 1 else slice(-1, None)
            rolled[tuple(edge)] = False  # nothing wraps around the box
            nb |= rolled
    front = free & nb
    lab, n = ndimage.label(front, structure=np.ones((3, 3, 3), dtype=bool))
    if n == 0:
        return front, []
    idx = np.argwhere(lab > 0)
    ids = lab[idx[:, 0], idx[:, 1], idx[:, 2]]
    order = np.argsort(ids, kind="stable")
    idx, ids = idx[order], ids[order]
    cuts = np.flatnonzero(np.diff(ids)) + 1
    groups = [g for g in np.split(idx, cuts) if len(g) >= MIN_CLUSTER]
    cell = max(1, int(round(CELL_M / dense.res)))
    pieces: list[NDArray[np.int64]] = []
    for g in groups:  # a sheet of frontier across the sky is many goals, not one centroid
        c = g // cell
        if np.all(c.max(axis=0) == c.min(axis=0)):
            pieces.append(g)
            continue
        _, inv = np.unique(c, axis=0, return_inverse=True)
        inv = inv.reshape(-1)
        order = np.argsort(inv, kind="stable")
        cut = np.flatnonzero(np.diff(inv[order])) + 1
        pieces += [p for p in np.split(g[order], cut) if len(p) >= MIN_CLUSTER]
    pieces.sort(key=lambda g: -len(g))
    return front, pieces


def view_points(
    dense: DenseVoxels,
    groups: list[NDArray[np.int64]],
    clearance: float,
    obstacles: DenseVoxels | None = None,
    cent: NDArray[np.float64] | None = None,
) -> NDArray[np.float64]:
    """One safe view point ``(G, 3)`` per cluster (NaN rows where none lies near enough).

    ``obstacles``: the same box of the map the routes keep their clearance in (every voxel a
    return fell in occupied); the view points are safe there, so the route stage can use them.
    ``cent``: the clusters' :func:`centroids`, when the caller has them already.
    """
    from scipy import ndimage
    from scipy.spatial import cKDTree

    from gatsbi_cli.sitemap import STATE_FREE

    res = dense.res
    free = (obstacles if obstacles is not None else dense).state == STATE_FREE
    padded = np.pad(free, 1, constant_values=False)
    dist = ndimage.distance_transform_edt(padded)[1:-1, 1:-1, 1:-1] * res
    # a lower bound on the distance from this voxel's centre to the nearest non-free voxel *cube*
    # (the centre-to-centre distance less half the cube's diagonal), as the route stage measures
    safe = np.argwhere(free & (dist - 0.5 * math.sqrt(3.0) * res >= clearance + 1e-6))
    out = np.full((len(groups), 3), np.nan)
    if len(safe) == 0 or not groups:
        return out
    tree = cKDTree(dense.centers(safe))
    d, j = tree.query(centroids(dense, groups) if cent is None else cent)
    ok = d <= MAX_VIEW_OFFSET
    out[ok] = dense.centers(safe[j[ok]])
    return out


def centroids(dense: DenseVoxels, groups: list[NDArray[np.int64]]) -> NDArray[np.float64]:
    """The centre ``(G, 3)`` of each cluster's voxels (map frame)."""
    return np.array([dense.centers(g).mean(axis=0) for g in groups]).reshape(-1, 3)


def propose(st: LoopState) -> Proposal:
    """One round of the frontier explorer: a leg to the nearest reachable frontier's view point."""
    from gatsbi_cli.sim.legs import Proposal, point_route, route_to_leg
    from gatsbi_cli.sitemap import keys_of

    cfg = st.cfg
    sm = st.sm
    t0 = time.perf_counter()
    lo = keys_of(st.site_lo[None, :], sm.res)[0]
    hi = keys_of(st.site_hi[None, :], sm.res)[0]
    dense = sm.dense(lo_key=lo, hi_key=hi)
    front, groups = frontier_clusters(dense)
    obst = None if st.obstacles is sm else st.obstacles.dense(lo_key=lo, hi_key=hi)
    looks = centroids(dense, groups)  # each goal's frontier: the drone faces it there
    goals = view_points(dense, groups, cfg.clearance_m, obst, looks)
    keep = np.isfinite(goals[:, 0])
    goals, looks = goals[keep], looks[keep]
    here = st.drone.pos
    mem = st.memory
    if mem.frontier_goal is not None and np.linalg.norm(here - mem.frontier_goal) <= REACHED:
        mem.frontier_passed.append(mem.frontier_goal)
    mem.frontier_goal = None
    keep = np.linalg.norm(goals - here, axis=1) > 2.0 * sm.res
    goals, looks = goals[keep], looks[keep]
    n_view = len(goals)
    if mem.frontier_passed and len(goals):
        from scipy.spatial import cKDTree

        d, _ = cKDTree(np.array(mem.frontier_passed)).query(goals)
        goals, looks = goals[d > SAME_GOAL], looks[d > SAME_GOAL]
    t1 = time.perf_counter()
    note = (
        f"{int(front.sum())} frontier voxels in {len(groups)} clusters, {n_view} view points"
        f" ({n_view - len(goals)} reached before without resolving their frontier)"
    )
    if len(goals) == 0:
        return Proposal(None, "no reachable frontier", plan_s=t1 - t0, note=note)
    order = np.argsort(np.linalg.norm(goals - here, axis=1), kind="stable")
    goals, looks = goals[order], looks[order]
    route, last, first = None, None, 0
    for batch in range(MAX_BATCHES):
        first = batch * MAX_GOALS
        near = goals[batch * MAX_GOALS : (batch + 1) * MAX_GOALS]
        if len(near) == 0:
            break
        try:
            route = point_route(st.obstacles, here, near, cfg)
            break
        except RouteError as exc:
            if str(exc).startswith("the take-off"):  # the drone's own spot is not safe
                return Proposal(
                    None,
                    f"no reachable frontier ({exc})",
                    plan_s=t1 - t0,
                    route_s=time.perf_counter() - t1,
                    retry=True,
                )
            # none of these can be reached from here: not goals again; try the next nearest
            mem.frontier_passed.extend(np.array(g, dtype=np.float64) for g in near)
            last = exc
    if route is None:
        return Proposal(
            None,
            "no reachable frontier" + (f" ({last})" if last is not None else ""),
            plan_s=t1 - t0,
            route_s=time.perf_counter() - t1,
            note=note,
            retry=last is not None,  # the drone may be shut in by new voxels: back off once
        )
    t2 = time.perf_counter()
    goal_v = next((w["vertex"] for w in route.waypoints if w["kind"] == "photo"), None)
    if goal_v is None:
        return Proposal(None, "no reachable frontier", plan_s=t1 - t0, route_s=t2 - t1, note=note)
    leg = route_to_leg(route, upto_vertex=goal_v)
    leg.kinds = ["path"] * (len(leg.kinds) - 1) + ["photo"]
    leg.yaw[:] = math.nan  # along the way the camera faces the direction of travel
    end = np.array(leg.points[-1], dtype=np.float64)
    # at the view point the drone turns to its frontier (the LiDAR's fan sweeps it as it turns)
    look = looks[first + int(goal_v) - 1] - end  # vertex v of point_route is near[v - 1]
    if math.hypot(look[0], look[1]) > 1e-6:
        leg.yaw[-1] = math.atan2(look[1], look[0])
    leg.explore = True
    mem.frontier_goal = end
    return Proposal(leg, plan_s=t1 - t0, route_s=t2 - t1, note=note, route=route)

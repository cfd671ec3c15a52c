"""The frontier explorer's pieces on hand-made maps: frontier voxels, their clusters, view points,
and termination when no frontier is reachable (a sealed pocket)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from gatsbi_cli.geo import GeoHome
from gatsbi_cli.sim import frontier
from gatsbi_cli.sim.online import Drone, LoopState, OnlineConfig
from gatsbi_cli.sitemap import SiteMap

RES = 0.5


def room_map(pocket_open: bool) -> SiteMap:
    """A closed 20 x 20 x 10 m room (occupied shell, free inside) holding a walled pocket (keys
    25..35 per axis in x, y; 5..15 in z) whose interior has one unknown voxel at a corner; with
    ``pocket_open`` one pocket wall is missing, so the pocket joins the room."""
    ax = [np.arange(40), np.arange(40), np.arange(20)]
    k = np.stack(np.meshgrid(*ax, indexing="ij"), axis=-1).reshape(-1, 3)
    shell = (k == 0).any(axis=1) | (k[:, 0] == 39) | (k[:, 1] == 39) | (k[:, 2] == 19)
    inb = np.all((k >= [25, 25, 5]) & (k <= [35, 35, 15]), axis=1)
    pwall = inb & ~np.all((k >= [26, 26, 6]) & (k <= [34, 34, 14]), axis=1)
    if pocket_open:
        pwall &= k[:, 0] != 25
    occ = shell | pwall
    unknown = np.all(k == [26, 26, 6], axis=1)
    keep = ~unknown
    lo = np.where(occ, 2.0, -2.0).astype(np.float32)
    return SiteMap(
        res=RES,
        keys=k[keep].astype(np.int32),
        logodds=lo[keep],
        home=GeoHome(38.9897, -76.9378, 40.0, p_map=(5.0, 5.0, 1.0)),
        takeoff=(5.0, 5.0, 1.0),
    )


def state(sm: SiteMap) -> LoopState:
    cfg = OnlineConfig(planner="frontier")
    drone = Drone(cfg, np.array([5.0, 5.0, 5.0]))
    return LoopState(
        sm=sm,
        drone=drone,
        cfg=cfg,
        start=np.array([5.0, 5.0, 5.0]),
        home_ground=np.array([5.0, 5.0, 0.5]),
        site_lo=np.zeros(3),
        site_hi=np.array([19.99, 19.99, 9.99]),
        round=0,
    )


def test_a_frontier_sheet_is_cut_into_pieces_one_goal_each() -> None:
    """A frontier across a whole wall of the box is many goals (pieces of at most CELL_M per
    axis), not one centroid in the middle of the sheet."""
    ax = [np.arange(40), np.arange(40), np.arange(20)]
    k = np.stack(np.meshgrid(*ax, indexing="ij"), axis=-1).reshape(-1, 3)
    keep = k[:, 2] <= 17  # z keys 18, 19 unknown: a 20 m x 20 m sheet of frontier at z key 17
    sm = SiteMap(res=RES, keys=k[keep].astype(np.int32), logodds=np.full(int(keep.sum()), -2.0,
                 dtype=np.float32))  # fmt: skip
    dense = sm.dense(lo_key=np.zeros(3, np.int64), hi_key=np.array([39, 39, 19]))
    front, groups = frontier.frontier_clusters(dense)
    assert int(front.sum()) == 40 * 40
    cell = int(round(frontier.CELL_M / RES))
    assert len(groups) == (40 // cell) ** 2  # 5 x 5 pieces of 8 x 8 voxels
    assert all(len(g) == cell * cell for g in groups)
    assert sum(len(g) for g in groups) == 40 * 40


def test_frontier_voxels_are_the_free_neighbours_of_the_unknown_voxel() -> None:
    sm = room_map(pocket_open=False)
    dense = sm.dense(lo_key=np.zeros(3, np.int64), hi_key=np.array([39, 39, 19]))
    front, groups = frontier.frontier_clusters(dense)
    # the unknown corner voxel (26, 26, 6) has three free 6-neighbours inside the pocket
    assert int(front.sum()) == 3
    assert len(groups) == 1 and len(groups[0]) == 3
    goals = frontier.view_points(dense, groups, 1.5)
    assert np.isfinite(goals).all()
    # inside the pocket, and at least the clearance from its walls and the unknown voxel
    assert np.all((goals[0] > [13.0, 13.0, 3.0]) & (goals[0] < [17.5, 17.5, 7.5]))


def test_explorer_stops_when_the_only_frontier_is_sealed_off() -> None:
    prop = frontier.propose(state(room_map(pocket_open=False)))
    assert prop.leg is None
    assert prop.stop.startswith("no reachable frontier")


def test_explorer_flies_to_a_reachable_frontier() -> None:
    prop = frontier.propose(state(room_map(pocket_open=True)))
    assert prop.leg is not None, prop.stop
    goal = prop.leg.points[-1]
    assert np.all((goal > [13.0, 13.0, 3.0]) & (goal < [17.5, 17.5, 7.5]))
    assert prop.leg.kinds[-1] == "photo" and np.all(np.isnan(prop.leg.yaw[:-1]))
    # there it turns to the frontier: the four free 6-neighbours of the unknown voxel at key
    # (26, 26, 6) (the open pocket has no wall at x key 25)
    front = (np.array([[25, 26, 6], [27, 26, 6], [26, 27, 6], [26, 26, 7]]) + 0.5) * RES
    look = front.mean(axis=0) - goal
    assert prop.leg.yaw[-1] == pytest.approx(math.atan2(look[1], look[0]), abs=1e-9)


def test_a_reached_view_point_whose_frontier_stayed_is_no_goal_again() -> None:
    """The drone flew to the pocket's view point and the map did not change (the sensor could
    not resolve the unknown corner from there): that point is passed over, and with no other
    frontier the explorer ends instead of hovering on the spot."""
    sm = room_map(pocket_open=True)
    st = state(sm)
    prop = frontier.propose(st)
    assert prop.leg is not None, prop.stop
    goal = np.asarray(prop.leg.points[-1])
    assert st.memory.frontier_goal is not None
    there = state(sm)
    there.memory = st.memory
    there.drone = Drone(there.cfg, goal + np.array([0.3, 0.0, 0.0]))
    assert frontier.propose(there).leg is None  # at the goal: nothing else to fly to
    assert len(st.memory.frontier_passed) == 1
    back = state(sm)  # back at the start, where the pocket's view point is far again
    back.memory = st.memory
    again = frontier.propose(back)
    assert again.leg is None and again.stop.startswith("no reachable frontier")
    assert "1 reached before" in again.note
    # not reached (the round ended on the way): the same goal is proposed again
    st2 = state(sm)
    frontier.propose(st2)
    st3 = state(sm)
    st3.memory = st2.memory
    assert frontier.propose(st3).leg is not None and not st2.memory.frontier_passed

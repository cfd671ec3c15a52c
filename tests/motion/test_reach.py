"""Reachability through safe free space: sealed pockets, gaps narrower than the clearance, legs
proved impossible before RRT-Connect runs, and soundness against the exact straight-line test."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from gatsbi_cli.inspect.candidates import REASON_SEALED
from gatsbi_cli.motion import RouteConfig, route_tour
from gatsbi_cli.motion.grid import build_safe_grid
from gatsbi_cli.motion.reach import (
    LegCheck,
    label_nodes,
    loose_mask,
    neighbour_labels,
    reachable_in,
    reachable_points,
)
from gatsbi_cli.motion.route import Reachability, RouteStage
from gatsbi_cli.motion.safety import ClearanceField, ClearanceRule, sample_polyline
from tests.motion.scenes import RES, S, box_map, make_plan

SIZE = np.array([20.0, 12.0, 8.0])
POCKET = (15.25, 6.25, 4.25)  # centre of a sealed hollow cube
BEHIND = (14.0, 5.75, 4.25)  # behind the wall with a hole, level with the hole


def holed_wall(hole: int) -> list[tuple[tuple[float, float, float], tuple[float, float, float]]]:
    """A wall across the whole box at x 9.5..10.5 with a square hole of ``hole`` voxels around
    y = 5.75, z = 4.25 (a hole of 1 voxel: 0.25 m from its edges to its centre)."""
    y0, z0 = 5.5 - RES * (hole // 2), 4.0 - RES * (hole // 2)
    y1, z1 = y0 + hole * RES, z0 + hole * RES
    x0, x1 = 9.5, 10.5
    return [
        ((x0, -1.0, -1.0), (x1, y0, 9.0)),
        ((x0, y1, -1.0), (x1, 13.0, 9.0)),
        ((x0, y0, -1.0), (x1, y1, z0)),
        ((x0, y0, z1), (x1, y1, 9.0)),
    ]


def test_sealed_pocket_is_unreachable_and_legs_into_it_are_proved_impossible():
    sm = box_map(shells=[(POCKET, 2)])
    ok = reachable_points(sm, [POCKET, (15.25, 6.25, 4.75), (3.0, 9.0, 4.0)], S, 0.5)
    assert ok.tolist() == [False, False, True]
    grid = build_safe_grid(sm, np.zeros(3), SIZE, 0.5)
    check = LegCheck.of(grid)
    assert not check.may_connect(np.array(S), np.array(POCKET))
    assert check.may_connect(np.array(POCKET), np.array((15.25, 6.25, 4.75)))  # same pocket
    assert check.may_connect(np.array(S), np.array((3.0, 9.0, 4.0)))


@pytest.mark.parametrize(("hole", "joined"), [(1, False), (4, True)])
def test_a_hole_narrower_than_the_clearance_separates(hole: int, joined: bool):
    # 1 voxel: 0.25 m from the edges to the centre < 0.5 m clearance; 4 voxels: 1 m
    sm = box_map(walls=holed_wall(hole))
    assert reachable_points(sm, [BEHIND], S, 0.5).tolist() == [joined]


def test_route_skips_the_planner_for_a_viewpoint_behind_a_too_narrow_hole():
    sm = box_map(walls=holed_wall(1))
    plan = make_plan([S, BEHIND, (3.0, 9.0, 4.0)], [0, 1, 2])
    route = route_tour(sm, plan, [0, 1, 2], RouteConfig())
    s = route.summary
    assert [w["vertex"] for w in route.photos()] == [2]
    assert "sealed off" in s["dropped"][0]["reason"]
    assert s["rrt_iterations"] == 0  # no RRT-Connect run on a leg that cannot exist


def test_route_flies_through_a_hole_wide_enough():
    sm = box_map(walls=holed_wall(4))
    plan = make_plan([S, BEHIND], [0, 1])
    route = route_tour(sm, plan, [0, 1], RouteConfig())
    assert [w["vertex"] for w in route.photos()] == [1]
    assert route.summary["legs_replanned"] == 1  # through the hole
    assert route.summary["min_clearance_m"] >= 0.5


def test_a_leg_proved_impossible_costs_no_planner_time():
    sm = box_map(shells=[(POCKET, 2)])
    plan = make_plan([S, POCKET, (3.0, 9.0, 4.0)], [0, 1, 2])
    stage = RouteStage(sm, plan, [0, 1, 2], RouteConfig())
    reach = stage.reachability()
    assert not reach.reach[1] and "sealed off" in reach.reasons[1]
    # even when told the pocket is reachable, the leg check refuses the leg without RRT-Connect
    loop = stage.lazy_loop(Reachability(np.ones(3, dtype=np.bool_), {}))
    (leg,) = loop.evaluate([(0, 1)])
    assert leg.how == "none" and leg.proved and "separate components" in leg.reason
    assert loop.stats.proved == 1 and loop.stats.iterations == 0


def test_reachable_in_never_rejects_a_clear_straight_leg():
    # random straight legs near holes at the edge of passable: every leg the exact test clears
    # joins points the loose components call connected (the proof is sound)
    rng = np.random.default_rng(7)
    for hole, clearance in ((1, 0.1), (2, 0.3)):
        sm = box_map(walls=holed_wall(hole))
        grid = build_safe_grid(sm, np.zeros(3), SIZE, clearance)
        fld = ClearanceField(sm, np.zeros(3), SIZE, ClearanceRule.of(clearance), extra=RES / 8)
        labels = label_nodes(loose_mask(grid))
        mid = np.array([0.0, 5.75 if hole == 1 else 5.5, 4.25 if hole == 1 else 4.0])
        spread = np.array([0.5, 0.15, 0.15]) * hole
        a = mid + [9.0, 0, 0] + rng.uniform(-1.0, 1.0, (400, 3)) * spread
        b = mid + [11.0, 0, 0] + rng.uniform(-1.0, 1.0, (400, 3)) * spread
        n_clear = 0
        for p, q in zip(a, b, strict=True):
            smp, _ = sample_polyline(np.stack([p, q]), RES / 4)
            if fld.slack(smp[[0, -1]]).min() < 0 or fld.slack(smp[1:-1], extra=RES / 8).min() < 0:
                continue
            n_clear += 1
            lp, lq = neighbour_labels(labels, grid.node_of(np.stack([p, q])))
            assert set(lp[lp > 0]) & set(lq[lq > 0])
        assert n_clear >= 5  # the test saw clear legs through the hole
        assert reachable_in(grid, b, np.array(S)).any()


def test_geb079_plan_leaves_out_viewpoints_the_takeoff_cannot_reach(real_logs: Path):
    # the real OctoMap (a building floor at 0.08 m), on a smaller box: one 1 m cell is
    # seen only from voxels no safe path from the take-off reaches; without the reachability
    # test it is "inspectable" and its viewpoints end up as failed RRT-Connect legs
    from gatsbi_cli.inspect import ViewConfig
    from gatsbi_cli.inspect.plan import plan_paper
    from gatsbi_cli.segment import SegmentConfig, segment_map
    from gatsbi_cli.sitemap import SiteMap

    sm = SiteMap.load(real_logs / "geb079.bt")
    sm = segment_map(sm, SegmentConfig(boxes=[((-3.0, -3.0, 0.0), (3.0, 3.0, 2.0))]))
    cfg = ViewConfig(
        view_min=0.5, view_max=3.0, clearance=0.3, start=(0.0, 0.0, 1.0), inspect_res=1.0
    )
    plan = plan_paper(sm, cfg)
    sealed = [u for u in plan.meta["uninspectable"] if u["reason"] == REASON_SEALED]
    assert [u["center"] for u in sealed] == [[-0.5, 3.5, 1.5]]
    pos = plan.positions
    assert plan.counts["inspectable"] == 47
    assert reachable_points(sm, pos[1:], pos[0], 0.3).all()  # the route stage drops none

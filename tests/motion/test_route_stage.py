"""The route stage's named steps, each alone: limits, reachability, lazy-loop pieces, waypoints."""

from __future__ import annotations

import math

import numpy as np
import pytest

from gatsbi_cli.errors import RouteError
from gatsbi_cli.motion import RouteConfig, RouteStage, route_tour
from gatsbi_cli.motion.lazy import cyc_legs, leg_key, rotate
from gatsbi_cli.motion.limits import plan_vertices, route_limits
from tests.motion.scenes import WALL, P, Q, S, box_map, make_plan


@pytest.fixture(scope="module")
def wall_map():
    return box_map(walls=[WALL])


def test_limits_from_plan_and_config(wall_map):
    plan = make_plan([S, P, Q], [0, 1, 1], clearance=0.75)
    plan.meta["view"].update(min_alt=1.0, max_alt=6.0, keep_out=[[[0, 0, 0], [1, 1, 1]]])
    verts = plan_vertices(plan.meta, plan.instance.n)
    assert verts.start == 0 and verts.n == 3 and verts.yaw[1] == pytest.approx(0.1)
    lim = route_limits(wall_map, plan.meta, verts.pos, RouteConfig())
    # the altitude reference is the map's take-off ground (z 0.25): limits 1.25 .. 6.25 m
    assert lim.clearance == 0.75 and lim.alt_reference_z == 0.25
    assert (lim.z_lo, lim.z_hi) == (1.25, 6.25)
    assert lim.fly_lo[2] == 1.25 and lim.fly_hi[2] == 6.25
    # planning box: viewpoints +- the 10 m margin, clipped to the map (one voxel beyond it)
    assert lim.lo.tolist() == [-0.5, -0.5, -0.5] and lim.hi.tolist() == [20.5, 12.5, 8.5]
    assert lim.in_keep_out(np.array([[0.5, 0.5, 0.5], [2.0, 0.5, 0.5]])).tolist() == [True, False]
    assert route_limits(wall_map, plan.meta, verts.pos, RouteConfig(clearance=0.5)).clearance == 0.5


def test_limits_reject_altitudes_leaving_no_room(wall_map):
    plan = make_plan([S, Q], [0, 1])
    verts = plan_vertices(plan.meta, plan.instance.n)
    with pytest.raises(RouteError, match="leave no room"):
        route_limits(wall_map, plan.meta, verts.pos, RouteConfig(min_alt=30.0, max_alt=40.0))


def test_plan_without_positions_is_an_error():
    plan = make_plan([S, Q], [0, 1])
    del plan.meta["vertices"]["position"]
    with pytest.raises(RouteError, match="no vertices.position"):
        plan_vertices(plan.meta, 2)


def test_reachability_step_names_each_reason():
    sealed = (15.25, 6.25, 4.25)
    sm = box_map(walls=[WALL], shells=[(sealed, 2)])
    plan = make_plan([S, Q, sealed, (10.0, 3.0, 4.0), (5.0, 5.0, 7.0)], [0, 1, 2, 3, 4])
    stage = RouteStage(sm, plan, [0, 1, 2, 3, 4], RouteConfig(max_alt=6.0))
    reach = stage.reachability()
    assert reach.reach.tolist() == [True, True, False, False, False]
    assert "sealed off" in reach.reasons[2]
    assert "inside an occupied or unknown voxel" in reach.reasons[3]
    assert "outside the flyable box" in reach.reasons[4]


def test_straight_clear_and_evaluate_without_the_planner(wall_map):
    plan = make_plan([S, P, Q], [0, 1, 2])
    stage = RouteStage(wall_map, plan, [0, 1, 2], RouteConfig())
    loop = stage.lazy_loop(stage.reachability())
    assert loop.straight_clear([(0, 1), (0, 2), (1, 2)]) == [False, True, False]
    (leg,) = loop.evaluate([(0, 2)])
    assert leg.how == "straight" and leg.length == pytest.approx(math.dist(S, Q))
    assert loop.stats.straight == 1 and loop.stats.rrt == 0 and loop.stats.iterations == 0


def test_waypoints_step_orders_takeoff_photos_land(wall_map):
    plan = make_plan([S, Q, (3.0, 9.0, 4.0)], [0, 1, 2])
    stage = RouteStage(wall_map, plan, [1, 0, 2], RouteConfig())
    assert stage.tour0 == [0, 2, 1]
    loop = stage.lazy_loop(stage.reachability())
    keys = sorted({leg_key(u, v) for u, v in cyc_legs(stage.tour0)})
    loop.legs.update(zip(keys, loop.evaluate(keys), strict=True))
    wps = stage.waypoints(stage.tour0, loop.legs)
    assert [w["kind"] for w in wps] == ["takeoff", "photo", "photo", "land"]
    assert [w["vertex"] for w in wps] == [0, 2, 1, 0]
    assert wps[1]["yaw"] == pytest.approx(0.2) and wps[1]["pitch"] == pytest.approx(-12.0)
    assert wps[0]["yaw"] is None and wps[-1]["position"] == list(S)


def test_rotate_and_legs():
    assert rotate([3, 1, 0, 2], 0) == [0, 2, 3, 1]
    assert cyc_legs([0, 2, 1]) == [(0, 2), (2, 1), (1, 0)]
    with pytest.raises(RouteError, match="does not visit the start"):
        rotate([1, 2], 0)


def test_stage_run_equals_route_tour(wall_map):
    plan = make_plan([S, P, Q], [0, 1, 1])
    a = RouteStage(wall_map, plan, [0, 1], RouteConfig(seed=3)).run()
    b = route_tour(wall_map, plan, [0, 1], RouteConfig(seed=3))
    assert a.waypoints == b.waypoints
    assert a.summary["legs"] == b.summary["legs"]

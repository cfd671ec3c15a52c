"""Grid search of blocked legs: around a wall by the shortest way, safe everywhere, no path into
a sealed pocket, the same path however many searches came before, through a hole wide enough."""

from __future__ import annotations

import math

import numpy as np
import pytest

from gatsbi_cli.motion import RouteConfig, route_tour
from gatsbi_cli.motion.grid import build_safe_grid
from gatsbi_cli.motion.gridpath import SEPARATE, GridPaths
from gatsbi_cli.motion.route import Reachability, RouteStage
from gatsbi_cli.motion.safety import ClearanceField, ClearanceRule, sample_polyline
from tests.motion.scenes import WALL, P, S, box_map, make_plan
from tests.motion.test_reach import BEHIND, POCKET, holed_wall

SIZE = np.array([20.0, 12.0, 8.0])
CLEAR = 0.5


def _search(sm):
    grid = build_safe_grid(sm, np.zeros(3), SIZE, CLEAR)
    fld = ClearanceField(sm, np.zeros(3), SIZE, ClearanceRule.of(CLEAR), extra=sm.res / 8.0)
    return GridPaths.of(grid), fld


def _find(gp: GridPaths, fld: ClearanceField, a, b):
    a, b = np.asarray(a, dtype=np.float64), np.asarray(b, dtype=np.float64)
    d = fld.distances(np.stack([a, b]))
    clear = np.stack(list(d.values()), axis=1)
    return gp.find(a, b, clear[0], clear[1])


@pytest.fixture(scope="module")
def wall():
    sm = box_map(walls=[WALL])
    return (sm, *_search(sm))


def test_path_around_the_wall_is_safe_and_near_the_shortest(wall):
    _sm, gp, fld = wall
    leg = _find(gp, fld, S, P)
    assert leg.points is not None
    pts = leg.points
    assert pts[0].tolist() == list(S) and pts[-1].tolist() == list(P)
    # safe at every quarter-voxel sample (the exact field, the route's own check)
    smp, _ = sample_polyline(pts, 0.125)
    assert float(np.min(fld.slack(smp))) >= -1e-9
    # any safe path passes over both top corners of the wall (x 9.5 and 10.5, y 9) by at least
    # the clearance, so it is no shorter than the straight pieces through those two points; and
    # the search is near that bound
    c1, c2 = (9.5, 9.0 + CLEAR, 4.0), (10.5, 9.0 + CLEAR, 4.0)
    bound = math.dist(S, c1) + math.dist(c1, c2) + math.dist(c2, P)
    assert bound - 1e-6 <= leg.length <= 1.08 * bound
    assert leg.length == pytest.approx(np.linalg.norm(np.diff(pts, axis=0), axis=1).sum())
    assert len(pts) <= 6  # pulled tight: a few corners, not one point per node


def test_same_leg_same_path_after_other_searches(wall):
    _sm, gp, fld = wall
    first = _find(gp, fld, S, P)
    _find(gp, fld, P, (3.0, 10.0, 2.0))
    _find(gp, fld, (15.0, 2.0, 6.0), S)
    again = _find(gp, fld, S, P)
    assert again.points is not None and first.points is not None
    assert np.array_equal(first.points, again.points)


def test_no_path_into_a_sealed_pocket():
    sm = box_map(shells=[(POCKET, 2)])
    gp, fld = _search(sm)
    leg = _find(gp, fld, S, POCKET)
    assert leg.points is None and leg.proved and leg.reason == SEPARATE
    assert leg.expanded == 0  # told by the graph's components, nothing searched
    # and a path between two points inside the pocket exists
    inner = _find(gp, fld, POCKET, np.asarray(POCKET) + np.array([0.5, 0.5, 0.0]))
    assert inner.points is not None


def test_components_agree_with_the_search():
    # nodes share a label exactly when A* joins them: random node pairs on both sides of a wall
    # with a hole just wide enough
    sm = box_map(walls=holed_wall(4))
    gp, _fld = _search(sm)
    lab = gp.labels()
    nodes = np.flatnonzero(lab > 0)
    rng = np.random.default_rng(3)
    g, parent, stamp = gp._arrays()
    nx, ny, nz = gp.grid.shape
    from gatsbi_cli.motion import _gridpath

    for _ in range(12):
        a, b = rng.choice(nodes, 2, replace=False)
        gp.searches += 1
        target = np.array(np.unravel_index(b, (nx, ny, nz)), dtype=np.float64)
        end, _n, _c = _gridpath.astar(
            gp._code, gp._d2[0], gp._d2[1], gp._twice(), nx, ny, nz,
            np.array([a]), np.array([0.0]), np.array([b]), np.array([0.0]), target,
            g, parent, stamp, gp.searches, 10**8, _gridpath.OFFSETS, _gridpath.LENGTHS, 1.0, 0.5,
        )  # fmt: skip
        assert (end >= 0) == (lab[a] == lab[b])


@pytest.mark.parametrize("hole", [1, 2, 4])
def test_floods_from_the_ends_agree_with_the_labelled_graph(hole: int):
    """The online horizon's floods (no labelling) prove the same legs apart as the labels, and
    the legs they let through get the same A* path; a flood that gives up falls back to them."""
    from gatsbi_cli.motion import gridpath

    sm = box_map(walls=holed_wall(hole), shells=[(POCKET, 2)])
    gp, fld = _search(sm)
    rng = np.random.default_rng(hole)
    ends = [S, BEHIND, POCKET, (3.0, 9.0, 4.0)]
    ends += [tuple(rng.uniform([1.0, 1.0, 1.0], SIZE - 1.0)) for _ in range(6)]
    pairs = [(a, b) for i, a in enumerate(ends) for b in ends[i + 1 :]]
    want = [_find(gp, fld, a, b) for a, b in pairs]
    flooded, _ = _search(sm)
    flooded.flood_first = True
    got = [_find(flooded, fld, a, b) for a, b in pairs]
    assert flooded._labels is None and flooded.floods == len(pairs)
    for w, g in zip(want, got, strict=True):
        assert (w.points is None) == (g.points is None)
        assert w.proved == g.proved
        if w.points is not None:
            assert np.array_equal(w.points, g.points)
    assert any(w.proved for w in want) and any(w.points is not None for w in want)
    tiny, _ = _search(sm)
    tiny.flood_first = True
    old = gridpath.FLOOD_LIMIT
    try:
        gridpath.FLOOD_LIMIT = 1  # the floods give up at once: the graph is labelled
        leg = _find(tiny, fld, S, POCKET)
    finally:
        gridpath.FLOOD_LIMIT = old
    assert leg.proved and tiny._labels is not None


def test_a_gap_only_the_state_rule_would_admit_is_refused_without_rrt():
    # a 2-voxel hole at 0.4 m clearance: its centre nodes keep 0.5 m (the planner's node test
    # passes, so the component check of reach.py lets the leg through) but no segment between
    # them keeps 0.4 m with a quarter voxel to spare; the graph proves it and RRT-Connect, which
    # needs more room than the graph's edges, fails on it too
    sm = box_map(walls=holed_wall(2))
    plan = make_plan([S, BEHIND], [0, 1], clearance=0.4)
    grid_s = RouteStage(sm, plan, [0, 1], RouteConfig(leg_planner="grid", planner_time=0.1))
    (leg,) = grid_s.lazy_loop(Reachability(np.ones(2, dtype=np.bool_), {})).evaluate([(0, 1)])
    assert leg.how == "none" and leg.proved and leg.reason == SEPARATE
    rrt_s = RouteStage(sm, plan, [0, 1], RouteConfig(leg_planner="rrt", planner_time=0.1))
    loop = rrt_s.lazy_loop(Reachability(np.ones(2, dtype=np.bool_), {}))
    (leg_r,) = loop.evaluate([(0, 1)])
    assert leg_r.how == "none" and not leg_r.proved and loop.stats.iterations > 0


@pytest.mark.parametrize(("hole", "found"), [(1, False), (4, True)])
def test_through_a_hole_only_when_it_is_wide_enough(hole: int, found: bool):
    sm = box_map(walls=holed_wall(hole))
    gp, fld = _search(sm)
    leg = _find(gp, fld, S, BEHIND)
    assert (leg.points is not None) == found
    if leg.points is not None:
        smp, _ = sample_polyline(leg.points, 0.125)
        assert float(np.min(fld.slack(smp))) >= -1e-9


def test_route_gives_up_a_cut_off_viewpoint_before_planning_legs():
    sm = box_map(walls=holed_wall(2))
    plan = make_plan([S, BEHIND, (3.0, 9.0, 4.0)], [0, 1, 2], clearance=0.4)
    route = route_tour(sm, plan, [0, 1, 2], RouteConfig(planner_time=0.1))
    s = route.summary
    assert [w["vertex"] for w in route.photos()] == [2]
    assert s["cut_off_vertices"] == 1 and s["rrt_iterations"] == 0
    assert "another part of the safe grid's search graph" in s["dropped"][0]["reason"]
    assert s["legs_planned"] == 1  # only the clear one, take-off <-> (3, 9, 4)


def test_goal_table_search_is_numpys_searchsorted():
    """The A* goal table's binary search gives ``np.searchsorted``'s left position."""
    from gatsbi_cli.motion._gridpath import _first_not_below

    rng = np.random.default_rng(5)
    for n in (0, 1, 2, 7, 40):
        a = np.sort(rng.choice(200, size=n, replace=False)).astype(np.int64)
        for x in (-1, 0, 3, 57, 150, 199, 250):
            assert _first_not_below(a, x) == int(np.searchsorted(a, x))

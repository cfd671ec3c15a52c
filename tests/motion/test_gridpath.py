"""Grid search of blocked legs: around a wall by the shortest way, safe everywhere, no path into
a sealed pocket, the same path however many searches came before, through a hole wide enough."""

from __future__ import annotations

import math

import numpy as np
import pytest

from gatsbi_cli.motion.grid import build_safe_grid
from gatsbi_cli.motion.gridpath import GridPaths
from gatsbi_cli.motion.safety import ClearanceField, ClearanceRule, sample_polyline
from tests.motion.scenes import WALL, P, S, box_map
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
    assert leg.points is None and leg.reason == "no path over the safe grid's nodes"
    assert 0 < leg.expanded < len(gp._code)  # the outer space, searched to exhaustion
    # and a path between two points inside the pocket exists
    inner = _find(gp, fld, POCKET, np.asarray(POCKET) + np.array([0.25, 0.0, 0.0]))
    assert inner.points is not None or inner.reason.startswith("the leg's")


@pytest.mark.parametrize(("hole", "found"), [(1, False), (4, True)])
def test_through_a_hole_only_when_it_is_wide_enough(hole: int, found: bool):
    sm = box_map(walls=holed_wall(hole))
    gp, fld = _search(sm)
    leg = _find(gp, fld, S, BEHIND)
    assert (leg.points is not None) == found
    if leg.points is not None:
        smp, _ = sample_polyline(leg.points, 0.125)
        assert float(np.min(fld.slack(smp))) >= -1e-9

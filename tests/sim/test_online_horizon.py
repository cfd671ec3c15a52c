"""The online horizon (``gatsbi_cli.sim.online_horizon``) on a hand-made map: it routes the tour
from the drone in order, and a round's grid searches are bounded by a budget of node expansions."""

from __future__ import annotations

import pytest

from gatsbi_cli.motion import RouteConfig
from gatsbi_cli.sim import online_horizon as H
from tests.motion.scenes import WALL, S, box_map, make_plan

# photo points on both sides of the wall (x 9.5..10.5, open above y 9): the legs across it are
# blocked in a straight line and flown around the wall's end by the grid search
NEAR = [(3.0, 6.0, 4.0), (5.0, 3.0, 4.0), (6.0, 6.0, 4.0)]
FAR = [(12.0, 3.0, 4.0), (13.0, 6.0, 4.0), (15.0, 3.0, 4.0), (16.0, 6.0, 4.0)]


def _route(**kw: object) -> tuple[list[int], dict[str, object]]:
    pts = [S, *NEAR, *FAR]
    plan = make_plan(pts, list(range(len(pts))))
    tour = list(range(len(pts)))
    route, visited = H.route_horizon(
        box_map(walls=[WALL]), plan, tour, RouteConfig(seed=1), 1e6, 3.0, 1.0
    )
    return visited, dict(route.summary)


def test_the_horizon_flies_the_tour_in_order_around_the_wall() -> None:
    visited, summary = _route()
    assert visited == list(range(1, 1 + len(NEAR) + len(FAR)))
    assert summary["legs_grid"] >= 1 and summary["legs_no_path"] == 0
    assert summary["grid_expanded"] > 0


def test_a_spent_expansion_budget_ends_the_horizon_after_min_photos(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    full, summary = _route()
    # a budget the first grid search uses up: the horizon stops at the next leg (it already
    # holds MIN_PHOTOS photo points)
    monkeypatch.setattr(H, "ROUND_EXPAND", 1)
    short, s2 = _route()
    assert len(NEAR) >= H.MIN_PHOTOS
    assert short == full[: len(short)]
    assert H.MIN_PHOTOS <= len(short) < len(full)
    assert s2["legs_grid"] == 1
    assert s2["grid_expanded"] <= summary["grid_expanded"]

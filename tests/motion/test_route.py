"""Route stage: detours around walls, the DD rule, dropped viewpoints, determinism, safety."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest

from gatsbi_cli.errors import RouteError, UsageError
from gatsbi_cli.motion import Route, RouteConfig, check_route, route_tour
from tests.conftest import run_cli, run_gatsbi
from tests.motion.scenes import WALL, P, Q, S, box_map, make_plan


@pytest.fixture(scope="module")
def wall_map():
    return box_map(walls=[WALL])


def _leg(route: Route, i: int, j: int) -> dict:
    return next(
        leg for leg in route.summary["legs"] if (leg["from"], leg["to"]) == (min(i, j), max(i, j))
    )


def _safe(route: Route, sm, clearance: float = 0.5) -> None:
    rep = check_route(route, sm, clearance)
    assert rep.ok, rep.message()
    assert rep.min_clearance_m >= clearance - 1e-9


@pytest.mark.parametrize("leg_planner", ["grid", "rrt"])
def test_dd_rule_resolves_to_the_other_candidate(wall_map, leg_planner):
    plan = make_plan([S, P, Q], [0, 1, 1])
    # the straight lines favour P (8.5 m) over Q (8.94 m): the solver's tour takes P
    assert plan.instance.tour_cost([0, 1]) < plan.instance.tour_cost([0, 2])
    route = route_tour(wall_map, plan, [0, 1], RouteConfig(seed=3, leg_planner=leg_planner))
    s = route.summary
    leg = _leg(route, 0, 1)
    assert leg["how"] == leg_planner
    assert leg["planned_m"] > 1.25 * leg["straight_m"]  # around the wall end, not through it
    assert s["legs_over_dd"] == 1 and s["resolves"] >= 1
    photos = route.photos()
    assert [w["vertex"] for w in photos] == [2]  # re-solved onto Q, flown straight
    assert photos[0]["yaw"] == pytest.approx(0.2) and photos[0]["pitch"] == pytest.approx(-12.0)
    assert photos[0]["target"] == pytest.approx([7.0, 11.0, 3.0])
    assert [w["kind"] for w in route.waypoints] == ["takeoff", "photo", "land"]
    assert route.waypoints[0]["position"] == list(S) == route.waypoints[-1]["position"]
    assert s["flown_length_m"] == pytest.approx(2 * math.dist(S, Q), abs=1e-3)
    assert s["input_tour_length_m"] == pytest.approx(2 * math.dist(S, P), abs=1e-3)
    _safe(route, wall_map)


def test_leg_goes_around_the_wall(wall_map):
    plan = make_plan([S, P], [0, 1])
    route = route_tour(wall_map, plan, [0, 1], RouteConfig(seed=1))
    s = route.summary
    pts = route.positions()
    kinds = [w["kind"] for w in route.waypoints]
    assert kinds[0] == "takeoff" and kinds[-1] == "land" and kinds.count("photo") == 1
    assert kinds.count("path") >= 2  # out and back both bend around the wall end
    assert s["flown_length_m"] > 1.25 * 2 * math.dist(S, P)
    # every path point passes the wall's free end (y > 9 + clearance) while crossing x = 10
    crossing = pts[(pts[:, 0] > 9.0) & (pts[:, 0] < 11.0)]
    assert len(crossing) == 0 or np.all(crossing[:, 1] > 9.5)
    # out and back over the same planned leg; the re-solve has nothing better to switch to
    assert s["legs_detour_in_route"] == 2 and s["legs_planned"] == 1
    assert [w["vertex"] for w in route.photos()] == [1]
    _safe(route, wall_map)


def test_same_seed_same_route(wall_map):
    plan = make_plan([S, P], [0, 1])
    a = route_tour(wall_map, plan, [0, 1], RouteConfig(seed=7))
    b = route_tour(wall_map, plan, [0, 1], RouteConfig(seed=7))
    assert a.waypoints == b.waypoints
    _safe(a, wall_map)


def test_sealed_viewpoint_is_dropped():
    sealed = (15.25, 6.25, 4.25)
    sm = box_map(walls=[WALL], shells=[(sealed, 2)])
    inside_alt = (15.75, 6.25, 4.25)  # another viewpoint of the same sealed pocket
    open_alt = (15.0, 11.0, 4.0)
    lonely = (14.75, 5.75, 3.75)  # sealed too, alone in its cluster
    plan = make_plan([S, Q, sealed, inside_alt, open_alt, lonely], [0, 1, 2, 2, 2, 3])
    route = route_tour(sm, plan, [0, 1, 2, 5], RouteConfig())
    dropped = {d["vertex"]: d["reason"] for d in route.summary["dropped"]}
    assert set(dropped) == {2, 5}
    assert "sealed off" in dropped[2] and "served by vertex 5 instead" in dropped[2]
    assert "sealed off" in dropped[5] and "cluster 4 removed" in dropped[5]
    assert sorted(w["vertex"] for w in route.photos()) == [1, 4]
    assert route.summary["unreachable_vertices"] == 3
    _safe(route, sm)


def test_viewpoint_inside_obstacle_dropped(wall_map):
    inside = (10.0, 3.0, 4.0)
    plan = make_plan([S, Q, inside], [0, 1, 2])
    route = route_tour(wall_map, plan, [0, 1, 2], RouteConfig())
    (d,) = route.summary["dropped"]
    assert d["vertex"] == 2 and "inside an occupied" in d["reason"] and "removed" in d["reason"]
    _safe(route, wall_map)


def test_takeoff_inside_obstacle_is_an_error(wall_map):
    plan = make_plan([(10.0, 4.0, 4.0), Q], [0, 1])
    with pytest.raises(RouteError, match="take-off .* inside an occupied"):
        route_tour(wall_map, plan, [0, 1], RouteConfig())


def test_keep_out_box_is_avoided():
    sm = box_map()
    plan = make_plan([S, (17.0, 3.0, 4.0)], [0, 1])
    box = [[9.0, -5.0, -5.0], [11.0, 8.0, 20.0]]
    plan.meta["view"]["keep_out"] = [box]
    route = route_tour(sm, plan, [0, 1], RouteConfig())
    assert route.summary["legs_detour_in_route"] == 2
    assert check_route(route, sm, 0.5, keep_out=[tuple(box)]).ok  # type: ignore[list-item]
    straight = Route(
        "map", None, {}, [_wp(S, "takeoff"), _wp((17.0, 3.0, 4.0), "photo"), _wp(S, "land")]
    )
    assert check_route(straight, sm, 0.5).ok
    assert not check_route(straight, sm, 0.5, keep_out=[tuple(box)]).ok  # type: ignore[list-item]


def _wp(p, kind: str) -> dict:
    return {
        "position": list(p),
        "kind": kind,
        "yaw": None,
        "pitch": None,
        "vertex": None,
        "target": None,
    }


def test_safety_checker_catches_a_route_through_the_wall(wall_map):
    route = Route("map", None, {}, [_wp(S, "takeoff"), _wp(P, "photo"), _wp(S, "land")])
    rep = check_route(route, wall_map, 0.5)
    assert not rep.ok
    assert [v["leg"] for v in rep.violations] == [0, 1]
    assert rep.min_clearance_m == 0.0
    assert 9.5 <= rep.violations[0]["position"][0] <= 10.5
    assert "comes within 0.000 m" in rep.message()
    # samples at most a quarter voxel apart, ends included
    assert rep.samples >= 2 * (math.ceil(math.dist(S, P) / 0.125) + 1)


def test_safety_clearance_is_exact_distance_to_voxel_boxes():
    from gatsbi_cli.motion.safety import ObstacleField

    sm = box_map(walls=[((9.5, 5.5, 3.5), (10.0, 6.0, 4.0))])  # a single occupied voxel
    fld = ObstacleField.from_map(
        sm, np.zeros(3), np.array([20.0, 12.0, 8.0]), 3.0, unknown_is_obstacle=False
    )
    pts = np.array([[9.0, 5.75, 3.75], [10.3, 5.75, 3.75], [10.3, 6.4, 4.3], [9.75, 5.75, 3.75]])
    d = fld.clearance(pts)
    assert d == pytest.approx([0.5, 0.3, math.sqrt(0.09 + 0.16 + 0.09), 0.0])
    # with unknown as obstacle the map's outer boundary counts too
    fld_u = ObstacleField.from_map(sm, np.zeros(3), np.array([20.0, 12.0, 8.0]), 3.0)
    assert fld_u.clearance(np.array([[0.2, 6.0, 4.0]]))[0] == pytest.approx(0.2)
    assert fld_u.clearance(np.array([[-0.2, 6.0, 4.0]]))[0] == 0.0


def test_safe_grid_distances_are_exact():
    from gatsbi_cli.motion.grid import build_safe_grid

    sm = box_map(size=(6.0, 5.0, 4.0), walls=[((2.0, 1.0, 1.0), (3.0, 3.5, 2.5))])
    g = build_safe_grid(sm, np.zeros(3), np.array([6.0, 5.0, 4.0]), 0.5, unknown_is_obstacle=False)
    occ = (sm.keys[sm.occupied].astype(float) + 0.5) * sm.res
    rng = np.random.default_rng(0)
    idx = np.stack([rng.integers(0, n, 300) for n in g.shape], axis=1)
    q = g.origin + idx * g.h
    gap = np.maximum(np.abs(q[:, None, :] - occ[None, :, :]) - 0.25, 0.0)
    brute = np.sqrt((gap**2).sum(axis=2)).min(axis=1)
    got = np.sqrt(g.d2s[0][idx[:, 0], idx[:, 1], idx[:, 2]].astype(float)) * g.h
    assert got == pytest.approx(brute, abs=1e-5)


def test_route_save_load_roundtrip(tmp_path: Path, wall_map):
    plan = make_plan([S, Q], [0, 1])
    route = route_tour(wall_map, plan, [0, 1], RouteConfig())
    out = tmp_path / "site.route"
    route.save(out)
    doc = json.loads(out.read_text())
    assert doc["format"] == "gatsbi-route" and doc["version"] == 1
    assert set(doc) >= {"frame", "home", "params", "waypoints", "summary"}
    back = Route.load(out)
    assert back.waypoints == route.waypoints and back.summary == route.summary
    (tmp_path / "bad.route").write_text('{"format": "gatsbi-plan", "version": 1}')
    with pytest.raises(RouteError, match="not a gatsbi-route file"):
        Route.load(tmp_path / "bad.route")


def test_config_rejects_bad_values():
    with pytest.raises(UsageError, match="--dd"):
        RouteConfig(dd=0.9)
    with pytest.raises(UsageError, match="--planner-time"):
        RouteConfig(planner_time=0)


def _write_scene(tmp_path: Path, positions, clusters, tour) -> None:
    from gatsbi_cli.gtsp import SolveResult, write_tour
    from gatsbi_cli.inspect import write_plan

    box_map(walls=[WALL]).save(tmp_path / "site.gmap")
    plan = make_plan(positions, clusters)
    write_plan(plan, tmp_path / "site.gtsp")
    res = SolveResult(plan.instance.tour_cost(tour), tour, 0.0, 1, "fast")
    write_tour(tmp_path / "site.tour", res, instance_path=tmp_path / "site.gtsp")


def test_cli_route_subprocess_quiet_and_deterministic(tmp_path: Path):
    _write_scene(tmp_path, [S, P], [0, 1], [0, 1])
    outs = []
    for name in ("a.route", "b.route"):
        r = run_gatsbi(
            [
                "route",
                str(tmp_path / "site.tour"),
                "--map",
                str(tmp_path / "site.gmap"),
                "-o",
                str(tmp_path / name),
                "--seed",
                "5",
                "--leg-planner",
                "rrt",
            ]
        )
        assert r.returncode == 0, r.stderr
        assert "leaked" not in r.stderr and "nanobind" not in r.stderr
        assert "Info:" not in r.stderr + r.stdout and "RRTConnect" not in r.stderr + r.stdout
        assert "route: 1 photo point," in r.stdout and "RRT-Connect 1" in r.stdout
        outs.append(Route.load(tmp_path / name))
    assert outs[0].waypoints == outs[1].waypoints
    assert outs[0].summary["legs_detour_in_route"] == 2


def test_cli_route_verbose_json_keeps_stdout_clean(tmp_path: Path):
    _write_scene(tmp_path, [S, P, Q], [0, 1, 1], [0, 1])
    r = run_gatsbi(
        [
            "-v",
            "route",
            str(tmp_path / "site.tour"),
            "--map",
            str(tmp_path / "site.gmap"),
            "--json",
            "--leg-planner",
            "rrt",
        ]
    )
    assert r.returncode == 0, r.stderr
    doc = json.loads(r.stdout)  # OMPL's info lines went to stderr
    assert doc["resolves"] >= 1 and doc["output"].endswith("site.route")
    assert "RRTConnect" in r.stderr and "leaked" not in r.stderr
    assert (tmp_path / "site.route").is_file()


def test_cli_errors(tmp_path: Path):
    _write_scene(tmp_path, [S, Q], [0, 1], [0, 1])
    tour, gmap = str(tmp_path / "site.tour"), str(tmp_path / "site.gmap")
    code, _, err = run_cli(["route", tour, "--map", gmap, "--dd", "0.5"])
    assert code == 2 and "--dd 0.5" in err
    code, _, err = run_cli(["route", tour, "--map", str(tmp_path / "nope.gmap")])
    assert code == 1 and "does not exist" in err
    code, _, err = run_cli(["route", tour, "--map", gmap, "-o", gmap])
    assert code == 2 and "is an input" in err
    assert not (tmp_path / "site.route").exists()


def test_compiled_edt_matches_scipy():
    from scipy import ndimage

    from gatsbi_cli.motion._edt import node_sq_distance, voxel_sq_distance

    rng = np.random.default_rng(4)
    obst = rng.random((9, 7, 11)) < 0.05
    nodes = np.zeros((19, 15, 23), dtype=bool)
    for a in range(3):
        for b in range(3):
            for c in range(3):
                nodes[a : a + 18 : 2, b : b + 14 : 2, c : c + 22 : 2] |= obst
    ref = ndimage.distance_transform_edt(~nodes)
    assert np.sqrt(node_sq_distance(obst)) == pytest.approx(ref, abs=1e-4)
    assert np.sqrt(voxel_sq_distance(obst)) == pytest.approx(
        ndimage.distance_transform_edt(~obst), abs=1e-4
    )


def test_compiled_edt_is_the_same_on_one_and_two_threads():
    """The transform's passes run their slabs on several threads: the same bits as one thread."""
    import numba

    from gatsbi_cli.motion._edt import node_sq_distance

    if numba.config.NUMBA_NUM_THREADS < 2:
        pytest.skip("numba has one thread here: nothing to compare")
    rng = np.random.default_rng(11)
    obst = rng.random((23, 31, 17)) < 0.02
    before = numba.get_num_threads()
    try:
        numba.set_num_threads(1)
        one = node_sq_distance(obst)
        numba.set_num_threads(2)
        two = node_sq_distance(obst)
    finally:
        numba.set_num_threads(before)
    assert one.dtype == np.float32 and np.array_equal(one, two)
    assert one.max() > 4.0  # not trivially all sites


def test_unknown_clearance_keeps_viewpoints_near_unknown_space():
    sm = box_map()
    edge = (10.25, 11.75, 4.25)  # 0.25 m from the unknown space beyond y = 12
    plan = make_plan([S, edge], [0, 1])
    with pytest.raises(RouteError, match="no viewpoint can be reached"):
        route_tour(sm, plan, [0, 1], RouteConfig())  # its only viewpoint is dropped
    route = route_tour(sm, plan, [0, 1], RouteConfig(unknown_clearance=0.0))
    assert [w["vertex"] for w in route.photos()] == [1]
    assert route.summary["min_unknown_clearance_m"] == pytest.approx(0.25)
    assert check_route(route, sm, 0.5, unknown_clearance=0.0).ok
    rep = check_route(route, sm, 0.5)  # the default rule keeps 0.5 m from unknown too
    assert not rep.ok and "0.5 m from occupied and unknown" in rep.message()


def test_cli_refuses_to_write_an_unsafe_route(tmp_path: Path, monkeypatch):
    from gatsbi_cli.motion import safety

    _write_scene(tmp_path, [S, Q], [0, 1], [0, 1])
    real = safety.check_route

    def strict(route, sm, clearance, *args, **kwargs):  # demand more than the planner kept
        return real(route, sm, 5.0, *args, **kwargs)

    monkeypatch.setattr(safety, "check_route", strict)
    out = tmp_path / "site.route"
    code, _, err = run_cli(
        ["route", str(tmp_path / "site.tour"), "--map", str(tmp_path / "site.gmap"), "-o", str(out)]
    )
    assert code == 1 and "fails the independent safety check" in err and "comes within" in err
    assert not out.exists()

"""Battery-sized sorties and several drones: the DP split against brute force, the flight-time
model against the report's rule, sorties routed on a small map, written missions read back by
our reader and MAVSDK, and the CLI's errors."""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from gatsbi_cli.errors import UsageError
from gatsbi_cli.mission import (
    MissionConfig,
    RouteData,
    mission_points,
    points_to_map,
    read_mission,
    route_from_json,
)
from gatsbi_cli.mission.sorties import (
    FlightModel,
    MapRouter,
    SortieConfig,
    TourOrder,
    parse_reserve,
    partition,
    plan_sorties,
    segment_costs,
    split_order,
    write_sorties,
)
from gatsbi_cli.report import flight_time_s
from tests.conftest import run_cli
from tests.mission.routes import HOME
from tests.motion.scenes import box_map

# a line of photos 2 m apart along x at 4 m height, the take-off in its middle (free box map)
LAUNCH = (22.0, 4.0, 0.3)
TAKEOFF = (22.0, 4.0, 2.3)
XS_DOWN = list(range(20, 1, -2))  # 20 .. 2
XS_UP = list(range(24, 43, 2))  # 24 .. 42


def _w(p: Any, kind: str, v: int | None = None, yaw: float | None = None) -> dict[str, Any]:
    return {
        "position": [float(c) for c in p],
        "kind": kind,
        "yaw": yaw,
        "pitch": None if yaw is None else -20.0,
        "vertex": v,
        "target": None if yaw is None else [float(p[0]), float(p[1]) + 3.0, float(p[2])],
    }


def line_route() -> RouteData:
    """Out to x = 20, down the line to 2, across to 24, up to 42, back to the take-off."""
    wps = [_w(TAKEOFF, "takeoff", 0)]
    for n, x in enumerate(XS_DOWN + XS_UP, start=1):
        wps.append(_w((x, 4.0, 4.0), "photo", n, math.pi / 2))
    wps.append(_w(TAKEOFF, "land", 0))
    home = dict(HOME, p_map=list(LAUNCH))
    body = {
        "frame": "map",
        "home": home,
        "params": {"clearance": 0.5, "unknown_is_obstacle": True, "planner_time": 0.5, "seed": 1},
        "waypoints": wps,
        "summary": {},
        "takeoff_ground": list(LAUNCH),
    }
    return route_from_json(body, "line.route")


@pytest.fixture(scope="module")
def line_map():
    return box_map(size=(44.0, 8.0, 8.0))


def test_reserve_parsing():
    assert parse_reserve("25%") == pytest.approx(0.25)
    assert parse_reserve("0.1") == pytest.approx(0.1)
    for bad in ("x", "95%", "-1%"):
        with pytest.raises(UsageError, match="--reserve"):
            parse_reserve(bad)


def test_flight_model_without_acceleration_is_the_constant_speed_rule():
    rd = line_route()
    photos = rd.photo_indices
    flown = float(np.linalg.norm(np.diff(rd.positions, axis=0), axis=1).sum())
    m = FlightModel(cruise=2.5, hold_s=1.5, accel=0.0)
    assert m.flight_s(rd.positions, photos, 2.0) == pytest.approx(
        flight_time_s(flown, 2.0, 20, 2.5, 1.5)
    )


def _random_order(rng: np.random.Generator, n: int) -> TourOrder:
    photos = rng.uniform(-30, 30, size=(n, 3))
    inner = np.linalg.norm(np.diff(photos, axis=0), axis=1) * rng.uniform(1.0, 1.5, n - 1)
    home = np.zeros(3)
    d = np.linalg.norm(photos, axis=1)
    zero = np.zeros(n - 1)
    return TourOrder(home, photos, list(range(1, n + 1)), inner, zero, zero, d[0], d[-1], 2.0, 0.0)


def _splits(n: int):
    for mask in range(2 ** (n - 1)):
        cuts = [k + 1 for k in range(n - 1) if mask >> k & 1]
        bounds = [0, *cuts, n]
        yield [(a, b - 1) for a, b in zip(bounds[:-1], bounds[1:], strict=True)]


def _brute(c: np.ndarray, budget: float) -> float:
    """Least total time over every split of ``c``'s photos into sorties within ``budget``."""
    return min(
        sum(c[i, j] for i, j in s)
        for s in _splits(c.shape[0])
        if all(c[i, j] <= budget for i, j in s)
    )


def test_dp_split_is_optimal_against_brute_force():
    rng = np.random.default_rng(13)
    model = FlightModel(cruise=3.0, hold_s=2.0)
    checked = 0
    for _ in range(40):
        n = int(rng.integers(1, 9))
        t = _random_order(rng, n)
        d = np.linalg.norm(t.photos, axis=1)
        c = segment_costs(t, model, d, d)
        budget = float(rng.uniform(np.max(np.diag(c)), np.max(np.diag(c)) * 3))
        best = _brute(c, budget)
        segs = split_order(c, budget)
        assert [i for i, _ in segs] == sorted(i for i, _ in segs)
        assert sum(j - i + 1 for i, j in segs) == n
        assert all(c[i, j] <= budget for i, j in segs)
        assert sum(c[i, j] for i, j in segs) == pytest.approx(best)
        # K = 2 drones: the longest part as short as any brute-force cut allows
        if n >= 2:
            parts = partition(c, budget, 2)
            got = max(sum(c[i, j] for i, j in p) for p in parts)

            want = min(
                max(_brute(c[:k, :k], budget), _brute(c[k:, k:], budget)) for k in range(1, n)
            )
            assert got == pytest.approx(want)
            assert sorted(p for part in parts for i, j in part for p in range(i, j + 1)) == list(
                range(n)
            )
        checked += 1
    assert checked == 40


def test_sorties_fit_the_endurance_and_cost_little_more(line_map, tmp_path: Path):
    rd = line_route()
    cfg = SortieConfig(endurance_min=1.0, reserve=0.25, model=FlightModel(3.0, hold_s=1.0))
    plan = plan_sorties(rd, LAUNCH, cfg, MapRouter(line_map, rd.params))
    doc = plan.to_json()
    assert len(plan.sorties) >= 3  # the single tour takes 100 s, each sortie <= 45 s
    assert plan.single_time_s > 2 * cfg.budget_s
    for s in plan.sorties:
        assert s.time_s <= cfg.budget_s + 1e-6
        assert s.battery is not None and s.battery <= 0.75 + 1e-9
        kinds = [w["kind"] for w in s.route["waypoints"]]
        assert kinds[0] == "takeoff" and kinds[-1] == "land"
        assert s.route["waypoints"][0]["position"] == list(TAKEOFF)
        assert s.route["waypoints"][-1]["position"] == list(TAKEOFF)
    served = sorted(p for s in plan.sorties for p in s.photos)
    assert served == list(range(20))  # every photo once
    assert doc["total_length_m"] <= 1.10 * doc["split_reference_length_m"]
    assert doc["total_length_m"] >= plan.single_flown_m  # returns are never free

    files = write_sorties(plan, rd, MissionConfig(), tmp_path)
    assert [p.name for p in files] == [f"mission_{k}.plan" for k in range(1, len(files) + 1)]
    flown: list[list[float]] = []
    for p, s in zip(files, plan.sorties, strict=True):
        pts = [q for q in mission_points(read_mission(p)) if q.kind == "photo"]
        assert len(pts) == len(s.photos)
        flown += points_to_map(pts, rd.home).round(2).tolist()
    want = rd.positions[rd.photo_indices].round(2).tolist()
    assert sorted(map(tuple, flown)) == sorted(map(tuple, want))  # each photo once, in place

    from tests.mission.test_clients import vehicle

    with vehicle(12) as mr:  # PX4
        for p in files:
            data = mr.import_qgroundcontrol_mission(str(p))
            assert len(data.mission_items) > 0


def test_two_drones_on_a_line_halve_the_longest_flight(line_map, tmp_path: Path):
    rd = line_route()
    cfg = SortieConfig(endurance_min=None, drones=2, model=FlightModel(3.0, hold_s=1.0))
    plan = plan_sorties(rd, LAUNCH, cfg, MapRouter(line_map, rd.params))
    doc = plan.to_json()
    assert len(plan.drones) == 2 and all(len(d) == 1 for d in plan.drones)
    assert doc["longest_drone_s"] <= 0.6 * doc["single_tour_time_s"]
    longest_m = max(s.flown_m for s in plan.sorties)
    assert longest_m <= 0.6 * plan.single_flown_m
    a, b = (set(d[0].photos) for d in plan.drones)
    assert not a & b and len(a | b) == 20
    files = write_sorties(plan, rd, MissionConfig(), tmp_path)
    assert sorted(p.name for p in files) == ["mission_d1_s1.plan", "mission_d2_s1.plan"]


def test_each_drone_takes_off_from_its_own_home(line_map, tmp_path: Path):
    from gatsbi_cli.geo import GeoHome
    from gatsbi_cli.mission.reader import read_mission
    from gatsbi_cli.mission.sorties import with_launches

    rd = line_route()
    geo = GeoHome(HOME["lat"], HOME["lon"], HOME["alt"], p_map=LAUNCH)
    far = (40.0, 4.0, 0.3)  # drone 2 stands at the far end of the line
    homes = tuple(tuple(r) for r in geo.map_to_geodetic(np.array([LAUNCH, far])).tolist())
    base = SortieConfig(drones=2, model=FlightModel(3.0, hold_s=1.0), homes=homes)
    cfg = with_launches(base, geo)
    assert np.allclose(cfg.launches, [LAUNCH, far], atol=1e-6)
    plan = plan_sorties(rd, LAUNCH, cfg, MapRouter(line_map, rd.params))
    d1, d2 = (d[0] for d in plan.drones)
    assert not set(d1.photos) & set(d2.photos) and len(d1.photos) + len(d2.photos) == 20
    for s, lp in ((d1, LAUNCH), (d2, far)):
        wps = s.route["waypoints"]
        assert np.allclose(wps[0]["position"][:2], lp[:2]) and np.allclose(
            wps[-1]["position"][:2], lp[:2]
        )
    files = write_sorties(plan, rd, MissionConfig(), tmp_path)
    h1, h2 = (read_mission(p).home for p in files)
    assert h1 is not None and h2 is not None and abs(h2[1] - h1[1]) * 78000 > 15  # ~18 m east
    with pytest.raises(UsageError, match="3 --home values for --drones 2"):
        SortieConfig(drones=2, homes=homes + homes[:1]).check()


def test_endurance_too_short_is_a_usage_error():
    rd = line_route()
    cfg = SortieConfig(endurance_min=0.1, reserve=0.25)
    with pytest.raises(UsageError, match="alone needs"):
        plan_sorties(rd, LAUNCH, cfg, MapRouter(None, rd.params))


def _write_scene(tmp_path: Path) -> tuple[Path, Path]:
    rd = line_route()
    body = rd.to_json()
    doc = {"format": "gatsbi-route", "version": 1, **body}
    rf = tmp_path / "site.route"
    rf.write_text(json.dumps(doc))
    box_map(size=(44.0, 8.0, 8.0)).save(tmp_path / "site.gmap")
    return rf, tmp_path / "site.gmap"


def test_cli_sorties_and_errors(tmp_path: Path):
    rf, gm = _write_scene(tmp_path)
    before = sorted(p.name for p in tmp_path.iterdir())
    out = tmp_path / "mission.plan"
    code, so, err = run_cli(["export-mission", str(rf), "--endurance", "0.1", "-o", str(out)])
    assert code == 2 and err.count("error:") == 1 and "alone needs" in err, err
    assert "Traceback" not in err and so == ""
    code, _, err = run_cli(["export-mission", str(rf), "--drones", "2", "-o", "-"])
    assert code == 2 and "-o NAME.plan" in err
    code, _, err = run_cli(["export-mission", str(rf), "--reserve", "10%", "-o", str(out)])
    assert code == 2 and "--reserve needs --endurance" in err
    assert sorted(p.name for p in tmp_path.iterdir()) == before  # nothing written

    code, so, err = run_cli(
        ["export-mission", str(rf), "--endurance", "1", "--drones", "2", "-o", str(out), "--json"]
    )
    assert code == 0, err
    doc = json.loads(so)
    assert doc["config"]["drones"] == 2 and doc["count"] >= 2
    for s in doc["sorties"]:
        assert s["estimated_time_s"] <= 45.0 + 1e-6
        assert (tmp_path / s["file"]).is_file() and s["file"].startswith("mission_d")
    assert not out.exists()  # -o names the sortie files only


def test_run_refuses_bad_sortie_options_before_any_work(tmp_path: Path):
    log = tmp_path / "x.mcap"
    log.write_bytes(b"")
    for args, what in (
        (["--reserve", "10%"], "--reserve needs --endurance"),
        (["--drones", "0"], "--drones 0"),
        (["--endurance", "-3"], "--endurance -3"),
    ):
        code, _, err = run_cli(["run", str(log), "-o", str(tmp_path / "o"), *args])
        assert code == 2 and what in err and err.count("error:") == 1, err
    assert not (tmp_path / "o").exists()


def test_lost_photos_fall_back_to_the_tour_order_on_the_routes_legs(line_map, monkeypatch):
    import gatsbi_cli.motion as motion
    from gatsbi_cli.errors import RouteError

    real = motion.route_tour

    def only_single_legs(sm, plan, tour, cfg=None, progress=None):  # a planner that gives up
        if plan.instance.n > 2:
            raise RouteError("no collision-free leg found")
        return real(sm, plan, tour, cfg, progress)

    monkeypatch.setattr(motion, "route_tour", only_single_legs)
    rd = line_route()
    cfg = SortieConfig(endurance_min=1.0, model=FlightModel(3.0, hold_s=1.0))
    plan = plan_sorties(rd, LAUNCH, cfg, MapRouter(line_map, rd.params, keep_out=[]))
    assert {s.how for s in plan.sorties} == {"tour order"}
    for s in plan.sorties:
        assert s.photos == sorted(s.photos) and s.time_s <= cfg.budget_s + 1e-6
        w = s.route["waypoints"]
        assert w[0]["kind"] == "takeoff" and w[-1]["kind"] == "land"
        assert sum(x["kind"] == "photo" for x in w) == len(s.photos)
    assert sorted(p for s in plan.sorties for p in s.photos) == list(range(20))

"""The online receding-horizon loop (``gatsbi simulate``) on a tiny world: a 12 m deck whose +x
half a wall hides from the start."""

from __future__ import annotations

import dataclasses
import json
import math
from pathlib import Path

import numpy as np
import pytest

from gatsbi_cli.errors import SimError
from gatsbi_cli.sim import LidarConfig, World
from gatsbi_cli.sim.mesh import MeshBuilder
from gatsbi_cli.sim.online import (
    OnlineConfig,
    OnlineLoop,
    OnlineResult,
    simulate_online,
    write_outputs,
)
from gatsbi_cli.sim.online_types import pack_keys, unpack_keys
from tests.conftest import run_gatsbi

START = (-4.0, -13.0, 7.0)


def hidden_world() -> World:
    """Deck x -6..6, y -2..2, z 6.4..7 on two abutments; a wall (x -2.5..14, y -7.5..-7, 11 m high)
    between the start and the deck's +x half; flat ground at z 0."""
    m = MeshBuilder()
    m.box((-6, -2, 6.4), (6, 2, 7.0), 1)
    m.box((-6, -2, 0), (-5, 2, 6.4), 1)
    m.box((5, -2, 0), (6, 2, 6.4), 1)
    m.box((-2.5, -7.5, 0), (14, -7, 11), 0)
    m.add(
        np.array([[-25, -25, 0], [25, -25, 0], [25, 25, 0], [-25, 25, 0]], float),
        np.array([[0, 1, 2], [0, 2, 3]]),
        2,
    )
    v, t, lab = m.arrays()
    return World(v, t, lab, {"kind": "hidden"})


def tiny_cfg(**kw: object) -> OnlineConfig:
    base: dict[str, object] = dict(
        start=START,
        rpt=30.0,
        max_candidates=4,
        budget_s=400.0,
        view_max=6.0,
        site_margin=3.0,
        hover_turn_s=6.0,
        miss_range=10.0,
        lidar=LidarConfig(azimuth_step_deg=1.2),
    )
    base.update(kw)
    return OnlineConfig(**base)  # type: ignore[arg-type]


@pytest.fixture(scope="module")
def world() -> World:
    return hidden_world()


@pytest.fixture(scope="module")
def gatsbi_run(world: World) -> OnlineResult:
    return simulate_online(world, tiny_cfg(budget_s=1200.0))


@pytest.fixture(scope="module")
def takeoff(world: World) -> OnlineLoop:
    """The loop after its take-off scan (no round flown)."""
    loop = OnlineLoop(world, tiny_cfg(hover_turn_s=2.0))
    loop.take_off()
    return loop


def test_the_start_sees_none_of_the_hidden_half(takeoff: OnlineLoop) -> None:
    """The world is right: after the take-off scan the map holds only the deck's -x half."""
    x = (takeoff.first_keys[:, 0] + 0.5) * 0.5
    assert len(x) > 20 and x.max() < 0.0 and x.min() < -5.0


def test_a_photo_counts_what_it_saw_in_the_map_the_round_was_planned_on(
    takeoff: OnlineLoop,
) -> None:
    """A photo of the deck's -y side from 4 m inspects its voxels; when the round's later sweeps
    put an occupied slab between camera and deck, judging on the new map alone loses them, and
    ``before=`` (the planning map) keeps them."""
    from gatsbi_cli.sim.online import Photo
    from gatsbi_cli.sim.online_map import mark_photos
    from gatsbi_cli.sitemap import CLASS_OBSTACLE

    sm, cfg = takeoff.sm, takeoff.cfg
    ph = [Photo(0.0, np.array([-4.0, -6.0, 6.7]), math.pi / 2, 0.0, None, 0)]
    seen = mark_photos(sm, ph, cfg)
    assert len(seen) >= 10
    y = unpack_keys(seen)[:, 1]
    assert np.isin(y, [-5, -4]).all()  # the deck's -y side (y = -2 m) and no other part
    # an occupied slab at y -4 m across the view (existing free voxels there turn occupied)
    gx, gz = np.meshgrid(np.arange(-20, 8), np.arange(8, 20), indexing="ij")
    slab = np.column_stack([gx.ravel(), np.full(gx.size, -8), gz.ravel()]).astype(np.int32)
    keep = ~np.isin(pack_keys(sm.keys), pack_keys(slab))
    assert sm.classes is not None
    blocked = dataclasses.replace(
        sm,
        keys=np.vstack([sm.keys[keep], slab]),
        logodds=np.concatenate([sm.logodds[keep], np.full(len(slab), 3.0, np.float32)]),
        classes=np.concatenate([sm.classes[keep], np.full(len(slab), CLASS_OBSTACLE, np.int8)]),
    )
    assert len(mark_photos(blocked, ph, cfg)) == 0
    both = mark_photos(blocked, ph, cfg, before=sm)
    assert np.array_equal(np.sort(both), np.sort(seen))


def test_hidden_half_is_inspected_only_after_replanning(gatsbi_run: OnlineResult) -> None:
    r = gatsbi_run
    x_of = lambda k: (np.asarray(k)[:, 0] + 0.5) * 0.5  # noqa: E731
    # what round 0 planned over: the map after the hover holds none of the hidden far end
    assert (x_of(r.first_plan_bridge_keys) > 4.0).sum() == 0
    far = x_of(r.inspected_keys) > 4.0
    assert far.sum() > 0, "the hidden +x end was never inspected"
    assert (r.inspected_round[far] >= 1).all()
    assert (r.inspected_round == 0).any()
    assert len(r.rounds) >= 2
    assert r.inspected_fraction >= 0.98
    # measured 2026-12-23: 100 % (1350 of 1350), nothing inspectable left after 706 s, the last
    # 18 voxels (an abutment's faces the way home mapped) after flying back to look again;
    # closest approach 2.02 m (36 s wall); a planning failure is no normal end
    assert r.stop_reason.split(";")[0] in (
        "nothing inspectable left",
        "flight budget used",
        "no progress for two rounds",
    )
    assert r.legs_below_1m == 0 and r.min_true_clearance_m >= 1.0
    assert r.map_unfree_samples == 0
    if r.stop_reason.startswith("nothing inspectable left"):  # it looked once more from home
        assert any("look again" in x.note for x in r.rounds)


def test_flown_plan_holds_every_photo(
    gatsbi_run: OnlineResult, world: World, tmp_path: Path
) -> None:
    from gatsbi_cli.mission import read_mission

    write_outputs(gatsbi_run, world, str(tmp_path))
    plan = read_mission(tmp_path / "flown.plan")
    shots = [it for it in plan.items if it.command == 2000]  # MAV_CMD_IMAGE_START_CAPTURE
    assert len(shots) == len(gatsbi_run.photos) > 0


def test_start_refusals(world: World) -> None:
    with pytest.raises(SimError, match="inside or touching"):
        simulate_online(world, tiny_cfg(start=(0.0, 0.0, 6.7)))
    with pytest.raises(SimError, match="no bridge in view"):
        simulate_online(world, tiny_cfg(start=(20.0, -20.0, 7.0), hover_turn_s=1.0))


@pytest.fixture(scope="module")
def short_run(world: World) -> OnlineResult:
    """Take-off, the hover turn, the budget is used up, land: the cheap part of the loop."""
    return simulate_online(world, tiny_cfg(budget_s=1.0))


def test_same_seed_same_flight(world: World, short_run: OnlineResult) -> None:
    b = simulate_online(world, tiny_cfg(budget_s=1.0))
    a = short_run
    assert a.stop_reason.startswith("flight budget used")
    assert np.array_equal(a.p, b.p) and np.array_equal(a.yaw, b.yaw)
    assert len(a.scans) == len(b.scans) > 10
    assert all(
        np.array_equal(x.points_lidar, y.points_lidar, equal_nan=True)
        for x, y in zip(a.scans, b.scans, strict=True)
    )
    c = simulate_online(world, tiny_cfg(budget_s=1.0, seed=1))
    assert not all(
        np.array_equal(x.points_lidar, y.points_lidar, equal_nan=True)
        for x, y in zip(a.scans, c.scans, strict=True)
    )


def test_flight_log_reads_back(short_run: OnlineResult, world: World, tmp_path: Path) -> None:
    gatsbi_run = short_run
    files = write_outputs(gatsbi_run, world, str(tmp_path))
    names = {Path(f).name for f in files}
    assert {"flight.mcap", "rounds.csv", "inspection.png", "exploration.png"} <= names
    assert "flown.plan" not in names  # no photo in this short flight: no mission to write
    info = run_gatsbi(["info", str(tmp_path / "flight.mcap"), "--json"])
    assert info.returncode == 0, info.stderr
    doc = json.loads(info.stdout)
    topics = {t["name"]: t["count"] for t in doc["topics"]}
    assert topics["/lidar/points"] == len(gatsbi_run.scans)
    out = tmp_path / "re.gmap"
    mp = run_gatsbi(
        [
            "map",
            str(tmp_path / "flight.mcap"),
            "--bridge-label-field",
            "label",
            "--bridge-label",
            "1",
            "-o",
            str(out),
        ]
    )
    assert mp.returncode == 0, mp.stderr
    from gatsbi_cli.sitemap import SiteMap

    sm = SiteMap.load(out)
    assert sm.bridge_occupied.sum() > 0


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (["--bridge", "arch", "--mesh", "x.ply"], "give exactly one of"),
        (["--bridge", "arch", "--max-incidence", "95"], "--max-incidence 95"),
        (["--bridge", "arch", "--rpt", "0"], "--rpt 0"),
    ],
)
def test_simulate_refuses_bad_usage(tmp_path: Path, args: list[str], message: str) -> None:
    out = tmp_path / "o"
    r = run_gatsbi(["simulate", *args, "-o", str(out)])
    assert r.returncode == 2, r.stderr
    assert r.stderr.count("\n") == 1 and r.stderr.startswith("error: ") and message in r.stderr
    assert not out.exists()


def test_every_voxel_a_return_fell_in_is_an_obstacle_for_the_routes(takeoff: OnlineLoop) -> None:
    from gatsbi_cli.sim.online_map import _sticky

    hits = np.unique(np.concatenate(takeoff.mapper.hit_parts))
    sm = takeoff.mapper.obstacle_map(takeoff.sm)
    occ = set(pack_keys(sm.keys[sm.occupied]).tolist())
    assert len(hits) > 100 and set(hits.tolist()) <= occ
    assert np.array_equal(sm.keys, takeoff.sm.keys)  # the same voxels, only raised
    # the rule itself: raised to the threshold, never lowered, other voxels untouched
    keys = np.array([[0, 0, 0], [1, 0, 0], [2, 0, 0]], dtype=np.int32)
    lo = np.array([-2.0, 3.0, -1.0], dtype=np.float32)
    out = _sticky(keys, lo, np.sort(pack_keys(keys[:2])), 0.0)
    assert out.tolist() == [0.0, 3.0, -1.0] and lo.tolist() == [-2.0, 3.0, -1.0]


def test_rays_that_returned_nothing_mark_no_voxel_occupied(takeoff: OnlineLoop) -> None:
    """The take-off's sky rays are cleared to ``miss_range`` without an end point: every occupied
    voxel of the map holds true geometry (its centre within its half-diagonal plus the LiDAR's
    noise of the mesh), and the cleared rays did reach the sky above the drone."""
    keys, lo = takeoff.mapper.env.to_arrays()
    res = takeoff.cfg.res
    centres = (keys.astype(np.float64) + 0.5) * res
    occ = centres[lo > 0]
    assert len(occ) > 100
    assert takeoff.world.distance(occ).max() < res * math.sqrt(3) / 2 + 0.1
    assert (centres[lo < 0][:, 2] > START[2] + 0.8 * takeoff.cfg.miss_range).any()


def test_the_reports_true_surface_figures_are_those_of_the_written_flown_plan(
    world: World, tmp_path: Path
) -> None:
    """One round's photos, written to ``flown.plan``: the report's true-surface and crack figures
    equal an independent re-count from the folder's own files (the plan read back, the saved
    map and world), not the flight's photo records."""
    from gatsbi_cli.mission.score import mission_photos, world_geo
    from gatsbi_cli.sim.online_score import crack_study_surface
    from gatsbi_cli.sitemap import SiteMap

    r = simulate_online(world, tiny_cfg(budget_s=25.0))
    assert len(r.photos) >= 5
    write_outputs(r, world, str(tmp_path), score_truth=True)
    s = json.loads((tmp_path / "report.json").read_text())["summary"]
    assert s["scored_from"] == "flown.plan"
    w = World.load(tmp_path / "world.npz")
    geo = world_geo(w)
    assert geo is not None
    ph = mission_photos(tmp_path / "flown.plan", geo)
    assert len(ph.position) == len(r.photos)
    c = crack_study_surface(w, ph, 0.5, sm=SiteMap.load(tmp_path / "site.gmap"))
    assert 0.05 < s["true_surface_seen_fraction"] == c["seen_surface_fraction"] < 1.0
    assert s["cracks_found_mean"] == c["found_mean"]
    assert s["true_safe_surface_seen_fraction"] == c["inspectable_seen_fraction"]
    assert s["cracks_found_safe_mean"] == c["inspectable_found_mean"]
    assert 0 < s["final_bridge_voxels_inspected"] <= s["final_bridge_voxels"]


def test_simulate_writes_each_rounds_plan_tour_route_and_map(world: World, tmp_path: Path) -> None:
    """Through the command: ``rounds/r000/`` holds the round's plan, tour, route and (with
    ``--round-maps``) map, and ``gatsbi route`` re-routes that tour on that map."""
    wf = tmp_path / "hidden.npz"
    world.save(wf)
    out = tmp_path / "sim"
    args = ["simulate", "--world", str(wf), "--start", "-4,-13,7", "--budget-min", "0.5"]
    r = run_gatsbi([*args, "--view", "2:6", "--rpt", "30", "--round-maps", "-o", str(out)])
    assert r.returncode == 0, r.stderr
    r0 = out / "rounds" / "r000"
    names = {p.name for p in r0.iterdir()}
    assert names == {"site.gtsp", "site.gtsp.json", "tour.txt", "site.route", "site.gmap"}
    assert not (out / ".rounds.partial").exists()
    assert "rounds/" in json.loads((out / "report.json").read_text())["files"]
    rr = run_gatsbi(
        [
            "route",
            str(r0 / "tour.txt"),
            "--map",
            str(r0 / "site.gmap"),
            "-o",
            str(tmp_path / "re.route"),
        ]
    )
    assert rr.returncode == 0, rr.stderr
    re_route = json.loads((tmp_path / "re.route").read_text())
    assert sum(w["kind"] == "photo" for w in re_route["waypoints"]) > 0

"""``gatsbi run`` on a small simulated bridge: every artifact, real clients, simulated coverage."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import pytest

from tests.conftest import run_cli
from tests.pipeline.small_bridge import small_flight


@pytest.fixture(scope="module")
def sim_run(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Any]:
    """Simulate a small box-girder bridge, run the whole pipeline on its log once."""
    d = tmp_path_factory.mktemp("run")
    world = small_flight(d)
    out = d / "out"
    args = [
        "run",
        str(d / "small.mcap"),
        "--bridge-label-field",
        "label",
        "--bridge-label",
        "1",
        "--inspect-res",
        "2",
        "--truth",
        str(d / "truth.npz"),
        "--drones",
        "2",
        "-o",
        str(out),
    ]
    code, stdout, stderr = run_cli(args)
    return {"dir": d, "out": out, "code": code, "stdout": stdout, "stderr": stderr, "world": world}


def test_run_writes_every_artifact(sim_run: dict[str, Any]) -> None:
    assert sim_run["code"] == 0, sim_run["stderr"][-3000:]
    out: Path = sim_run["out"]
    for name in (
        "site.gmap",
        "site.gtsp",
        "site.gtsp.json",
        "site.tour",
        "site.route",
        "mission.plan",
        "mission.waypoints",
        "mission.kml",
        "mission.geojson",
        "mission.csv",
        "report.json",
        "params.json",
        "top.png",
        "side.png",
    ):
        assert (out / name).is_file(), name
    params = json.loads((out / "params.json").read_text())
    assert (
        params["view"]["inspect_res"] == 2.0
        and params["route"]["clearance"] == 1.5
        and params["map"]["bridge_label_field"] == "label"
    )
    rep = json.loads((out / "report.json").read_text())
    assert set(rep["stages_s"]) >= {
        "map",
        "segment",
        "plan",
        "solve",
        "route",
        "export",
        "coverage",
    }
    assert "photos" in sim_run["stdout"] and "surface coverage (true mesh)" in sim_run["stdout"]


def test_mission_matches_route_and_loads_in_mavsdk(sim_run: dict[str, Any]) -> None:
    assert sim_run["code"] == 0
    out: Path = sim_run["out"]
    from gatsbi_cli.mission import load_route, mission_points, read_mission

    rd = load_route(out / "site.route")
    mf = read_mission(out / "mission.plan")
    pts = mission_points(mf)
    assert sum(p.kind == "photo" for p in pts) == len(rd.photo_indices) > 0
    rep = json.loads((out / "report.json").read_text())
    assert rep["route"]["photos"] == len(rd.photo_indices)
    from tests.mission.test_clients import vehicle

    with vehicle(12) as mr:
        data = mr.import_qgroundcontrol_mission(str(out / "mission.plan"))
    assert [it.command for it in data.mission_items] == mf.commands


def test_simulated_coverage_and_clearance(sim_run: dict[str, Any]) -> None:
    """The written mission's photos, through the plan's camera at 2-10 m and incidence under
    60 deg, see >= 90 % of the inspectable true surface, and no leg comes within 1 m of it."""
    assert sim_run["code"] == 0
    cov = json.loads((sim_run["out"] / "report.json").read_text())["coverage"]
    t = cov["truth"]
    assert sum(t["area_m2"]["inspectable"].values()) > 20
    assert t["fraction"] >= 0.9, t
    assert cov["map"]["fraction"] >= 0.9, cov["map"]
    assert t["min_clearance_m"] >= 1.0 and t["legs_under_1m"] == 0, t


def test_report_coverage_equals_a_recount_from_the_plan_file(sim_run: dict[str, Any]) -> None:
    """Re-count the seen true surface from mission.plan alone (JSON items, own camera maths,
    open3d rays) and compare with the report's figure."""
    import math

    import numpy as np
    import open3d as o3d
    import pymap3d

    from gatsbi_cli.mission.coverage import sample_surface

    assert sim_run["code"] == 0
    out: Path = sim_run["out"]
    world = sim_run["world"]
    doc = json.loads((out / "mission.plan").read_text())
    if "home" in world.meta:
        lat0, lon0, alt0 = world.meta["home"]
        hp = np.asarray(world.meta.get("home_p_map", [0, 0, 0]), dtype=float)
    else:  # the planned home is the WGS84 of the launch point (the plan's take-off ground)
        lat0, lon0, alt0 = doc["mission"]["plannedHomePosition"]
        side = json.loads((out / "site.gtsp.json").read_text())
        hp = np.asarray(side["takeoff_ground"], dtype=float)
    items = doc["mission"]["items"]
    photos = []
    pitch = None
    last = None
    for it in items:
        c = it["command"]
        if c in (205, 1000):  # DO_MOUNT_CONTROL / DO_GIMBAL_MANAGER_PITCHYAW: pitch first
            pitch = it["params"][0]
        elif c == 16:  # NAV_WAYPOINT
            last = it
        elif c in (2000, 203) and last is not None:
            lat, lon, alt = last["params"][4:7]
            rel = it["frame"] == 3 or last["frame"] == 3
            h = alt + doc["mission"]["plannedHomePosition"][2] if rel else alt
            e, n, u = pymap3d.geodetic2enu(lat, lon, h, lat0, lon0, alt0)
            yaw = math.radians(90.0 - last["params"][3])
            photos.append((np.array([e, n, u]) + hp, yaw, float(pitch)))
    rep = json.loads((out / "report.json").read_text())["coverage"]["truth"]
    assert len(photos) == rep["photos"] > 0
    tri = world.triangles[world.labels == 1]
    pts, nrm = sample_surface(world.vertices, tri, rep["spacing_m"], 0)
    scene = o3d.t.geometry.RaycastingScene()
    scene.add_triangles(
        o3d.core.Tensor(world.vertices.astype(np.float32)),
        o3d.core.Tensor(world.triangles.astype(np.uint32)),
    )
    hf, vf = rep["judge"]["fov_deg"]
    near, far = rep["judge"]["band_m"]
    seen = np.zeros(len(pts), dtype=bool)
    for p, yaw, pit in photos:
        t = math.radians(pit)
        f = np.array([math.cos(t) * math.cos(yaw), math.cos(t) * math.sin(yaw), math.sin(t)])
        r = np.array([math.sin(yaw), -math.cos(yaw), 0.0])
        u = np.cross(r, f)
        v = pts - p
        d = np.linalg.norm(v, axis=1)
        z = v @ f
        ok = (d >= near) & (d <= far) & (z > 0)
        ok &= (np.abs(v @ r) <= math.tan(math.radians(hf / 2)) * z) & (
            np.abs(v @ u) <= math.tan(math.radians(vf / 2)) * z
        )
        ok &= (
            -(nrm * v).sum(axis=1) >= math.cos(math.radians(rep["judge"]["max_incidence_deg"])) * d
        )
        idx = np.flatnonzero(ok & ~seen)
        if len(idx) == 0:
            continue
        rays = np.hstack([np.tile(p, (len(idx), 1)), v[idx] / d[idx, None]]).astype(np.float32)
        hit = scene.cast_rays(o3d.core.Tensor(rays))["t_hit"].numpy()
        seen[idx[hit >= d[idx] - 0.03]] = True
    assert seen.mean() == pytest.approx(rep["fraction_of_all_surface"], abs=1e-4)


def test_report_rerenders_twice(sim_run: dict[str, Any]) -> None:
    """A re-render rewrites view.html with the pictures: the next 'gatsbi report' accepts the
    folder (view.html used to be stamped in run.json, so the second re-render called the folder
    a mix of runs)."""
    assert sim_run["code"] == 0
    out: Path = sim_run["out"]
    for _ in range(2):
        code, _stdout, stderr = run_cli(["report", str(out)])
        assert code == 0, stderr
    assert "view.html" not in json.loads((out / "run.json").read_text())["files"]


def test_report_rerenders(sim_run: dict[str, Any]) -> None:
    assert sim_run["code"] == 0
    out: Path = sim_run["out"]
    before = json.loads((out / "report.json").read_text())
    (out / "top.png").unlink()
    code, stdout, stderr = run_cli(["report", str(out)])
    assert code == 0, stderr
    after = json.loads((out / "report.json").read_text())
    assert (out / "top.png").is_file()
    assert (
        after["route"] == before["route"]
        and after["coverage"] == before["coverage"]
        and after["stages_s"] == before["stages_s"]
    )


def test_run_errors(tmp_path: Path) -> None:
    code, _, err = run_cli(["run", str(tmp_path / "absent.mcap"), "-o", str(tmp_path / "o")])
    assert code == 1 and "does not exist" in err
    code, _, err = run_cli(["run", "x.mcap", "-o", str(tmp_path / "o"), "--formats", "plan,docx"])
    assert code == 2 and "docx" in err
    assert not (tmp_path / "o").exists()


def test_run_writes_one_mission_per_drone(sim_run: dict[str, Any]) -> None:
    assert sim_run["code"] == 0
    out: Path = sim_run["out"]
    from gatsbi_cli.mission import load_route, mission_points, read_mission

    srt = json.loads((out / "sorties.json").read_text())  # also in report.json until re-rendered
    assert srt["config"]["drones"] == 2 and [s["drone"] for s in srt["sorties"]] == [1, 2]
    photos = [
        sum(p.kind == "photo" for p in mission_points(read_mission(out / s["file"])))
        for s in srt["sorties"]
    ]
    assert photos == [s["photos"] for s in srt["sorties"]]
    assert sum(photos) == len(load_route(out / "site.route").photo_indices)
    run = json.loads((out / "run.json").read_text())
    assert {"mission_d1_s1.plan", "mission_d2_s1.plan", "sorties.json"} <= set(run["files"])
    assert "mission_d2_s1.plan" in sim_run["stdout"]

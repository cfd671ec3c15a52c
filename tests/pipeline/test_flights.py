"""Inspections over several flights: a survey, then a short mission flown in the simulator with
photo events; its scans and photos inserted into the survey's map, the planner skipping what
the photos saw; a flight cut short; refusals of another site and another bridge."""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from tests.conftest import run_cli
from tests.hostile.harness import refused
from tests.pipeline.small_bridge import small_flight

LABELS = ["--bridge-label-field", "label", "--bridge-label", "1"]
#: photo points south of the small bridge (deck side at y = 24.4, deck top 6 m): x, y, z, pitch
SHOTS = [(0.0, 19.5, 5.0, 0.0), (3.0, 19.5, 5.0, -10.0), (6.0, 19.5, 4.0, 10.0)]


def write_mission(path: Path, shots: list[tuple[float, float, float, float]]) -> Path:
    """A QGroundControl plan: take-off, one photo per shot facing north, return to launch."""
    from gatsbi_cli.geo import GeoHome, ellipsoid_to_msl
    from gatsbi_cli.sim.flight import DEFAULT_HOME

    geo = GeoHome(*DEFAULT_HOME, p_map=(0.0, 0.0, 0.3))
    h = geo.map_to_geodetic(np.zeros((1, 3)))[0]
    home_msl = float(ellipsoid_to_msl(h[0], h[1], h[2]))

    def item(cmd: int, frame: int, params: list[float | None]) -> dict[str, Any]:
        return {"type": "SimpleItem", "command": cmd, "frame": frame, "params": params,
                "autoContinue": True}  # fmt: skip

    items = [item(22, 3, [0, 0, 0, None, h[0], h[1], 3.0])]
    for x, y, z, pitch in shots:
        lla = geo.map_to_geodetic(np.array([[x, y, z]]))[0]
        items.append(item(205, 2, [pitch, 0, 0, 0, 0, 0, 2]))
        items.append(item(16, 3, [1.0, 0.5, 0, 0.0, lla[0], lla[1], float(lla[2] - h[2])]))
        items.append(item(2000, 2, [0, 0, 1, 0, 0, 0, 0]))
    items.append(item(20, 2, [0, 0, 0, 0, 0, 0, 0]))
    doc = {
        "fileType": "Plan",
        "version": 1,
        "groundStation": "test",
        "mission": {
            "version": 2,
            "firmwareType": 12,
            "vehicleType": 2,
            "cruiseSpeed": 3,
            "hoverSpeed": 3,
            "items": items,
            "plannedHomePosition": [h[0], h[1], home_msl],
        },  # fmt: skip
        "geoFence": {"version": 2, "polygons": [], "circles": []},
        "rallyPoints": {"version": 2, "points": []},
    }
    path.write_text(json.dumps(doc))
    return path


def fly(d: Path, plan: Path, out: str, *extra: str) -> Path:
    args = ["sim", "--fly-mission", str(plan), "--world", str(d / "truth.npz")]
    args += ["--decimate", "10", "--azimuth-step", "1.0", "-o", str(d / out), *extra]
    code, _, err = run_cli(args)
    assert code == 0, err
    return d / out


@pytest.fixture(scope="module")
def site(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    d = tmp_path_factory.mktemp("flights")
    small_flight(d)
    code, _, err = run_cli(["map", str(d / "small.mcap"), *LABELS, "-o", str(d / "survey.gmap")])
    assert code == 0, err
    plan = write_mission(d / "m.plan", SHOTS)
    full = fly(d, plan, "flight2.mcap")
    cut = fly(d, plan, "cut.mcap", "--duration", "20")
    merged = {}
    for name, log in (("full", full), ("cut", cut)):
        out = d / f"{name}.gmap"
        code, _, err = run_cli(["map", str(log), *LABELS, "--into", str(d / "survey.gmap"),
                                "-o", str(out)])  # fmt: skip
        assert code == 0, err
        merged[f"{name}_map"] = out
    return {"dir": d, "plan": plan, "full": full, "cut": cut, **merged}


def test_mission_flight_logs_one_camera_event_per_photo(site: dict[str, Path]) -> None:
    from gatsbi_cli.logs.photos import read_photos
    from gatsbi_cli.sitemap import SiteMap

    geo = SiteMap.load(site["dir"] / "survey.gmap").home
    ph = read_photos(site["full"], geo)
    assert len(ph) == 3 and ph.source == "camera topic /mavros/camera/image_captured"
    assert np.allclose(ph.position, [s[:3] for s in SHOTS], atol=0.02)
    assert np.allclose(ph.pitch, [s[3] for s in SHOTS], atol=1e-6)
    assert np.allclose(np.cos(ph.yaw - math.pi / 2), 1.0)  # heading 0 deg = north
    # the same photos from the flown poses and the mission's photo points (no photo topic used)
    from gatsbi_cli.logs import open_log
    from gatsbi_cli.logs.photos import _from_flown_mission, _mission_photos, _Poses

    with open_log(site["full"]) as src:
        fm = _from_flown_mission(
            _Poses(src, None, np.zeros(3)), _mission_photos(site["plan"], geo), "m"
        )
    assert len(fm) == 3 and np.allclose(fm.position, ph.position, atol=0.05)
    cut = read_photos(site["cut"], geo)
    assert 0 < len(cut) < 3  # the flight stopped early


def test_map_into_adds_scans_and_photos(site: dict[str, Path]) -> None:
    from gatsbi_cli.flights import _pack
    from gatsbi_cli.sitemap import SiteMap

    survey, full = SiteMap.load(site["dir"] / "survey.gmap"), SiteMap.load(site["full_map"])
    assert [f["flight"] for f in full.flights] == [1, 2]
    assert full.flights[1]["photos"] == 3 and full.flights[1]["frame_shift_m"] == [0.0, 0.0, 0.0]
    assert len(full.photos) == 3 and set(full.photos[:, 0]) == {2.0}
    assert len(full.trajectory) > len(survey.trajectory)
    # every survey voxel is still known; a voxel only the survey saw keeps its log-odds
    have = dict(zip(_pack(full.keys).tolist(), full.logodds.tolist(), strict=True))
    codes = _pack(survey.keys).tolist()
    assert all(c in have for c in codes)
    same = sum(
        math.isclose(have[c], v, abs_tol=1e-6) for c, v in zip(codes, survey.logodds, strict=True)
    )
    assert 0 < same < len(codes)  # flight 2 updated part of the map, not all of it


def _plan(path: Path) -> Any:
    from gatsbi_cli.inspect import plan_viewpoints
    from gatsbi_cli.inspect.view import ViewConfig
    from gatsbi_cli.segment import SegmentConfig, segment_map
    from gatsbi_cli.sitemap import SiteMap

    sm = segment_map(SiteMap.load(path), SegmentConfig())
    return sm, plan_viewpoints(sm, ViewConfig())


def test_next_plan_skips_what_the_photos_saw(site: dict[str, Path]) -> None:
    from gatsbi_cli.inspect.inspected import faces_photographed
    from gatsbi_cli.inspect.surface import bridge_surface, faces_seen

    sm, plan = _plan(site["full_map"])
    _, cut_plan = _plan(site["cut_map"])
    before = sum(plan.counts["photographed_before_area_m2"].values())
    cut_before = sum(cut_plan.counts["photographed_before_area_m2"].values())
    assert 0 < cut_before < before  # a flight cut short photographed less: more is left
    view = plan.view
    surf = bridge_surface(sm, view.far + 2.0)
    done = faces_photographed(sm, surf, view)
    v = plan.meta["vertices"]
    pos = np.asarray(v["position"][1:])
    cam = view.camera
    _, per = faces_seen(surf, pos, np.asarray(v["yaw"][1:]), np.asarray(v["pitch"][1:]),
                        cam.hfov_deg, cam.vfov_deg, view.view_min, view.far, view.max_incidence)  # fmt: skip
    new = [float(surf.area[fs[~done[fs]]].sum()) for fs in per]
    # every vertex (each photo and its alternatives in the same GTSP set) sees unseen surface
    assert len(new) == len(pos) >= plan.counts["photos"] and min(new) > 0.0
    # a later flight's leftovers may be photographed up to the judged incidence (second tier)
    margins = plan.meta["view"]["planning_margins"]
    assert (
        margins["leftovers_max_incidence_deg"] == view.max_incidence > margins["max_incidence_deg"]
    )
    assert 0 <= plan.counts["photos_at_judged_incidence"] <= plan.counts["photos"]
    # the paper model's unit: voxels whose every exposed face the photos saw are V_BI
    from gatsbi_cli.inspect.inspected import mark_inspected_voxels
    from gatsbi_cli.sitemap import CLASS_INSPECTED

    vbi = mark_inspected_voxels(sm, view).class_keys(CLASS_INSPECTED)
    vox = surf.fvox + surf.grid.origin_key
    assert len(vbi) > 0
    for k in vbi[:: max(1, len(vbi) // 50)]:
        assert done[np.all(vox == k, axis=1)].all()


@pytest.fixture(scope="module")
def others(site: dict[str, Path]) -> dict[str, Path]:
    """Short surveys of another bridge: 5 km away, and at the same site (the same home)."""
    from gatsbi_cli.sim import FlightConfig, LidarConfig, make_world, simulate_flight, write_log

    d = site["dir"]
    lid = LidarConfig(azimuth_step_deg=2.0)
    w = make_world("arch", span=12.0, width=4.0, height=6.0, seed=4, obstacles=False,
                   terrain=0.0, offset=(30.0, -20.0, 0.0), ground_margin=20.0)  # fmt: skip
    far = FlightConfig(decimate=10, seed=1, standoff=6.0, lidar=lid, duration=25.0,
                       home=(39.05, -76.9378, 40.0))  # fmt: skip
    write_log(simulate_flight(w, far), d / "far.mcap")
    here = FlightConfig(decimate=10, seed=1, standoff=6.0, lidar=lid, duration=40.0)
    write_log(simulate_flight(w, here), d / "other.mcap")
    prev = d / "prev"  # a run folder made by hand: the survey's map
    prev.mkdir()
    (prev / "site.gmap").write_bytes((d / "survey.gmap").read_bytes())
    prev_other = d / "prev_other"  # the same, of the other bridge
    prev_other.mkdir()
    code, _, err = run_cli(
        ["map", str(d / "other.mcap"), *LABELS, "-o", str(prev_other / "site.gmap")]
    )
    assert code == 0, err
    return {
        "far": d / "far.mcap",
        "other": d / "other.mcap",
        "prev": prev,
        "prev_other": prev_other,
    }


def test_another_site_or_bridge_is_refused(
    site: dict[str, Path], others: dict[str, Path], tmp_path: Path
) -> None:
    survey = site["dir"] / "survey.gmap"
    out = tmp_path / "o.gmap"
    for log, text in (
        (others["far"], "km from the earlier map"),
        (others["other"], "does not match"),
    ):
        refused(["map", log, *LABELS, "--into", survey, "-o", out], 1, text, [log, survey, out])


def test_run_refuses_before_writing(
    site: dict[str, Path], others: dict[str, Path], tmp_path: Path
) -> None:
    prev = others["prev"]
    out = tmp_path / "out2"
    out.mkdir()
    base = ["run", *LABELS, "--previous", prev]
    watch = [prev, out, site["full"], others["far"], others["other"]]
    refused([*base, site["full"], "-o", prev], 2, "is the --previous folder", watch)
    refused([*base, others["other"], "-o", out], 1, "does not match the earlier map", watch)
    refused([*base, others["far"], "-o", out], 1, "km from the earlier map", watch)
    # the earlier run folder is another bridge's (same site, same frame)
    po = others["prev_other"]
    other = ["run", *LABELS, "--previous", po, site["full"], "-o", out]
    refused(other, 1, "does not match the earlier map", [*watch, po])


def _hover_log(d: Path, fmt: str, targets: list[tuple[float, float, float]], images: bool) -> Path:
    """Poses (10 Hz) hovering 4 s at each target facing north, moving 6 s between; with
    ``images`` a CompressedImage in the middle of each hover."""
    from tests.logs.logbuilder import LogSpec, header, pose_msg, quat_yaw, write_log

    t0 = 1_700_000_000.0
    knots = [(0.0, (0.0, 0.0, 0.3))]
    for k, p in enumerate(targets):
        knots += [(10.0 * k + 6.0, p), (10.0 * k + 10.0, p)]
    tk = np.array([k[0] for k in knots])
    pk = np.array([k[1] for k in knots])
    spec = LogSpec()
    q = quat_yaw(math.pi / 2)
    for t in np.arange(0.0, tk[-1] + 1e-9, 0.1):
        p = [float(np.interp(t, tk, pk[:, i])) for i in range(3)]
        spec.add("/pose", "geometry_msgs/msg/PoseStamped", int((t0 + t) * 1e9),
                 lambda ts, t=t, p=p: pose_msg(ts, t0 + t, "map", p, q))  # fmt: skip
    if images:
        for k in range(len(targets)):
            t = t0 + 10.0 * k + 8.0

            def img(ts: Any, t: float = t) -> Any:
                return ts.types["sensor_msgs/msg/CompressedImage"](
                    header=header(ts, t, "camera"), format="jpeg", data=np.zeros(4, np.uint8)
                )

            spec.add(
                "/camera/image/compressed", "sensor_msgs/msg/CompressedImage", int(t * 1e9), img
            )
    return write_log(spec, fmt, d)


def test_photos_from_image_stamps_or_the_flown_mission(
    site: dict[str, Path], tmp_path: Path
) -> None:
    from gatsbi_cli.errors import UsageError
    from gatsbi_cli.geo import GeoHome
    from gatsbi_cli.logs.photos import read_photos
    from gatsbi_cli.sim.flight import DEFAULT_HOME

    geo = GeoHome(*DEFAULT_HOME, p_map=(0.0, 0.0, 0.3))
    pts = [s[:3] for s in SHOTS]
    log = _hover_log(tmp_path / "img", "ros2-mcap", pts, images=True)
    ph = read_photos(log, geo, flown_mission=site["plan"])
    assert ph.source == "image stamps of /camera/image/compressed" and len(ph) == 3
    assert np.allclose(ph.position, pts, atol=1e-6) and np.allclose(ph.pitch, [s[3] for s in SHOTS])
    assert np.allclose(np.cos(ph.yaw - math.pi / 2), 1.0)
    with pytest.raises(UsageError, match="need --flown-mission"):
        read_photos(log, geo)
    # no photo topic: the photo points the poses passed within 1 m (the third one missed by 3 m)
    missed = [*pts[:2], (pts[2][0], pts[2][1] - 3.0, pts[2][2])]
    fm = read_photos(_hover_log(tmp_path / "fm", "ros1", missed, images=False), geo,
                     flown_mission=site["plan"])  # fmt: skip
    assert len(fm) == 2 and fm.skipped == 1 and np.allclose(fm.position, pts[:2], atol=0.02)


def test_repeat_photos_are_those_that_see_nothing_new(site: dict[str, Path]) -> None:
    from gatsbi_cli.flights import repeat_photos
    from gatsbi_cli.mission.score import mission_photos, readback_geo

    sm, plan = _plan(site["dir"] / "survey.gmap")
    launch = (0.0, 0.0, 0.0)  # the test mission's planned home is the map origin
    assert len(sm.photos) == 0 and repeat_photos(sm, plan.meta, site["plan"], launch).size == 0
    # earlier photos exactly where the mission's first photo is read back: only it repeats;
    # all three repeat when all three were taken before
    mp = mission_photos(site["plan"], readback_geo(site["plan"], launch))
    rows = np.zeros((len(mp.position), 8))
    rows[:, 0] = 1
    rows[:, 1] = np.arange(len(rows))
    rows[:, 3:6], rows[:, 6], rows[:, 7] = mp.position, mp.yaw, mp.pitch
    sm.photos = rows[:1]
    assert repeat_photos(sm, plan.meta, site["plan"], launch).tolist() == [0]
    sm.photos = rows
    assert repeat_photos(sm, plan.meta, site["plan"], launch).tolist() == [0, 1, 2]


def test_run_with_an_endurance_too_short_writes_nothing(
    site: dict[str, Path], tmp_path: Path
) -> None:
    out = tmp_path / "new"
    code, _, err = run_cli(
        ["run", str(site["dir"] / "small.mcap"), *LABELS, "--endurance", "0.05", "-o", str(out)]
    )
    assert code == 2 and "raise --endurance" in err.strip().splitlines()[-1], err
    assert "Traceback" not in err and not out.exists()  # not even the folder it would have made

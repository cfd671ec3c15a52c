"""Report and pictures from hand-made artifacts (no upstream stage needed)."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from gatsbi_cli.fileio import write_json_artifact
from gatsbi_cli.geo import GeoHome
from gatsbi_cli.mission.flight_time import FlightModel
from gatsbi_cli.report import build_report, flight_time_s, render_outdir, report_table
from gatsbi_cli.sitemap import CLASS_BRIDGE, CLASS_FREE, CLASS_OBSTACLE, SiteMap
from tests.conftest import run_cli
from tests.mission.routes import HOME, route_body


def small_map() -> SiteMap:
    """A 0.5 m map: ground plane z in [0, 0.5), a bridge slab at z 4..4.5 over x 8..20, free air."""
    res = 0.5
    ground = np.array([[i, j, 0] for i in range(-4, 60) for j in range(-10, 24)], dtype=np.int32)
    slab = np.array([[i, j, 8] for i in range(16, 40) for j in range(0, 8)], dtype=np.int32)
    air = np.array(
        [[i, j, k] for i in range(-4, 60, 2) for j in range(-10, 24, 2) for k in range(2, 20, 3)],
        dtype=np.int32,
    )
    keys = np.vstack([ground, slab, air])
    logodds = np.concatenate(
        [np.full(len(ground) + len(slab), 2.0), np.full(len(air), -2.0)]
    ).astype(np.float32)
    classes = np.concatenate(
        [
            np.full(len(ground), CLASS_OBSTACLE),
            np.full(len(slab), CLASS_BRIDGE),
            np.full(len(air), CLASS_FREE),
        ]
    ).astype(np.int8)
    return SiteMap(
        res,
        keys,
        logodds,
        classes=classes,
        home=GeoHome(HOME["lat"], HOME["lon"], HOME["alt"], p_map=tuple(HOME["p_map"])),
        takeoff=(1.0, -2.0, 0.3),
        source="hand.bag",
        segmented=True,
    )  # type: ignore[arg-type]


def plan_meta() -> dict[str, Any]:
    """Sidecar of 4 inspectable cells (3 photographed by the route) and 2 uninspectable ones."""
    pos = [
        [1.0, -2.0, 2.3],
        [2, 2, 2],
        [6, 0, 4],
        [11.0, -2.0, 4.3],
        [5, 5, 5],
        [6, 6, 6],
        [7, 7, 7],
        [11.0, 8.0, 6.3],
        [8, 8, 8],
        [9, 9, 9],
        [10, 10, 10],
        [11, 11, 11],
        [25.0, 0.0, 9.0],
        [13, 13, 13],
    ]
    cluster = [0, 1, 1, 1, 2, 2, 2, 2, 3, 3, 3, 4, 4, 4]
    return {
        "res": 0.5,
        "view": {
            "view_min": 2.0,
            "view_max": 10.0,
            "cone_deg": 20.0,
            "clearance": 0.5,
            "inspect_res": 1.0,
        },
        "vertices": {"position": pos, "cluster": cluster, "kind": ["start"] + ["view"] * 13},
        "clusters": {
            "center": [
                [1, -2, 2.3],
                [11.5, 3.5, 4.5],
                [16.5, 8.5, 4.5],
                [12.5, 1.5, 4.5],
                [25.5, 0.5, 4.5],
            ],
            "kind": ["start", "cell", "cell", "cell", "cell"],
            "voxels": [0, 8, 8, 8, 8],
        },
        "uninspectable": [
            {"center": [18.5, 1.5, 4.5], "reason": "no_line_of_sight", "voxels": 8},
            {"center": [19.5, 1.5, 4.5], "reason": "no_free_viewpoint", "voxels": 8},
        ],
        "counts": {
            "bridge_voxels": 48,
            "clusters_to_inspect": 6,
            "inspectable": 4,
            "uninspectable": 2,
            "uninspectable_by_reason": {"no_line_of_sight": 1, "no_free_viewpoint": 1},
            "inspectable_voxels": 32,
            "vertices": 14,
            "clusters": 5,
        },
    }


@pytest.fixture()
def outdir(tmp_path: Path) -> Path:
    d = tmp_path / "out"
    d.mkdir()
    small_map().save(d / "site.gmap")
    write_json_artifact(d / "site.gtsp.json", "gatsbi-plan", 1, plan_meta())
    (d / "site.gtsp").write_text("NAME : x\n")
    (d / "site.route").write_text(json.dumps(route_body()))
    (d / "params.json").write_text(json.dumps({"mission": {"speed": 2.0, "hold_s": 2.0}}))
    return d


def test_flight_time_rule() -> None:
    assert flight_time_s(60.0, 2.0, 3, 2.0, 2.0) == pytest.approx((60 + 4) / 2 + 6)


def test_report_figures(outdir: Path) -> None:
    doc = render_outdir(outdir)
    assert doc["map"]["bridge_voxels"] == 24 * 8
    assert doc["plan"]["inspectable"] == 4 and doc["plan"]["uninspectable_by_reason"] == {
        "no_line_of_sight": 1,
        "no_free_viewpoint": 1,
    }
    assert doc["plan"]["viewpoints"] == 13
    r = doc["route"]
    assert (
        r["photos"] == 3
        and r["photographed_inspection_voxels"] == 3
        and r["photographed_fraction"] == 0.75
    )
    pos = np.asarray([w["position"] for w in route_body()["waypoints"]])
    assert r["flown_length_m"] == 70.0  # the route's own summary wins
    f = doc["flight"]
    assert f["speed_m_s"] == 2.0 and f["hold_s"] == 2.0 and f["climb_m"] == pytest.approx(2.0)
    assert f["constant_speed_time_s"] == pytest.approx((70 + 4) / 2 + 3 * 2, abs=0.1)
    photos = [i for i, w in enumerate(route_body()["waypoints"]) if w["kind"] == "photo"]
    stop_go = FlightModel(2.0, hold_s=2.0).flight_s(pos, photos, 2.0)
    assert f["estimated_time_s"] == pytest.approx(stop_go, abs=0.1)
    assert f["accel_m_s2"] == 1.0 and f["climb_speed_m_s"] == 2.0
    assert pos.shape == (7, 3)
    saved = json.loads((outdir / "report.json").read_text())
    assert saved["format"] == "gatsbi-report" and saved["route"]["photos"] == 3
    for name in ("top.png", "side.png"):
        data = (outdir / name).read_bytes()
        assert data[:8] == b"\x89PNG\r\n\x1a\n" and len(data) > 20_000


def test_rerender_keeps_what_only_the_run_computed(outdir: Path) -> None:
    """``gatsbi report`` keeps the run's id, its flights and its sorties (it cannot recompute
    them from the artifacts), and rewrites the rest."""
    render_outdir(outdir, pictures=False)
    path = outdir / "report.json"
    doc = json.loads(path.read_text())
    kept = {
        "run_id": "0123456789ab",
        "flights": {"flights": [{"name": "flight 1", "photos": 12}]},
        "sorties": {"sorties": [{"photos": 5, "length_m": 120.0}]},
    }
    doc.update(kept)
    doc["route"]["photos"] = -1  # a figure the artifacts do give is recomputed
    path.write_text(json.dumps(doc))
    again = render_outdir(outdir, pictures=False)
    saved = json.loads(path.read_text())
    for k, v in kept.items():
        assert again[k] == v and saved[k] == v
    assert saved["route"]["photos"] == 3


def test_pictures_show_states(outdir: Path) -> None:
    """The top view holds green (photographed), orange, red and the faint ground (no grey carpet)."""
    render_outdir(outdir)
    import matplotlib.image as mpimg

    img = mpimg.imread(outdir / "top.png")[:, :, :3]
    flat = (img.reshape(-1, 3) * 255).round().astype(int)

    def has(hex_color: str, tol: int = 12) -> bool:
        c = np.array([int(hex_color[i : i + 2], 16) for i in (1, 3, 5)])
        return bool((np.abs(flat - c).max(axis=1) <= tol).sum() > 30)

    assert (
        has("#2ca02c") and has("#ff7f0e") and has("#d62728") and has("#f3f0ea") and has("#9ecae1")
    )
    assert not has("#9467bd")  # nothing already inspected in this map


def test_report_cli_and_table(outdir: Path) -> None:
    code, out, err = run_cli(["report", str(outdir), "--speed", "4"])
    assert code == 0, err
    assert "photos" in out and "estimated flight time" in out and "at 4 m/s" in out
    assert "no_line_of_sight 1" in out
    code, out, err = run_cli(["report", str(outdir), "--json", "--no-pictures"])
    assert code == 0 and json.loads(out)["flight"]["speed_m_s"] == 2.0


def test_report_errors(tmp_path: Path) -> None:
    code, _, err = run_cli(["report", str(tmp_path)])
    assert code == 1 and "holds none of" in err
    code, _, err = run_cli(["report", str(tmp_path / "absent")])
    assert code == 1 and "is not a folder" in err


def test_build_report_partial() -> None:
    doc = build_report(sm=small_map(), stages={"map": 1.0, "plan": 0.5})
    assert doc["total_s"] == 1.5 and "route" not in doc
    assert "bridge voxels (map)" in report_table(doc)

"""Instance files and sidecar of ``gatsbi plan``, checked with an independent GTSPLIB parser."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest

import gatsbi_cli.inspect.plan as plan_mod
from gatsbi_cli.errors import PlanError
from gatsbi_cli.inspect import ViewConfig, plan_viewpoints, read_plan, write_plan
from gatsbi_cli.sitemap import CLASS_BRIDGE, CLASS_OBSTACLE, SiteMap
from tests.conftest import run_cli, run_gatsbi
from tests.inspect.test_view import make_map


def parse_gtsplib(text: str) -> dict[str, object]:
    """Minimal GTSPLIB reader written from the format description (not gatsbi's reader)."""
    head: dict[str, str] = {}
    lines = [ln.strip() for ln in text.splitlines() if ln.strip()]
    i = 0
    numbers: list[float] = []
    coords: dict[int, list[float]] = {}
    sets: list[list[int]] = []
    while i < len(lines):
        ln = lines[i]
        if ln == "EOF":
            break
        if ln == "EDGE_WEIGHT_SECTION":
            i += 1
            while i < len(lines) and (lines[i][0].isdigit() or lines[i][0] == "-"):
                numbers += [float(t) for t in lines[i].split()]
                i += 1
            continue
        if ln == "NODE_COORD_SECTION":
            i += 1
            while i < len(lines) and lines[i][0].isdigit():
                t = lines[i].split()
                coords[int(t[0])] = [float(v) for v in t[1:]]
                i += 1
            continue
        if ln == "GTSP_SET_SECTION":
            i += 1
            while i < len(lines) and lines[i][0].isdigit():
                t = [int(v) for v in lines[i].split()]
                assert t[-1] == -1 and t[0] == len(sets) + 1
                sets.append(t[1:-1])
                i += 1
            continue
        key, _, val = ln.partition(":")
        head[key.strip()] = val.strip()
        i += 1
    return {"head": head, "numbers": numbers, "coords": coords, "sets": sets}


@pytest.fixture(scope="module")
def bridge_map() -> SiteMap:
    """A 3-voxel beam with a pillar obstacle below, ground under the take-off."""
    occ = {(k, 0, 0): CLASS_BRIDGE for k in (-1, 0, 1)}
    occ |= {(0, 0, -k): CLASS_OBSTACLE for k in range(1, 4)}
    return make_map(occ, takeoff=(4.0, 4.0, -5.0))


def test_instance_parses_and_partitions(bridge_map: SiteMap, tmp_path: Path) -> None:
    plan = plan_viewpoints(
        bridge_map, ViewConfig(model="paper", view_min=2, view_max=5, max_candidates=7)
    )
    out = tmp_path / "site.gtsp"
    write_plan(plan, out)
    doc = parse_gtsplib(out.read_text())
    head = doc["head"]
    assert isinstance(head, dict)
    assert head["TYPE"] == "GTSP" and head["EDGE_WEIGHT_TYPE"] == "EXPLICIT"
    assert head["EDGE_WEIGHT_FORMAT"] == "FULL_MATRIX"
    n, m = int(head["DIMENSION"]), int(head["GTSP_SETS"])
    sets = doc["sets"]
    assert isinstance(sets, list) and len(sets) == m == 4  # start + 3 voxels
    flat = sorted(v for s in sets for v in s)
    assert flat == list(range(1, n + 1))  # every vertex in exactly one set
    assert sets[0] == [1] and all(len(s) == 7 for s in sets[1:])
    mat = np.array(doc["numbers"]).reshape(n, n)
    side = json.loads(Path(str(out) + ".json").read_text())
    assert side["format"] == "gatsbi-plan" and side["version"] == 1
    pos = np.array(side["vertices"]["position"])
    assert pos.shape == (n, 3)
    d_cm = np.linalg.norm(pos[:, None] - pos[None], axis=-1) * 100
    assert np.all(np.abs(mat - d_cm) <= 0.5 + 1e-6)  # nint of centimetres
    assert np.array_equal(mat, mat.T) and np.all(np.diag(mat) == 0)
    # cluster column agrees with the sets; per-cluster targets are the voxel centres
    for k, s in enumerate(sets):
        assert all(side["vertices"]["cluster"][v - 1] == k for v in s)
    assert side["vertices"]["kind"][0] == "start" and side["start_vertex"] == 0
    # the default clearance is 1 m + one 0.5 m voxel (1 m from the real surface)
    assert side["cost_unit"] == "cm" and side["view"]["clearance"] == 1.5
    centers = {tuple(c) for c in side["clusters"]["center"][1:]}
    assert centers == {(-0.25, 0.25, 0.25), (0.25, 0.25, 0.25), (0.75, 0.25, 0.25)}
    for i in range(1, n):
        t = side["vertices"]["target"][i]
        assert t == side["clusters"]["center"][side["vertices"]["cluster"][i]]
        aim = np.array(side["vertices"]["aim"][i]) - pos[i]
        yaw, pitch = side["vertices"]["yaw"][i], math.radians(side["vertices"]["pitch"][i])
        axis = [math.cos(pitch) * math.cos(yaw), math.cos(pitch) * math.sin(yaw), math.sin(pitch)]
        assert np.allclose(axis, aim / np.linalg.norm(aim), atol=1e-5)
        assert side["vertices"]["distance"][i] == pytest.approx(np.linalg.norm(aim), abs=1e-3)
        assert side["vertices"]["face"][i] in ("+x", "-x", "+y", "-y", "+z")
    back = read_plan(out)
    assert back.instance.n == n and back.meta["vertices"] == side["vertices"]
    assert back.counts["inspectable"] == 3
    assert read_plan(str(out) + ".json").instance.n == n  # the sidecar path works too
    view = back.view
    assert (view.view_min, view.view_max, view.max_candidates, view.clearance) == (2, 5, 7, 1.5)


def test_euc3d_above_the_matrix_limit(
    bridge_map: SiteMap, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.setattr(plan_mod, "FULL_MATRIX_MAX", 10)
    plan = plan_viewpoints(
        bridge_map, ViewConfig(model="paper", view_min=2, view_max=5, max_candidates=5)
    )
    out = tmp_path / "big.gtsp"
    write_plan(plan, out)
    doc = parse_gtsplib(out.read_text())
    head = doc["head"]
    assert isinstance(head, dict) and head["EDGE_WEIGHT_TYPE"] == "EUC_3D"
    assert "cm" in head["COMMENT"]
    coords = doc["coords"]
    assert isinstance(coords, dict)
    n = int(head["DIMENSION"])
    side = json.loads(Path(str(out) + ".json").read_text())
    assert side["weight_type"] == "EUC_3D"
    xyz = np.array([coords[i + 1] for i in range(n)])
    assert np.allclose(xyz, np.array(side["vertices"]["position"]) * 100, atol=1e-3)
    assert read_plan(out).instance.cost(0, 1) == int(
        math.floor(np.linalg.norm(xyz[0] - xyz[1]) + 0.5)
    )


def test_read_plan_rejects_mismatched_sidecar(bridge_map: SiteMap, tmp_path: Path) -> None:
    a = plan_viewpoints(
        bridge_map, ViewConfig(model="paper", view_min=2, view_max=5, max_candidates=3)
    )
    b = plan_viewpoints(
        bridge_map, ViewConfig(model="paper", view_min=2, view_max=5, max_candidates=4)
    )
    write_plan(a, tmp_path / "a.gtsp")
    write_plan(b, tmp_path / "b.gtsp")
    (tmp_path / "a.gtsp.json").write_text((tmp_path / "b.gtsp.json").read_text())
    with pytest.raises(PlanError, match="different runs"):
        read_plan(tmp_path / "a.gtsp")
    with pytest.raises(PlanError, match="does not exist"):
        read_plan(tmp_path / "missing.gtsp")


def test_cli_plan_counts_and_files(bridge_map: SiteMap, tmp_path: Path) -> None:
    mp = tmp_path / "site.gmap"
    bridge_map.save(mp)
    out = tmp_path / "o.gtsp"
    code, stdout, stderr = run_cli(
        [
            "plan",
            str(mp),
            "--model",
            "paper",
            "--view",
            "2:5",
            "--cone",
            "10",
            "--max-candidates",
            "4",
            "--inspect-res",
            "0",
            "-o",
            str(out),
            "--json",
        ]
    )
    assert code == 0, stderr
    doc = json.loads(stdout)
    assert doc["bridge_voxels"] == 3 and doc["inspectable"] == 3 and doc["clusters"] == 4
    assert doc["vertices"] == 1 + 3 * 4 and out.is_file() and Path(str(out) + ".json").is_file()
    code, stdout, _ = run_cli(["plan", str(mp), "--view", "2:5", "-o", str(out)])
    assert code == 0 and "inspectable:" in stdout and "photos:" in stdout
    cover = json.loads(Path(str(out) + ".json").read_text())
    assert cover["model"] == "cover" and cover["camera"]["name"] == "DJI Zenmuse H20 wide"
    assert cover["view"]["gimbal_effective"] == [-90.0, 30.0]


def test_cli_bad_options_exit_2_without_output(bridge_map: SiteMap, tmp_path: Path) -> None:
    mp = tmp_path / "site.gmap"
    bridge_map.save(mp)
    out = tmp_path / "never.gtsp"
    for args, msg in [
        (["--view", "10:2"], "MIN must be less than MAX"),
        (["--cone", "-5"], "--cone"),
        (["--cone", "90"], "--cone"),
        (["--gimbal-pitch", "10:-10"], "--gimbal-pitch"),
        (["--keep-out", "1,2,3"], "--keep-out"),
        (["--model", "paper", "--inspect-res", "0.1"], "finer than the map resolution"),
        (["--camera", "zoomy"], "--camera"),
        (["--max-incidence", "95"], "--max-incidence"),
        (["--gsd", "0"], "--gsd"),
        (["--start", "1,2"], "--start"),
        (["--max-candidates", "-1"], "--max-candidates"),
        (["--clearance", "-1"], "--clearance"),
    ]:
        code, _, err = run_cli(["plan", str(mp), *args, "-o", str(out)])
        assert code == 2, (args, err)
        assert msg in err and "Traceback" not in err
    assert not out.exists()
    code, _, err = run_cli(["plan", str(mp), "-o", "-"])
    assert code == 2 and ".json sidecar" in err


def test_cli_unsegmented_and_empty_maps(tmp_path: Path) -> None:
    sm = make_map({(0, 0, 0): CLASS_BRIDGE}, half=3)
    sm.segmented = False
    sm.save(tmp_path / "raw.gmap")
    proc = run_gatsbi(["plan", str(tmp_path / "raw.gmap"), "-o", str(tmp_path / "x.gtsp")])
    assert (
        proc.returncode == 1 and "gatsbi segment" in proc.stderr and "Traceback" not in proc.stderr
    )
    empty = SiteMap(0.5, np.zeros((0, 3), np.int32), np.zeros(0, np.float32), segmented=True)
    empty.save(tmp_path / "empty.gmap")
    code, _, err = run_cli(["plan", str(tmp_path / "empty.gmap"), "-o", str(tmp_path / "x.gtsp")])
    assert code == 1 and "no known voxels" in err
    assert not (tmp_path / "x.gtsp").exists()


def test_cover_photo_limit_is_per_bridge_face(monkeypatch: pytest.MonkeyPatch) -> None:
    """The covering plan's photo limit grows with the bridge's faces: with the fixed floor at 1,
    a per-face allowance of 0 stops the cover at one photo, and a large one gives the cover the
    default limits give this small beam."""
    from gatsbi_cli.inspect import cover

    sm = make_map({(k, 0, 0): CLASS_BRIDGE for k in range(-4, 5)}, takeoff=(4.0, 4.0, -5.0))
    cfg = ViewConfig(view_min=2, view_max=5)

    def photos(floor: int, per_face: float) -> int:
        monkeypatch.setattr(cover, "MAX_PHOTOS", floor)
        monkeypatch.setattr(cover, "PHOTOS_PER_FACE", per_face)
        return int(cover.plan_cover(sm, cfg, "beam").counts["photos"])

    default = photos(5000, 0.125)
    assert default > 1
    assert photos(1, 0.0) == 1
    assert photos(1, 1e6) == default

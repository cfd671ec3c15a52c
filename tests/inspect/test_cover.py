"""Surface model, camera footprints and the covering planner on hand-built maps and meshes.

Facts checked: a flat plate seen by one photo is covered exactly where the frustum says (map
faces and true-mesh samples); an underside is covered only with an upward gimbal; a face behind
another is not covered; ``--model paper`` writes gatsbi 0.1's instance and tour bit for bit;
camera presets and the GSD follow the pinhole formulas.
"""

from __future__ import annotations

import hashlib
import math
from pathlib import Path

import numpy as np
import pytest

from gatsbi_cli.errors import UsageError
from gatsbi_cli.inspect import ViewConfig, plan_viewpoints, write_plan
from gatsbi_cli.inspect.camera import PRESETS, Camera, parse_camera
from gatsbi_cli.inspect.surface import bridge_surface, faces_seen
from gatsbi_cli.sitemap import CLASS_BRIDGE, CLASS_OBSTACLE
from tests.inspect.test_view import RES, make_map

HF, VF = 70.0, 55.0


def in_frustum(p: np.ndarray, yaw: float, pitch: float, pts: np.ndarray) -> np.ndarray:
    """Independent pinhole test: forward/right/up from yaw (ENU) and pitch, no roll."""
    cp, sp = math.cos(math.radians(pitch)), math.sin(math.radians(pitch))
    f = np.array([cp * math.cos(yaw), cp * math.sin(yaw), sp])
    r = np.array([math.sin(yaw), -math.cos(yaw), 0.0])
    u = np.cross(r, f)
    v = pts - p
    z = v @ f
    return (
        (z > 0)
        & (np.abs(v @ r) <= math.tan(math.radians(HF / 2)) * z)
        & (np.abs(v @ u) <= math.tan(math.radians(VF / 2)) * z)
    )


def plate(k: int, n: int = 7) -> dict[tuple[int, int, int], int]:
    return {(i, j, k): CLASS_BRIDGE for i in range(-n, n + 1) for j in range(-n, n + 1)}


def top_faces(surf, k: int) -> np.ndarray:  # type: ignore[no-untyped-def]
    """Indices of the +z faces of the voxels in layer ``k`` (global key)."""
    gk = surf.fvox + surf.grid.origin_key
    return np.flatnonzero((surf.fdir == 4) & (gk[:, 2] == k))


def test_flat_plate_covered_exactly_where_the_frustum_says() -> None:
    sm = make_map(plate(0))
    surf = bridge_surface(sm, 6.0)
    cam = np.array([0.3, -0.4, 4.6])
    yaw, pitch = 0.4, -75.0
    # incidence limit 85: the frustum and the band decide (the estimated normal of the faces
    # next to the plate's rim leans towards the rim, see surface.py)
    seen, per = faces_seen(surf, cam[None], np.array([yaw]), np.array([pitch]), HF, VF, 2, 5, 85)
    tops = top_faces(surf, 0)
    c = surf.center[tops]
    d = np.linalg.norm(c - cam, axis=1)
    want = in_frustum(cam, yaw, pitch, c) & (d >= 2) & (d <= 5)
    assert 10 < want.sum() < len(tops)  # the footprint is a part of the plate
    assert np.array_equal(seen[tops], want)
    assert set(per[0].tolist()) == set(tops[want].tolist())  # nothing but top faces


def test_face_behind_another_is_not_covered() -> None:
    sm = make_map(plate(0) | plate(-6))
    surf = bridge_surface(sm, 6.0)
    cam = np.array([0.3, -0.4, 4.6])
    seen, _ = faces_seen(surf, cam[None], np.array([0.4]), np.array([-80.0]), HF, VF, 2, 10, 60)
    lower = top_faces(surf, -6)
    c = surf.center[lower]
    d = np.linalg.norm(c - cam, axis=1)
    framed = in_frustum(cam, 0.4, -80.0, c) & (d <= 10)
    assert framed.sum() > 10  # the lower plate lies in the frustum and the band...
    assert not seen[lower].any()  # ...but the upper plate hides it
    assert seen[top_faces(surf, 0)].sum() > 10


def test_truth_samples_seen_exactly_where_the_frustum_says() -> None:
    from gatsbi_cli.mission.score import Judge, MissionPhotos, truth_seen
    from gatsbi_cli.sim import World

    # two squares: z = 0 (top, label 1) and z = -3 below it (hidden), 8 m wide
    v = np.array(
        [[-4, -4, 0], [4, -4, 0], [4, 4, 0], [-4, 4, 0]]
        + [[-4, -4, -3], [4, -4, -3], [4, 4, -3], [-4, 4, -3]],
        dtype=np.float64,
    )
    tri = np.array([[0, 1, 2], [0, 2, 3], [4, 5, 6], [4, 6, 7]])
    w = World(v, tri, np.ones(4, dtype=np.uint8))
    rng = np.random.default_rng(4)
    top = np.column_stack([rng.uniform(-4, 4, (3000, 2)), np.zeros(3000)])
    low = top - [0, 0, 3]
    pts = np.vstack([top, low])
    nrm = np.tile([0.0, 0.0, 1.0], (len(pts), 1))
    cam = np.array([0.5, 0.2, 4.0])
    ph = MissionPhotos(cam[None], np.array([1.0]), np.array([-70.0]), cam[None])
    seen = truth_seen(w.scene(), pts, nrm, ph, Judge())
    d = np.linalg.norm(pts - cam, axis=1)
    inc = np.degrees(np.arccos((cam - pts)[:, 2] / d))
    want = in_frustum(cam, 1.0, -70.0, pts) & (d >= 2) & (d <= 10) & (inc <= 60)
    want[3000:] = False  # the lower square is hidden by the upper one
    assert want[:3000].sum() > 300
    assert np.array_equal(seen, want)


def underside_map():  # type: ignore[no-untyped-def]
    """A slab 4 m above a known free gap over the ground, open all round."""
    occ = {(i, j, 6): CLASS_BRIDGE for i in range(-4, 5) for j in range(-4, 5)}
    occ |= {(i, j, -13): CLASS_OBSTACLE for i in range(-13, 14) for j in range(-13, 14)}
    return make_map(occ, takeoff=(5.0, 5.0, -5.5))


@pytest.mark.parametrize("gimbal", [(-90.0, 0.0), (-90.0, 30.0)])
def test_underside_covered_only_with_an_upward_gimbal(gimbal: tuple[float, float]) -> None:
    sm = underside_map()
    cfg = ViewConfig(view_min=2, view_max=6, clearance=RES, gimbal_pitch=gimbal)
    p = plan_viewpoints(sm, cfg)
    c = p.counts
    assert c["inspectable_area_m2"]["underside"] > 15  # reachable from the gap below
    pos = np.asarray(p.meta["vertices"]["position"][1:])
    yaw = np.asarray(p.meta["vertices"]["yaw"][1:])
    pitch = np.asarray(p.meta["vertices"]["pitch"][1:])
    surf = bridge_surface(sm, 7.0)
    seen, _ = faces_seen(surf, pos, yaw, pitch, 69.9, 55.3, 2, 6, 60)
    under = surf.normal[:, 2] < -0.999  # the soffit away from the rim (rim normals lean out)
    if gimbal[1] <= 0:
        assert not seen[under].any()
        assert pitch.max() <= 0
    else:
        got = surf.area[seen & under].sum() / surf.area[under].sum()
        assert got >= 0.9, got
        assert pitch.max() > 0
    assert c["planned_area_m2"]["top"] >= 0.9 * c["inspectable_area_m2"]["top"]


def test_paper_model_writes_the_0_1_instance_and_tour(tmp_path: Path) -> None:
    """Digest and tour recorded with gatsbi 0.1 (main before the covering model) on this map."""
    from gatsbi_cli.gtsp import solve

    occ = {(k, 0, 0): CLASS_BRIDGE for k in (-1, 0, 1)}
    occ |= {(0, 0, -k): CLASS_OBSTACLE for k in range(1, 4)}
    occ |= {(3, k, 2): CLASS_BRIDGE for k in range(-2, 3)}
    sm = make_map(occ, takeoff=(4.0, 4.0, -5.0))
    for gimbal in ((-90.0, 0.0), None):  # unset: the paper model keeps 0.1's -90:0
        cfg = ViewConfig(
            model="paper", view_min=2, view_max=5, max_candidates=7, clearance=0.5,
            gimbal_pitch=gimbal,
        )  # fmt: skip
        p = plan_viewpoints(sm, cfg)
        write_plan(p, tmp_path / "x.gtsp")
        digest = hashlib.sha256((tmp_path / "x.gtsp").read_bytes()).hexdigest()
        assert digest == "01174725be56d2917f56c70188d235d014b7537e0db1aeedb01274841d03379d"
        r = solve(p.instance, mode="fast", seed=1)
        assert r.tour == [0, 8, 5, 54, 46, 39, 32, 26, 19] and r.cost == 2134


def test_camera_presets_gsd_and_parsing() -> None:
    h20 = PRESETS["h20-wide"]
    assert h20.hfov_deg == pytest.approx(2 * math.degrees(math.atan(6.29 / 9.0)), abs=1e-3)
    assert h20.gimbal_pitch == (-90.0, 30.0) and h20.tilts_up
    p1 = PRESETS["p1-35"]
    assert p1.hfov_deg == pytest.approx(54.3, abs=0.1) and p1.vfov_deg == pytest.approx(
        37.8, abs=0.1
    )
    # GSD: footprint width / pixels; distance_for_gsd inverts it
    d = h20.distance_for_gsd(3.0)
    assert h20.gsd_mm(d) == pytest.approx(3.0)
    assert 1000 * 2 * d * math.tan(math.radians(h20.hfov_deg / 2)) / 4056 == pytest.approx(3.0)
    c = parse_camera("70x55:4000")
    assert (c.hfov_deg, c.vfov_deg, c.width_px) == (70.0, 55.0, 4000)
    s = parse_camera("sensor:35.9x24:35:8192")
    assert s.hfov_deg == pytest.approx(p1.hfov_deg, abs=1e-3)
    for bad in ("zoomy", "70x", "sensor:1x2", "200x50"):
        with pytest.raises(UsageError):
            parse_camera(bad)
    with pytest.raises(UsageError, match="--gsd"):
        ViewConfig(camera=Camera("c", 70, 55, None), gsd=2.0)
    with pytest.raises(UsageError, match="not beyond"):
        ViewConfig(view_min=5, gsd=0.1)
    assert ViewConfig(gsd=3.0).far == pytest.approx(d)
    with pytest.raises(UsageError, match="max-incidence"):
        ViewConfig(max_incidence=95)


def test_truth_inspectable_needs_a_camera_spot_a_metre_off_the_mesh() -> None:
    """A wall sample seen only from a 1.6 m slot in front of it: inspectable from any free
    voxel, but not from the spots a safe mission may use (all < 1 m from one of the walls)."""
    from gatsbi_cli.mission.score import Judge, truth_inspectable
    from gatsbi_cli.sim import World
    from gatsbi_cli.sitemap import SiteMap

    quad = [[0, -10, -10], [0, 10, -10], [0, 10, 10], [0, -10, 10]]
    v = np.array(quad + [[1.6, y, z] for _, y, z in quad], dtype=np.float64)
    tri = np.array([[0, 1, 2], [0, 2, 3], [4, 5, 6], [4, 6, 7]])
    w = World(v, tri, np.array([1, 1, 0, 0], dtype=np.uint8))
    keys = np.array(
        [(i, j, k) for i in range(3) for j in range(-8, 8) for k in range(-8, 8)], dtype=np.int32
    )  # known free: the slot between the walls (centres x = 0.25, 0.75, 1.25)
    sm = SiteMap(RES, keys, np.full(len(keys), -2.0, np.float32), classes=None, segmented=False)
    pts, nrm = np.array([[0.0, 0.1, 0.2]]), np.array([[1.0, 0.0, 0.0]])
    assert truth_inspectable(w.scene(), pts, nrm, sm, Judge(), min_standoff=0.0).all()
    assert not truth_inspectable(w.scene(), pts, nrm, sm, Judge()).any()


def test_reachable_spots_keep_the_start_component() -> None:
    from gatsbi_cli.inspect.cover import reachable_spots

    ok = np.zeros((9, 5, 5), dtype=bool)
    ok[0:3] = True  # the start's block
    ok[5:9] = True  # cut off by the empty slabs 3..4
    ok[3, 0, 0] = True  # touches the start's block only
    got = reachable_spots(ok, np.array([1, 2, 2]))
    assert got[0:4].sum() == 3 * 25 + 1 and not got[4:].any()
    assert reachable_spots(ok, np.array([8, 0, 0]))[5:].all()


def test_alternatives_see_what_only_their_photo_sees() -> None:
    from gatsbi_cli.inspect.cover import ALT_SHARE, Limits

    sm = make_map(plate(0, 9), half=16)
    cfg = ViewConfig(view_min=2, view_max=6, clearance=RES)
    p = plan_viewpoints(sm, cfg)
    v = p.meta["vertices"]
    cl = np.asarray(v["cluster"])
    assert p.counts["alternatives"] > 0 and len(cl) == p.counts["vertices"]
    lim = Limits.of(cfg, RES)
    surf = bridge_surface(sm, 7.0)
    _, per = faces_seen(
        surf, np.asarray(v["position"]), np.asarray(v["yaw"]), np.asarray(v["pitch"]),
        lim.hfov_deg, lim.vfov_deg, lim.near_v * RES, lim.far_v * RES, lim.incidence_deg,
    )  # fmt: skip
    first = [int(np.flatnonzero(cl == k)[0]) for k in range(1, int(cl.max()) + 1)]
    cnt = np.zeros(surf.n, dtype=int)
    for i in first:
        cnt[per[i]] += 1
    checked = 0
    for k, i in enumerate(first, start=1):
        only = per[i][cnt[per[i]] == 1]
        for a in np.flatnonzero(cl == k):
            if a == i:
                continue
            got = surf.area[np.intersect1d(only, per[a])].sum()
            assert got >= ALT_SHARE * surf.area[only].sum() - 1e-9
            assert not np.allclose(v["position"][a], v["position"][i])
            checked += 1
    assert checked == p.counts["alternatives"]

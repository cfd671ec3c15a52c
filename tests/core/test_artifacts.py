"""Shared artifacts: the .gmap archive, atomic writes, geodesy and yaw conventions, option parsers."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from gatsbi_cli.cli.common import parse_box, parse_range
from gatsbi_cli.errors import GatsbiError, MapError, UsageError
from gatsbi_cli.fileio import atomic_write, read_json_artifact, write_json_artifact
from gatsbi_cli.geo import GeoHome, parse_home, yaw_enu_to_mavlink, yaw_mavlink_to_enu
from gatsbi_cli.sitemap import (
    CLASS_BRIDGE,
    STATE_FREE,
    STATE_OCCUPIED,
    STATE_UNKNOWN,
    SiteMap,
    centers_of,
    keys_of,
)


def _small_map() -> SiteMap:
    keys = np.array([[0, 0, 0], [1, 0, 0], [-1, 2, 3]], dtype=np.int32)
    logodds = np.array([0.85, -0.4, 3.5], dtype=np.float32)
    classes = np.array([CLASS_BRIDGE, 1, 2], dtype=np.int8)
    return SiteMap(
        res=0.5,
        keys=keys,
        logodds=logodds,
        classes=classes,
        home=GeoHome(38.9897, -76.9378, 40.0, p_map=(1.0, 2.0, 0.0), source="test"),
        takeoff=(1.0, 2.0, 0.1),
        source="x.bag",
        segmented=True,
    )


def test_keys_follow_octomap_floor_convention() -> None:
    pts = np.array([[0.0, 0.49, -0.01], [-0.5, 0.5, 1.0]])
    assert keys_of(pts, 0.5).tolist() == [[0, 0, -1], [-1, 1, 2]]
    assert centers_of(np.array([[0, -1, 2]]), 0.5).tolist() == [[0.25, -0.25, 1.25]]


def test_gmap_round_trip(tmp_path: Path) -> None:
    sm = _small_map()
    path = tmp_path / "site.gmap"
    sm.save(path)
    back = SiteMap.load(path)
    assert np.array_equal(back.keys, sm.keys)
    assert np.array_equal(back.logodds, sm.logodds)
    assert np.array_equal(back.classes, sm.classes)
    assert back.home == sm.home and back.takeoff == sm.takeoff and back.segmented
    assert back.counts()["occupied"] == 2 and back.counts()["bridge"] == 1


def test_dense_view_states(tmp_path: Path) -> None:
    dv = _small_map().dense(pad=1)
    pts = np.array([[0.1, 0.1, 0.1], [0.6, 0.1, 0.1], [3.0, 3.0, 3.0], [-0.4, 1.1, 1.6]])
    assert dv.state_at(pts).tolist() == [STATE_OCCUPIED, STATE_FREE, STATE_UNKNOWN, STATE_OCCUPIED]


def test_truncated_gmap_is_a_clear_error(tmp_path: Path) -> None:
    path = tmp_path / "site.gmap"
    _small_map().save(path)
    data = path.read_bytes()
    bad = tmp_path / "bad.gmap"
    bad.write_bytes(data[: len(data) // 2])
    with pytest.raises(MapError, match="truncated"):
        SiteMap.load(bad)
    with pytest.raises(MapError, match="does not exist"):
        SiteMap.load(tmp_path / "missing.gmap")


def test_atomic_write_leaves_nothing_on_failure(tmp_path: Path) -> None:
    target = tmp_path / "out.txt"
    with pytest.raises(RuntimeError), atomic_write(target) as fh:
        fh.write("half")
        raise RuntimeError("boom")
    assert list(tmp_path.iterdir()) == []


def test_json_artifact_kind_and_version_checked(tmp_path: Path) -> None:
    p = tmp_path / "a.json"
    write_json_artifact(p, "gatsbi-x", 1, {"a": 1})
    assert read_json_artifact(p, "gatsbi-x", 1)["a"] == 1
    with pytest.raises(GatsbiError, match="not a gatsbi-y file"):
        read_json_artifact(p, "gatsbi-y", 1)
    write_json_artifact(p, "gatsbi-x", 3, {})
    with pytest.raises(GatsbiError, match="version 3"):
        read_json_artifact(p, "gatsbi-x", 2)


def test_yaw_conventions_by_hand() -> None:
    assert yaw_enu_to_mavlink(0.0) == pytest.approx(90.0)  # facing east
    assert yaw_enu_to_mavlink(math.pi / 2) == pytest.approx(0.0)  # north
    assert yaw_enu_to_mavlink(math.pi) == pytest.approx(270.0)  # west
    assert yaw_enu_to_mavlink(-math.pi / 2) == pytest.approx(180.0)  # south
    for deg in (0.0, 45.0, 90.0, 181.0, 359.0):
        assert yaw_enu_to_mavlink(yaw_mavlink_to_enu(deg)) == pytest.approx(deg)


def test_geodesy_round_trip_and_direction() -> None:
    home = GeoHome(38.9897, -76.9378, 40.0, p_map=(10.0, -5.0, 2.0))
    pts = np.array([[10.0, -5.0, 2.0], [110.0, -5.0, 2.0], [10.0, 95.0, 12.0]])
    lla = home.map_to_geodetic(pts)
    assert lla[0].tolist() == pytest.approx([38.9897, -76.9378, 40.0])
    assert lla[1, 1] > lla[0, 1] and lla[1, 0] == pytest.approx(lla[0, 0], abs=1e-5)  # east
    assert lla[2, 0] > lla[0, 0]  # north
    assert lla[2, 2] == pytest.approx(50.0, abs=0.01)
    assert np.abs(home.geodetic_to_map(lla) - pts).max() < 0.01


def test_option_parsers() -> None:
    assert parse_home("38.98,-76.94,40").lat == 38.98
    with pytest.raises(GatsbiError, match="LAT,LON,ALT"):
        parse_home("38.98,-76.94")
    with pytest.raises(GatsbiError, match="not a valid"):
        parse_home("98,0,0")
    assert parse_range("2:10", "--view", "2:10") == (2.0, 10.0)
    with pytest.raises(UsageError, match="MIN must be less than MAX"):
        parse_range("10:2", "--view", "2:10")
    assert parse_box("0,0,0:1,2,3") == ((0, 0, 0), (1, 2, 3))
    with pytest.raises(UsageError, match="inverted or empty"):
        parse_box("0,0,0:1,0,3")


def test_atomic_write_respects_umask(tmp_path: Path) -> None:
    import os

    old = os.umask(0o022)
    try:
        with atomic_write(tmp_path / "o.txt") as fh:
            fh.write("x")
    finally:
        os.umask(old)
    assert (tmp_path / "o.txt").stat().st_mode & 0o777 == 0o644

"""The same flight written in all four formats decodes to the same points in the map frame."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from gatsbi_cli.logs import open_log
from tests.logs.logbuilder import (
    FORMATS,
    LogSpec,
    cloud_msg,
    fix_msg,
    pose_msg,
    quat_yaw,
    tf_msg,
    transform_msg,
    write_log,
)

T0 = 100.0  # header stamps start here; log times are 20 ms later
P_MAP = np.array([[20.0, 5.0, 3.0], [15.0, -4.0, 0.5], [30.0, 1.0, 8.0], [5.0, 5.0, 5.0]])
# base_link -> lidar: 0.5 m forward, 0.2 m down, upside down (roll 180 deg)
T_BASE_LIDAR = np.array([[1, 0, 0, 0.5], [0, -1, 0, 0.0], [0, 0, -1, -0.2], [0, 0, 0, 1.0]])
HOME = (38.98, -76.94, 40.0)


def base_pose(t: float) -> tuple[np.ndarray, float]:
    """Body position and yaw at ``t`` seconds after T0: 10 m/s along x, yaw 0 -> 90 deg in 1 s."""
    return np.array([10.0 * t, 2.0, 5.0]), math.radians(90.0) * t


def T_map_base(t: float) -> np.ndarray:
    p, yaw = base_pose(t)
    c, s = math.cos(yaw), math.sin(yaw)
    return np.array([[c, -s, 0, p[0]], [s, c, 0, p[1]], [0, 0, 1, p[2]], [0, 0, 0, 1.0]])


def lidar_points(t: float) -> np.ndarray:
    """P_MAP seen from the lidar at ``t``, plus a NaN and an exact-zero return, as a structured array."""
    T = T_map_base(t) @ T_BASE_LIDAR
    p_lidar = (np.linalg.inv(T) @ np.c_[P_MAP, np.ones(len(P_MAP))].T).T[:, :3]
    dt = np.dtype({"names": ["x", "y", "z", "intensity", "ring", "label"],
                   "formats": ["<f4", "<f4", "<f4", "<f4", "<u2", "u1"],
                   "offsets": [0, 4, 8, 16, 20, 22], "itemsize": 24})  # fmt: skip
    arr = np.zeros(len(P_MAP) + 2, dtype=dt)
    arr["x"][:4], arr["y"][:4], arr["z"][:4] = p_lidar.T
    arr["x"][4] = np.nan
    arr["intensity"] = [1, 2, 3, 4, 99, 98]
    arr["ring"] = [10, 11, 12, 13, 14, 15]
    arr["label"] = [1, 0, 1, 0, 1, 1]
    return arr


SCAN_TIMES = [0.05, 0.25, 0.5, 0.77, 0.95, 3.0]  # the last is outside pose coverage


def flight_spec(with_pose: bool = True) -> LogSpec:
    spec = LogSpec()
    ns = lambda t: int(round((T0 + t + 0.02) * 1e9))  # noqa: E731
    spec.add("/tf_static", "tf2_msgs/msg/TFMessage", ns(-0.01), lambda ts: tf_msg(ts, [
        transform_msg(ts, T0, "base_link", "lidar", (0.5, 0.0, -0.2), (1.0, 0.0, 0.0, 0.0))]))  # fmt: skip
    for i in range(11):
        t = i / 10
        p, yaw = base_pose(t)
        q = quat_yaw(yaw)
        spec.add("/tf", "tf2_msgs/msg/TFMessage", ns(t),
                 lambda ts, t=t, p=p, q=q: tf_msg(ts, [transform_msg(ts, T0 + t, "map", "base_link", p, q)]))  # fmt: skip
        if with_pose:
            spec.add("/pose", "geometry_msgs/msg/PoseStamped", ns(t),
                     lambda ts, t=t, p=p, q=q: pose_msg(ts, T0 + t, "map", p, q))  # fmt: skip
    for t in SCAN_TIMES:
        spec.add("/lidar/points", "sensor_msgs/msg/PointCloud2", ns(t),
                 lambda ts, t=t: cloud_msg(ts, T0 + t, "lidar", lidar_points(t)))  # fmt: skip
    spec.add(
        "/fix",
        "sensor_msgs/msg/NavSatFix",
        ns(0.0),
        lambda ts: fix_msg(ts, T0 - 1, 0, 0, 0, status=-1),
    )
    spec.add("/fix", "sensor_msgs/msg/NavSatFix", ns(0.3), lambda ts: fix_msg(ts, T0 + 0.3, *HOME))
    return spec


@pytest.fixture(scope="module", params=FORMATS)
def flight(request: pytest.FixtureRequest, tmp_path_factory: pytest.TempPathFactory) -> Path:
    return write_log(flight_spec(), request.param, tmp_path_factory.mktemp(request.param))


@pytest.mark.parametrize("pose_topic", [None, "/tf"])
def test_points_land_in_map_frame(flight: Path, pose_topic: str | None) -> None:
    with open_log(flight) as src:
        scans = list(src.iter_scans(pose_topic=pose_topic))
        stats = src.last_stats
        assert src.map_frame == "map"
    assert stats["scans"] == 6 and stats["placed"] == 5 and stats["skipped_no_pose"] == 1
    assert stats["pose_topic"] == (pose_topic or "/pose")
    assert stats["invalid_points"] == 2 * 6
    for scan, t in zip(scans, SCAN_TIMES, strict=False):
        assert scan.stamp == pytest.approx(T0 + t, abs=1e-6)
        assert scan.frame_id == "lidar"
        np.testing.assert_allclose(scan.points, P_MAP, atol=2e-4)
        origin = (T_map_base(t) @ T_BASE_LIDAR)[:3, 3]
        np.testing.assert_allclose(scan.origin, origin, atol=1e-9)
        # one mask for every parallel array: the NaN and zero points went with their fields
        np.testing.assert_array_equal(scan.fields["intensity"], [1, 2, 3, 4])
        np.testing.assert_array_equal(scan.fields["ring"], [10, 11, 12, 13])
        np.testing.assert_array_equal(scan.fields["label"], [1, 0, 1, 0])
        assert scan.fields["ring"].dtype == np.uint16


def test_geo_home_and_first_position(flight: Path) -> None:
    with open_log(flight) as src:
        home = src.geo_home()
        first = src.first_position()
    assert home is not None
    assert (home.lat, home.lon, home.alt) == pytest.approx(HOME)
    np.testing.assert_allclose(home.p_map, base_pose(0.3)[0], atol=1e-9)
    np.testing.assert_allclose(first, base_pose(0.0)[0])


def test_describe(flight: Path) -> None:
    with open_log(flight) as src:
        d = src.describe()
    topics = {t["name"]: t for t in d["topics"]}
    assert topics["/lidar/points"]["count"] == 6
    assert topics["/tf"]["count"] == 11
    assert topics["/lidar/points"]["frame_ids"] == ["lidar"]
    fields = topics["/lidar/points"]["cloud"]["fields"]
    assert [(f["name"], f["datatype"], f["offset"]) for f in fields] == [
        ("x", "FLOAT32", 0), ("y", "FLOAT32", 4), ("z", "FLOAT32", 8),
        ("intensity", "FLOAT32", 16), ("ring", "UINT16", 20), ("label", "UINT8", 22),
    ]  # fmt: skip
    assert d["choice"]["cloud"]["topic"] == "/lidar/points"
    assert d["choice"]["pose"]["topic"] == "/pose"
    assert d["choice"]["geo"]["topic"] == "/fix"
    edges = {(e["parent"], e["child"], e["static"]) for e in d["tf"]["edges"]}
    assert edges == {("map", "base_link", False), ("base_link", "lidar", True)}
    assert d["duration_s"] == pytest.approx(3.01, abs=1e-6)
    assert d["warnings"] == []

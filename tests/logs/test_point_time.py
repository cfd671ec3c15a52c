"""Per-point time: each point placed with the pose at its own firing time."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from gatsbi_cli.logs import open_log
from tests.logs.logbuilder import (
    LogSpec,
    cloud_msg,
    pose_msg,
    quat_yaw,
    tf_msg,
    transform_msg,
    write_log,
)
from tests.logs.test_formats import P_MAP, T0, T_BASE_LIDAR, T_map_base, base_pose

NS = lambda t: int(round((T0 + t + 0.02) * 1e9))  # noqa: E731
DT = np.array([0.0, 0.03, 0.06, 0.09])  # firing offsets of the four points after the stamp


def timed_points(t: float, kind: str) -> np.ndarray:
    """P_MAP as seen by the moving lidar, point k at time t + DT[k], with a time field ``kind``."""
    cols = []
    for k, dt in enumerate(DT):
        T = T_map_base(t + dt) @ T_BASE_LIDAR
        cols.append((np.linalg.inv(T) @ np.r_[P_MAP[k], 1.0])[:3])
    p = np.array(cols)
    if kind == "time_f32_s":
        extra = [("time", "<f4")]
        vals = {"time": DT}
    elif kind == "t_u32_ns":
        extra = [("t", "<u4")]
        vals = {"t": np.round(DT * 1e9)}
    elif kind == "abs_sec_nsec":
        extra = [("time_sec", "<u4"), ("time_nsec", "<u4")]
        absolute = T0 + t + DT
        vals = {
            "time_sec": np.floor(absolute),
            "time_nsec": np.round((absolute - np.floor(absolute)) * 1e9),
        }
    else:  # milliseconds in a float field: not seconds, must not be trusted
        extra = [("time", "<f4")]
        vals = {"time": DT * 1000.0}
    arr = np.zeros(len(p), dtype=[("x", "<f4"), ("y", "<f4"), ("z", "<f4"), *extra])
    arr["x"], arr["y"], arr["z"] = p.T
    for name, v in vals.items():
        arr[name] = v
    return arr


def spec(kind: str) -> LogSpec:
    s = LogSpec()
    s.add("/tf_static", "tf2_msgs/msg/TFMessage", NS(-0.01), lambda ts: tf_msg(ts, [
        transform_msg(ts, T0, "base_link", "lidar", (0.5, 0.0, -0.2), (1.0, 0.0, 0.0, 0.0))]))  # fmt: skip
    for i in range(11):
        t = i / 10
        p, yaw = base_pose(t)
        q = quat_yaw(yaw)
        s.add("/pose", "geometry_msgs/msg/PoseStamped", NS(t),
              lambda ts, t=t, p=p, q=q: pose_msg(ts, T0 + t, "map", p, q))  # fmt: skip
    for t in (0.1, 0.4, 0.8):
        s.add("/points", "sensor_msgs/msg/PointCloud2", NS(t),
              lambda ts, t=t: cloud_msg(ts, T0 + t, "lidar", timed_points(t, kind)))  # fmt: skip
    return s


@pytest.mark.parametrize(
    ("kind", "field"),
    [("time_f32_s", "time"), ("t_u32_ns", "t"), ("abs_sec_nsec", "time_sec+time_nsec")],
)
def test_points_placed_at_their_own_time(tmp_path: Path, kind: str, field: str) -> None:
    path = write_log(spec(kind), "ros1", tmp_path)
    with open_log(path) as src:
        scans = list(src.iter_scans())
        st = src.last_stats
        assert (st["per_point_time"], st["deskewed_scans"], st["placed"]) == (field, 3, 3)
        for s in scans:
            np.testing.assert_allclose(s.points, P_MAP, atol=2e-3)  # 1 ms bins at 10 m/s
            np.testing.assert_allclose(
                s.origin, (T_map_base(s.stamp - T0) @ T_BASE_LIDAR)[:3, 3], atol=1e-9
            )
        flat = list(src.iter_scans(per_point_time=False))
        assert src.last_stats["deskewed_scans"] == 0
        assert np.abs(flat[0].points[3] - P_MAP[3]).max() > 0.5  # 90 ms at 10 m/s and 90 deg/s


def test_untrusted_unit_is_reported_and_ignored(tmp_path: Path) -> None:
    path = write_log(spec("time_ms"), "ros2-mcap", tmp_path)
    with open_log(path) as src:
        scans = list(src.iter_scans())
        st = src.last_stats
    assert st["deskewed_scans"] == 0 and st["per_point_time"] is None and len(scans) == 3
    assert st["warnings"] == [
        "per-point time field 'time' ignored: its times are not within 1.0 s of the scan stamps "
        "(unknown unit?); scans placed per scan"
    ]
    np.testing.assert_allclose(
        scans[0].points[0], P_MAP[0], atol=2e-4
    )  # the point fired at the stamp

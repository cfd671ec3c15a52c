"""Pose sources, extrinsics, stamp rules, coverage tolerance and the TF buffer."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from gatsbi_cli.errors import LogError
from gatsbi_cli.logs import open_log
from gatsbi_cli.logs.messages import PoseSample
from gatsbi_cli.logs.poses import TfBuffer, Track, extrinsic_matrix
from tests.logs.logbuilder import (
    LogSpec,
    cloud_msg,
    fix_msg,
    header,
    odom_msg,
    pose_msg,
    quat_yaw,
    tf_msg,
    transform_msg,
    write_log,
)
from tests.logs.test_formats import P_MAP, T0, T_BASE_LIDAR, base_pose, lidar_points

NS = lambda t: int(round((T0 + t + 0.02) * 1e9))  # noqa: E731


def pose_cov_msg(ts, t, frame, p, q):  # type: ignore[no-untyped-def]
    ps = pose_msg(ts, t, frame, p, q)
    G = ts.types
    return G["geometry_msgs/msg/PoseWithCovarianceStamped"](
        header=ps.header,
        pose=G["geometry_msgs/msg/PoseWithCovariance"](pose=ps.pose, covariance=np.zeros(36)),
    )


def spec_with(
    kind: str, static_tf: bool = True, zero_cloud_stamps: bool = False, scans=(0.05, 0.5, 0.95)
) -> LogSpec:  # type: ignore[no-untyped-def]
    spec = LogSpec()
    if static_tf:
        spec.add("/tf_static", "tf2_msgs/msg/TFMessage", NS(-0.01), lambda ts: tf_msg(ts, [
            transform_msg(ts, T0, "/base_link", "/lidar", (0.5, 0.0, -0.2), (1.0, 0.0, 0.0, 0.0))]))  # fmt: skip
    for i in range(11):
        t = i / 10
        p, yaw = base_pose(t)
        q = quat_yaw(yaw)
        if kind == "odom":
            spec.add("/odom", "nav_msgs/msg/Odometry", NS(t),
                     lambda ts, t=t, p=p, q=q: odom_msg(ts, T0 + t, "odom", "base_link", p, q))  # fmt: skip
        elif kind == "posecov":
            spec.add("/amcl_pose", "geometry_msgs/msg/PoseWithCovarianceStamped", NS(t),
                     lambda ts, t=t, p=p, q=q: pose_cov_msg(ts, T0 + t, "map", p, q))  # fmt: skip
        else:
            spec.add("/pose", "geometry_msgs/msg/PoseStamped", NS(t),
                     lambda ts, t=t, p=p, q=q: pose_msg(ts, T0 + t, "map", p, q))  # fmt: skip
    for t in scans:
        stamp = (
            -T0 - 0.02 if zero_cloud_stamps else 0.0
        )  # header 0 -> the log time T0 + t + 0.02 is used

        def build(ts, t=t, stamp=stamp):  # type: ignore[no-untyped-def]
            m = cloud_msg(
                ts, T0 + t, "lidar", lidar_points(t + (0.02 if zero_cloud_stamps else 0.0))
            )
            if zero_cloud_stamps:
                m.header = header(ts, 0.0, "lidar")
            return m

        spec.add("/points", "sensor_msgs/msg/PointCloud2", NS(t), build)
    return spec


@pytest.mark.parametrize(("kind", "frame"), [("odom", "odom"), ("posecov", "map"), ("pose", "map")])
def test_pose_types_with_static_extrinsic(tmp_path: Path, kind: str, frame: str) -> None:
    path = write_log(spec_with(kind), "ros2-sqlite3", tmp_path)
    with open_log(path) as src:
        scans = list(src.iter_scans())
        assert src.map_frame == frame
        assert src.last_stats["placement"].endswith("(extrinsic from TF base_link -> lidar)")
    assert len(scans) == 3
    for s in scans:
        np.testing.assert_allclose(s.points, P_MAP, atol=2e-4)


def test_extrinsic_argument_overrides(tmp_path: Path) -> None:
    path = write_log(spec_with("pose", static_tf=False), "ros1", tmp_path)
    with open_log(path) as src:
        scans = list(src.iter_scans(extrinsic=(0.5, 0.0, -0.2, math.pi, 0.0, 0.0)))
        assert src.last_stats["placement"] == "/pose (extrinsic given)"
        for s in scans:
            np.testing.assert_allclose(s.points, P_MAP, atol=2e-4)
        # without it the lidar is taken as the body: points are off by the lever arm and flip
        wrong = list(src.iter_scans())
        assert "identity extrinsic" in src.last_stats["placement"]
        assert np.abs(wrong[0].points - P_MAP).max() > 1.0
    np.testing.assert_allclose(
        extrinsic_matrix((0.5, 0, -0.2, math.pi, 0, 0)), T_BASE_LIDAR, atol=1e-12
    )


def test_zero_header_stamps_use_log_time(tmp_path: Path) -> None:
    path = write_log(spec_with("pose", zero_cloud_stamps=True), "mcap-ros1", tmp_path)
    with open_log(path) as src:
        scans = list(src.iter_scans())
        assert src.last_stats["stamp_source"] == "log time"
    assert [round(s.stamp - T0, 6) for s in scans] == [0.07, 0.52, 0.97]
    for s in scans:
        np.testing.assert_allclose(s.points, P_MAP, atol=2e-4)


def test_coverage_tolerance_never_extrapolates(tmp_path: Path) -> None:
    # poses cover 0 .. 1 s; 1.05 s is within the 0.1 s tolerance, 1.15 s and -0.2 s are not
    path = write_log(spec_with("pose", scans=(-0.2, 0.5, 1.05, 1.15)), "ros1", tmp_path)
    with open_log(path) as src:
        scans = list(src.iter_scans())
        st = src.last_stats
    assert (st["scans"], st["placed"], st["skipped_no_pose"]) == (4, 2, 2)
    assert [round(s.stamp - T0, 3) for s in scans] == [0.5, 1.05]
    # 1.05 s uses the last pose (t = 1.0), not a pose extrapolated past it
    T_last = np.eye(4)
    p, yaw = base_pose(1.0)
    T_last[:3, :3] = [
        [math.cos(yaw), -math.sin(yaw), 0],
        [math.sin(yaw), math.cos(yaw), 0],
        [0, 0, 1],
    ]
    T_last[:3, 3] = p
    np.testing.assert_allclose(scans[1].origin, (T_last @ T_BASE_LIDAR)[:3, 3], atol=1e-9)


def test_several_pose_topics_listed(tmp_path: Path) -> None:
    spec = spec_with("pose")
    spec.entries += [e for e in spec_with("odom").entries if e.topic == "/odom"]
    path = write_log(spec, "ros1", tmp_path)
    with open_log(path) as src, pytest.raises(LogError) as exc:
        next(src.iter_scans())
    assert str(exc.value) == (
        "several pose topics; choose one: --pose-topic /odom (nav_msgs/msg/Odometry, 11 msgs); "
        "--pose-topic /pose (geometry_msgs/msg/PoseStamped, 11 msgs); --pose-topic /tf (TF tree)"
    )


def test_no_poses_and_invalid_fixes(tmp_path: Path) -> None:
    spec = LogSpec()
    spec.add(
        "/points",
        "sensor_msgs/msg/PointCloud2",
        NS(0.1),
        lambda ts: cloud_msg(ts, T0, "lidar", lidar_points(0)),
    )
    spec.add(
        "/fix",
        "sensor_msgs/msg/NavSatFix",
        NS(0.1),
        lambda ts: fix_msg(ts, T0, 1.0, 2.0, 3.0, status=-1),
    )
    spec.add(
        "/fix",
        "sensor_msgs/msg/NavSatFix",
        NS(0.2),
        lambda ts: fix_msg(ts, T0, float("nan"), 2.0, 3.0),
    )
    path = write_log(spec, "ros1", tmp_path)
    with (
        open_log(path) as src,
        pytest.raises(
            LogError,
            match=r"^no poses in .*: no PoseStamped, PoseWithCovarianceStamped, Odometry or TF",
        ),
    ):
        next(src.iter_scans())
    spec.add(
        "/pose",
        "geometry_msgs/msg/PoseStamped",
        NS(0.0),
        lambda ts: pose_msg(ts, T0, "map", (0, 0, 0), (0, 0, 0, 1)),
    )
    path = write_log(spec, "ros1", tmp_path / "b")
    with open_log(path) as src:
        assert src.geo_home() is None
        assert src.geo_reason == "/fix: 2 fixes, none valid (status < 0 or not finite)"


def test_track_slerp_and_tolerance() -> None:
    t = np.array([0.0, 1.0])
    q = np.array([quat_yaw(0.0), quat_yaw(math.pi / 2)])
    tr = Track(t, np.array([[0.0, 0, 0], [2.0, 4, 6]]), q)
    T = tr.at(0.25)
    assert T is not None
    np.testing.assert_allclose(T[:3, 3], [0.5, 1.0, 1.5])
    yaw = math.atan2(T[1, 0], T[0, 0])
    assert yaw == pytest.approx(math.pi / 8)  # slerp: a quarter of the way round
    assert tr.at(1.09) is not None and tr.at(1.11) is None and tr.at(-0.11) is None


def test_tf_buffer_chains_loops_and_two_parents() -> None:
    tf = TfBuffer()

    def one(parent: str, child: str, x: float) -> PoseSample:
        return PoseSample(0.0, parent, child, np.array([x, 0, 0.0]), np.array([0, 0, 0, 1.0]))

    tf.add(one("map", "odom", 1.0), static=True)
    tf.add(one("odom", "base", 2.0), static=False)
    tf.add(one("base", "lidar", 3.0), static=True)
    tf.add(one("world", "base", 9.0), static=True)  # a second parent for 'base': ignored, reported
    tf.add(PoseSample(0.0, "base", "cam", np.zeros(3), np.zeros(4)), static=True)  # zero quaternion
    tf.finalize()
    assert tf.chain("lidar") == ["lidar", "base", "odom", "map"]
    T = tf.to_ancestor("lidar", "map", 0.05)
    assert T is not None and T[0, 3] == pytest.approx(6.0)
    assert (
        tf.to_ancestor("lidar", "map", 0.2) is None
    )  # the single /tf sample covers 0 +- 0.1 s only
    assert tf.moving_frame("lidar") == "base"
    assert any("two parents 'odom' and 'world'" in w for w in tf.warnings)
    assert any("1 TF transforms with a zero or non-finite quaternion" in w for w in tf.warnings)
    with pytest.raises(LogError, match=r"TF has no chain from 'lidar' up to 'world'"):
        tf.to_ancestor("lidar", "world", 0.0)
    tf.add(one("lidar", "map", 0.0), static=True)
    with pytest.raises(
        LogError, match=r"TF frames form a loop: lidar -> base -> odom -> map -> lidar"
    ):
        tf.chain("lidar")


def test_clouds_already_in_the_map_frame(tmp_path: Path) -> None:
    # e.g. a SLAM's registered cloud published in the odometry frame: points kept, origin = pose
    spec = LogSpec()
    for i in range(11):
        t = i / 10
        p, yaw = base_pose(t)
        q = quat_yaw(yaw)
        spec.add("/odom", "nav_msgs/msg/Odometry", NS(t),
                 lambda ts, t=t, p=p, q=q: odom_msg(ts, T0 + t, "camera_init", "body", p, q))  # fmt: skip
    arr = np.zeros(len(P_MAP), dtype=[("x", "<f4"), ("y", "<f4"), ("z", "<f4"), ("time", "<f4")])
    arr["x"], arr["y"], arr["z"] = P_MAP.T
    arr["time"] = [0.0, 0.01, 0.02, 0.03]
    spec.add("/cloud_registered", "sensor_msgs/msg/PointCloud2", NS(0.45),
             lambda ts: cloud_msg(ts, T0 + 0.45, "camera_init", arr))  # fmt: skip
    path = write_log(spec, "ros2-mcap", tmp_path)
    with open_log(path) as src:
        (scan,) = list(src.iter_scans())
        assert src.map_frame == "camera_init"
        assert src.last_stats["placement"].startswith("/odom (clouds already in 'camera_init'")
        assert src.last_stats["deskewed_scans"] == 0
    np.testing.assert_allclose(scan.points, P_MAP, atol=1e-5)
    np.testing.assert_allclose(scan.origin, base_pose(0.45)[0], atol=1e-9)


def test_tf_only_with_extrinsic_for_a_frame_outside_the_tree(tmp_path: Path) -> None:
    from tests.logs.test_formats import flight_spec

    spec = flight_spec(with_pose=False)
    spec.entries = [
        e for e in spec.entries if e.topic != "/tf_static"
    ]  # 'lidar' is in no transform
    path = write_log(spec, "ros1", tmp_path)
    with open_log(path) as src:
        with pytest.raises(LogError) as exc:
            next(src.iter_scans())
        assert str(exc.value) == (
            "cloud frame 'lidar' is not in the TF tree (frames: base_link, map); give --pose-topic, or "
            "--extrinsic relative to the only leaf frame (leaves: base_link)"
        )
        scans = list(src.iter_scans(extrinsic=(0.5, 0.0, -0.2, math.pi, 0.0, 0.0)))
        assert (
            src.last_stats["placement"] == "TF base_link -> map, extrinsic base_link -> lidar given"
        )
        assert src.map_frame == "map"
    assert len(scans) == 5
    for s in scans:
        np.testing.assert_allclose(s.points, P_MAP, atol=2e-4)


def test_pose_dropouts_are_not_bridged(tmp_path: Path) -> None:
    # poses at 10 Hz over 0..1 s, none in 1..4 s, again 4..5 s; a scan at 2.5 s has no pose
    spec = LogSpec()
    spec.add("/tf_static", "tf2_msgs/msg/TFMessage", NS(-0.01), lambda ts: tf_msg(ts, [
        transform_msg(ts, T0, "base_link", "lidar", (0.5, 0.0, -0.2), (1.0, 0.0, 0.0, 0.0))]))  # fmt: skip
    for t in [i / 10 for i in range(11)] + [4 + i / 10 for i in range(11)]:
        p, yaw = base_pose(t)
        q = quat_yaw(yaw)
        spec.add("/pose", "geometry_msgs/msg/PoseStamped", NS(t),
                 lambda ts, t=t, p=p, q=q: pose_msg(ts, T0 + t, "map", p, q))  # fmt: skip
    for t in (0.5, 2.5, 4.5):
        spec.add("/points", "sensor_msgs/msg/PointCloud2", NS(t),
                 lambda ts, t=t: cloud_msg(ts, T0 + t, "lidar", lidar_points(t)))  # fmt: skip
    path = write_log(spec, "ros1", tmp_path)
    with open_log(path) as src:
        scans = list(src.iter_scans())
        st = src.last_stats
    assert [round(s.stamp - T0, 3) for s in scans] == [0.5, 4.5]
    assert (st["placed"], st["skipped_no_pose"]) == (2, 1)
    for s in scans:
        np.testing.assert_allclose(s.points, P_MAP, atol=2e-4)
    tr = Track(np.array([0.0, 0.1, 0.2, 3.0]), np.zeros((4, 3)), np.tile([0, 0, 0, 1.0], (4, 1)))
    assert tr.max_gap == 1.0 and tr.at(0.15) is not None and tr.at(1.5) is None

"""Write tiny logs with the libraries' own writers, in all four formats gatsbi reads.

Messages are built as rosbags objects; ROS1 bags get ``serialize_ros1``, ROS2 bags
``serialize_cdr``, and ros1-profile MCAP gets genpy objects (mcap_ros1's dynamic classes from
the same message definition) written with ``mcap_ros1.writer.Writer``.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from rosbags.typesys import Stores, get_typestore

from gatsbi_cli.logs.formats import ros1_fallback_store

FORMATS = ("ros1", "ros2-sqlite3", "ros2-mcap", "mcap-ros1")

TS1 = ros1_fallback_store()
TS2 = get_typestore(Stores.ROS2_HUMBLE)

PF = {"i1": 1, "u1": 2, "i2": 3, "u2": 4, "i4": 5, "u4": 6, "f4": 7, "f8": 8}


@dataclass
class Entry:
    topic: str
    msgtype: str  # ROS2 spelling, e.g. sensor_msgs/msg/PointCloud2
    log_ns: int
    build: Any  # callable(typestore) -> message object


@dataclass
class LogSpec:
    entries: list[Entry] = field(default_factory=list)

    def add(self, topic: str, msgtype: str, log_ns: int, build: Any) -> None:
        self.entries.append(Entry(topic, msgtype, int(log_ns), build))


def t_of(ts: Any, t: float) -> Any:
    sec = math.floor(t)
    nsec = int(round((t - sec) * 1e9))
    if nsec >= 1_000_000_000:
        sec, nsec = sec + 1, nsec - 1_000_000_000
    return ts.types["builtin_interfaces/msg/Time"](sec=int(sec), nanosec=nsec)


def header(ts: Any, t: float, frame: str) -> Any:
    H = ts.types["std_msgs/msg/Header"]
    if ts is TS1:
        return H(seq=0, stamp=t_of(ts, t), frame_id=frame)
    return H(stamp=t_of(ts, t), frame_id=frame)


def cloud_msg(
    ts: Any,
    t: float,
    frame: str,
    arr: np.ndarray,
    *,
    height: int = 1,
    row_pad: int = 0,
    bigendian: bool = False,
) -> Any:
    """PointCloud2 from a structured array (its dtype fields and offsets give the PointFields)."""
    F = ts.types["sensor_msgs/msg/PointField"]
    fields = []
    for name in arr.dtype.names or ():
        dt, off = arr.dtype.fields[name][:2]  # type: ignore[index]
        base = dt.base if dt.shape else dt
        count = int(np.prod(dt.shape)) if dt.shape else 1
        fields.append(F(name=name, offset=int(off), datatype=PF[base.str[1:]], count=count))
    n = arr.shape[0]
    width = n // height
    point_step = arr.dtype.itemsize
    row = width * point_step
    raw = arr.tobytes()
    if row_pad:
        rows = [raw[i * row : (i + 1) * row] + b"\xee" * row_pad for i in range(height)]
        raw = b"".join(rows)
    return ts.types["sensor_msgs/msg/PointCloud2"](
        header=header(ts, t, frame),
        height=height,
        width=width,
        fields=fields,
        is_bigendian=bigendian,
        point_step=point_step,
        row_step=row + row_pad,
        data=np.frombuffer(raw, dtype=np.uint8).copy(),
        is_dense=False,
    )


def quat_yaw(yaw: float) -> tuple[float, float, float, float]:
    return (0.0, 0.0, math.sin(yaw / 2), math.cos(yaw / 2))


def transform_msg(
    ts: Any, t: float, parent: str, child: str, p: Sequence[float], q: Sequence[float]
) -> Any:
    G = ts.types
    return G["geometry_msgs/msg/TransformStamped"](
        header=header(ts, t, parent),
        child_frame_id=child,
        transform=G["geometry_msgs/msg/Transform"](
            translation=G["geometry_msgs/msg/Vector3"](x=p[0], y=p[1], z=p[2]),
            rotation=G["geometry_msgs/msg/Quaternion"](x=q[0], y=q[1], z=q[2], w=q[3]),
        ),
    )


def tf_msg(ts: Any, transforms: list[Any]) -> Any:
    return ts.types["tf2_msgs/msg/TFMessage"](transforms=transforms)


def pose_msg(ts: Any, t: float, frame: str, p: Sequence[float], q: Sequence[float]) -> Any:
    G = ts.types
    return G["geometry_msgs/msg/PoseStamped"](
        header=header(ts, t, frame),
        pose=G["geometry_msgs/msg/Pose"](
            position=G["geometry_msgs/msg/Point"](x=p[0], y=p[1], z=p[2]),
            orientation=G["geometry_msgs/msg/Quaternion"](x=q[0], y=q[1], z=q[2], w=q[3]),
        ),
    )


def odom_msg(
    ts: Any, t: float, frame: str, child: str, p: Sequence[float], q: Sequence[float]
) -> Any:
    G = ts.types
    ps = pose_msg(ts, t, frame, p, q)
    return G["nav_msgs/msg/Odometry"](
        header=ps.header,
        child_frame_id=child,
        pose=G["geometry_msgs/msg/PoseWithCovariance"](pose=ps.pose, covariance=np.zeros(36)),
        twist=G["geometry_msgs/msg/TwistWithCovariance"](
            twist=G["geometry_msgs/msg/Twist"](
                linear=G["geometry_msgs/msg/Vector3"](x=0.0, y=0.0, z=0.0),
                angular=G["geometry_msgs/msg/Vector3"](x=0.0, y=0.0, z=0.0),
            ),
            covariance=np.zeros(36),
        ),
    )


def fix_msg(ts: Any, t: float, lat: float, lon: float, alt: float, status: int = 0) -> Any:
    G = ts.types
    return G["sensor_msgs/msg/NavSatFix"](
        header=header(ts, t, "gps"),
        status=G["sensor_msgs/msg/NavSatStatus"](status=status, service=1),
        latitude=lat,
        longitude=lon,
        altitude=alt,
        position_covariance=np.zeros(9),
        position_covariance_type=0,
    )


def write_log(spec: LogSpec, fmt: str, dest: Path, chunk_size: int = 1024 * 1024) -> Path:
    """Write ``spec`` as ``fmt`` under directory ``dest``; returns the path to open.

    ``chunk_size`` (ros1-profile MCAP only): small values give many chunks.
    """
    dest.mkdir(parents=True, exist_ok=True)
    entries = sorted(spec.entries, key=lambda e: e.log_ns)
    if fmt == "ros1":
        from rosbags.rosbag1 import Writer

        path = dest / "log.bag"
        with Writer(path) as w:
            conns: dict[str, Any] = {}
            for e in entries:
                if e.topic not in conns:
                    conns[e.topic] = w.add_connection(e.topic, e.msgtype, typestore=TS1)
                w.write(conns[e.topic], e.log_ns, TS1.serialize_ros1(e.build(TS1), e.msgtype))
        return path
    if fmt in ("ros2-sqlite3", "ros2-mcap"):
        from rosbags.rosbag2 import StoragePlugin
        from rosbags.rosbag2 import Writer as Writer2

        path = dest / "log_ros2"
        plugin = StoragePlugin.SQLITE3 if fmt == "ros2-sqlite3" else StoragePlugin.MCAP
        with Writer2(path, version=9, storage_plugin=plugin) as w2:
            conns = {}
            for e in entries:
                if e.topic not in conns:
                    conns[e.topic] = w2.add_connection(e.topic, e.msgtype, typestore=TS2)
                w2.write(conns[e.topic], e.log_ns, TS2.serialize_cdr(e.build(TS2), e.msgtype))
        return path
    if fmt == "mcap-ros1":
        from mcap_ros1._vendor.genpy import dynamic
        from mcap_ros1.writer import Writer as McapWriter

        path = dest / "log.mcap"
        classes: dict[str, Any] = {}
        with open(path, "wb") as f:
            mw = McapWriter(f, chunk_size=chunk_size)
            for e in entries:
                name1 = e.msgtype.replace("/msg/", "/")
                if name1 not in classes:
                    text, _md5 = TS1.generate_msgdef(e.msgtype)
                    classes[name1] = dynamic.generate_dynamic(name1, text)[name1]
                msg = classes[name1]()
                msg.deserialize(TS1.serialize_ros1(e.build(TS1), e.msgtype).tobytes())
                mw.write_message(e.topic, msg, log_time=e.log_ns, publish_time=e.log_ns)
            mw.finish()
        return path
    raise ValueError(fmt)

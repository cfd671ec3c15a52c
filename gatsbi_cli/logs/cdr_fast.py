"""Direct CDR decoders for the message types a map reads by the thousand.

``tf2_msgs/msg/TFMessage``, ``geometry_msgs/msg/PoseStamped``, ``sensor_msgs/msg/PointCloud2``
and ``sensor_msgs/msg/NavSatFix`` in little-endian CDR (ROS2), decoded with :mod:`struct` into small objects with the fields
:mod:`gatsbi_cli.logs.messages` reads (the protocols there), about 10x faster than a generic
deserializer. The point payload is a read-only NumPy view of the message bytes, not a copy.

A decoder returns ``None`` for anything it does not recognise exactly (big-endian data, a
message whose bytes do not end where the standard definition says they end, so a log that
defines the type differently); the caller then uses the general deserializer. Nothing here
guesses.
"""

from __future__ import annotations

import struct
from collections.abc import Callable
from typing import Any

import numpy as np

_U32 = struct.Struct("<I")
_TIME = struct.Struct("<iI")
_D7 = struct.Struct("<7d")
_U32_2 = struct.Struct("<II")
#: the encapsulation header of plain little-endian CDR (ROS2's default; others are left to rosbags)
_LE = (b"\x00\x01",)


class Time:
    __slots__ = ("sec", "nanosec")

    def __init__(self, sec: int, nanosec: int) -> None:
        self.sec = sec
        self.nanosec = nanosec


class Header:
    __slots__ = ("stamp", "frame_id")

    def __init__(self, stamp: Time, frame_id: str) -> None:
        self.stamp = stamp
        self.frame_id = frame_id


class Vec3:
    """A Vector3 or Point."""

    __slots__ = ("x", "y", "z")

    def __init__(self, x: float, y: float, z: float) -> None:
        self.x = x
        self.y = y
        self.z = z


class Quat:
    __slots__ = ("x", "y", "z", "w")

    def __init__(self, x: float, y: float, z: float, w: float) -> None:
        self.x = x
        self.y = y
        self.z = z
        self.w = w


class Transform:
    __slots__ = ("translation", "rotation")

    def __init__(self, translation: Vec3, rotation: Quat) -> None:
        self.translation = translation
        self.rotation = rotation


class TransformStamped:
    __slots__ = ("header", "child_frame_id", "transform")

    def __init__(self, header: Header, child: str, transform: Transform) -> None:
        self.header = header
        self.child_frame_id = child
        self.transform = transform


class TFMessage:
    __slots__ = ("transforms",)

    def __init__(self, transforms: list[TransformStamped]) -> None:
        self.transforms = transforms


class Pose:
    __slots__ = ("position", "orientation")

    def __init__(self, position: Vec3, orientation: Quat) -> None:
        self.position = position
        self.orientation = orientation


class PoseStamped:
    __slots__ = ("header", "pose")

    def __init__(self, header: Header, pose: Pose) -> None:
        self.header = header
        self.pose = pose


class PointField:
    __slots__ = ("name", "offset", "datatype", "count")

    def __init__(self, name: str, offset: int, datatype: int, count: int) -> None:
        self.name = name
        self.offset = offset
        self.datatype = datatype
        self.count = count


class PointCloud2:
    __slots__ = (
        "header",
        "height",
        "width",
        "fields",
        "is_bigendian",
        "point_step",
        "row_step",
        "data",
        "is_dense",
    )

    def __init__(self, **kw: Any) -> None:
        for k, v in kw.items():
            setattr(self, k, v)


class NavSatStatus:
    __slots__ = ("status", "service")

    def __init__(self, status: int, service: int) -> None:
        self.status = status
        self.service = service


class NavSatFix:
    __slots__ = (
        "header",
        "status",
        "latitude",
        "longitude",
        "altitude",
        "position_covariance",
        "position_covariance_type",
    )

    def __init__(self, **kw: Any) -> None:
        for k, v in kw.items():
            setattr(self, k, v)


_I8 = struct.Struct("<b")
_U16 = struct.Struct("<H")
_D12 = struct.Struct("<12d")


def _align(o: int, n: int) -> int:
    # offsets count from the end of the 4-byte encapsulation header
    return o + (-(o - 4) % n)


def _string(b: bytes | memoryview, o: int) -> tuple[str, int]:
    (n,) = _U32.unpack_from(b, o)
    o += 4
    if n == 0 or o + n > len(b):
        raise ValueError("bad string")
    s = bytes(b[o : o + n - 1]).decode()
    return s, o + n


def _header(b: bytes | memoryview, o: int) -> tuple[Header, int]:
    sec, nsec = _TIME.unpack_from(b, o)
    frame, o = _string(b, o + 8)
    return Header(Time(sec, nsec), frame), o


def _ends_here(b: bytes | memoryview, o: int) -> bool:
    """The standard layout ends at ``o``; writers may pad the payload to 4 bytes."""
    return o <= len(b) <= o + 3


#: Layouts seen, by payload length: (offset of the doubles, the bytes from the frame name's
#: length up to the doubles, frame, child). A recording repeats the same frames in every
#: message, so after the first the names and offsets are reused once those bytes match.
_TF_LAYOUTS: dict[int, tuple[int, bytes, str, str]] = {}
_POSE_LAYOUTS: dict[int, tuple[int, bytes, str]] = {}
_N1_STAMP = struct.Struct("<4xIiI")  # (count, sec, nanosec) after the encapsulation header


def tf_message(b: bytes | memoryview) -> TFMessage | None:
    if bytes(b[:2]) not in _LE:
        return None
    seen = _TF_LAYOUTS.get(len(b))
    if seen is not None:
        od, mid, frame, child = seen
        n, sec, nsec = _N1_STAMP.unpack_from(b, 0)
        if n == 1 and b[16:od] == mid:
            x, y, z, qx, qy, qz, qw = _D7.unpack_from(b, od)
            tr = Transform(Vec3(x, y, z), Quat(qx, qy, qz, qw))
            return TFMessage([TransformStamped(Header(Time(sec, nsec), frame), child, tr)])
    msg, end = _tf_message(b)
    if msg is not None and len(msg.transforms) == 1 and end == len(b):
        ts = msg.transforms[0]  # its doubles are the last 56 bytes
        _TF_LAYOUTS[len(b)] = (
            end - 56,
            bytes(b[16 : end - 56]),
            ts.header.frame_id,
            ts.child_frame_id,
        )
    return msg


def _tf_message(b: bytes | memoryview) -> tuple[TFMessage | None, int]:
    """The message and the offset where its standard layout ends."""
    try:
        (n,) = _U32.unpack_from(b, 4)
        o = 8
        out = []
        for _ in range(n):
            o = _align(o, 4)
            h, o = _header(b, o)
            o = _align(o, 4)
            child, o = _string(b, o)
            o = _align(o, 8)
            x, y, z, qx, qy, qz, qw = _D7.unpack_from(b, o)
            o += 56
            out.append(TransformStamped(h, child, Transform(Vec3(x, y, z), Quat(qx, qy, qz, qw))))
    except (struct.error, ValueError, UnicodeDecodeError):
        return None, 0
    return (TFMessage(out), o) if _ends_here(b, o) else (None, 0)


def pose_stamped(b: bytes | memoryview) -> PoseStamped | None:
    if bytes(b[:2]) not in _LE:
        return None
    seen = _POSE_LAYOUTS.get(len(b))
    if seen is not None:
        od, mid, frame = seen
        if b[12:od] == mid:
            sec, nsec = _TIME.unpack_from(b, 4)
            x, y, z, qx, qy, qz, qw = _D7.unpack_from(b, od)
            return PoseStamped(
                Header(Time(sec, nsec), frame), Pose(Vec3(x, y, z), Quat(qx, qy, qz, qw))
            )
    try:
        h, o = _header(b, 4)
        o = _align(o, 8)
        x, y, z, qx, qy, qz, qw = _D7.unpack_from(b, o)
        o += 56
    except (struct.error, ValueError, UnicodeDecodeError):
        return None
    if not _ends_here(b, o):
        return None
    if o == len(b):
        _POSE_LAYOUTS[len(b)] = (o - 56, bytes(b[12 : o - 56]), h.frame_id)
    return PoseStamped(h, Pose(Vec3(x, y, z), Quat(qx, qy, qz, qw)))


def point_cloud2(b: bytes | memoryview) -> PointCloud2 | None:
    if bytes(b[:2]) not in _LE:
        return None
    try:
        h, o = _header(b, 4)
        o = _align(o, 4)
        height, width, nf = struct.unpack_from("<III", b, o)
        o += 12
        fields = []
        for _ in range(nf):
            o = _align(o, 4)
            name, o = _string(b, o)
            o = _align(o, 4)
            (off,) = _U32.unpack_from(b, o)
            dt = b[o + 4]
            o = _align(o + 5, 4)
            (cnt,) = _U32.unpack_from(b, o)
            o += 4
            fields.append(PointField(name, off, int(dt), cnt))
        big = b[o]
        o = _align(o + 1, 4)
        step, row = _U32_2.unpack_from(b, o)
        (nd,) = _U32.unpack_from(b, o + 8)
        o += 12
        if o + nd + 1 > len(b):
            return None
        data = np.frombuffer(b, dtype=np.uint8, count=nd, offset=o)
        o += nd
        dense = b[o]
        o += 1
    except (struct.error, ValueError, UnicodeDecodeError, IndexError):
        return None
    if not _ends_here(b, o) or big > 1 or dense > 1:
        return None
    return PointCloud2(
        header=h,
        height=height,
        width=width,
        fields=fields,
        is_bigendian=bool(big),
        point_step=step,
        row_step=row,
        data=data,
        is_dense=bool(dense),
    )


def nav_sat_fix(b: bytes | memoryview) -> NavSatFix | None:
    if bytes(b[:2]) not in _LE:
        return None
    try:
        h, o = _header(b, 4)
        (st,) = _I8.unpack_from(b, o)  # int8 status, then uint16 service (2-aligned)
        o = _align(o + 1, 2)
        (sv,) = _U16.unpack_from(b, o)
        o = _align(o + 2, 8)
        v = _D12.unpack_from(b, o)
        o += 96
        kind = b[o]
        o += 1
    except (struct.error, ValueError, UnicodeDecodeError, IndexError):
        return None
    if not _ends_here(b, o):
        return None
    return NavSatFix(
        header=h,
        status=NavSatStatus(st, sv),
        latitude=v[0],
        longitude=v[1],
        altitude=v[2],
        position_covariance=np.array(v[3:], dtype=np.float64),
        position_covariance_type=int(kind),
    )


#: ROS2 type name -> decoder
DECODERS: dict[str, Callable[[Any], Any]] = {
    "tf2_msgs/msg/TFMessage": tf_message,
    "geometry_msgs/msg/PoseStamped": pose_stamped,
    "sensor_msgs/msg/PointCloud2": point_cloud2,
    "sensor_msgs/msg/NavSatFix": nav_sat_fix,
}

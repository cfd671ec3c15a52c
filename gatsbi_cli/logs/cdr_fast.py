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
from collections.abc import Callable, Sequence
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
    head = _pose_head(b)
    if head is None:
        return None
    h, od = head
    x, y, z, qx, qy, qz, qw = _D7.unpack_from(b, od)
    if od + 56 == len(b):
        _POSE_LAYOUTS[len(b)] = (od, bytes(b[12:od]), h.frame_id)
    return PoseStamped(h, Pose(Vec3(x, y, z), Quat(qx, qy, qz, qw)))


def _pose_head(b: bytes | memoryview) -> tuple[Header, int] | None:
    """A PoseStamped's header and the offset of its 7 doubles, when its standard layout ends
    after them; None otherwise."""
    try:
        h, o = _header(b, 4)
        o = _align(o, 8)
        _D7.unpack_from(b, o)
    except (struct.error, ValueError, UnicodeDecodeError):
        return None
    return (h, o) if _ends_here(b, o + 56) else None


#: The last cloud layout seen: (bytes of the frame name, 4-aligned; frame; field count; bytes of
#: the field list; the fields). A recording repeats them in every message of a topic.
_PC2_LAYOUT: list[tuple[bytes, str, int, bytes, list[PointField]]] = []
_III = struct.Struct("<III")


def point_cloud2(b: bytes | memoryview) -> PointCloud2 | None:
    if bytes(b[:2]) not in _LE:
        return None
    try:
        fields: list[PointField] | None = None
        if _PC2_LAYOUT:  # the frame and field list of the last message, when the bytes match
            fb, frame, n_f, lb, known = _PC2_LAYOUT[0]
            o = 12 + len(fb)
            if b[12:o] == fb:
                height, width, nf = _III.unpack_from(b, o)
                if nf == n_f and b[o + 12 : o + 12 + len(lb)] == lb:
                    sec, nsec = _TIME.unpack_from(b, 4)
                    h = Header(Time(sec, nsec), frame)
                    fields = list(known)
                    o += 12 + len(lb)
        if fields is None:
            h, o = _header(b, 4)
            o = _align(o, 4)
            o_hw = o
            height, width, nf = _III.unpack_from(b, o)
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
            _PC2_LAYOUT[:] = [
                (bytes(b[12:o_hw]), h.frame_id, nf, bytes(b[o_hw + 12 : o]), list(fields))
            ]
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


# -- many messages at once -----------------------------------------------------------------------
POSE_STAMPED = "geometry_msgs/msg/PoseStamped"
#: Prototype layouts tried per payload length before the rest go one by one.
_MAX_LAYOUTS = 16


def _tf_layout(b: bytes | memoryview) -> tuple[int, int, tuple[str, ...]] | None:
    """(start of the bytes that fix the layout, offset of the doubles, (frame, child)) of a
    TFMessage with one transform as :func:`tf_message` decodes it; None otherwise."""
    if bytes(b[:2]) not in _LE:
        return None
    msg, end = _tf_message(b)
    if msg is None or len(msg.transforms) != 1:
        return None
    ts = msg.transforms[0]  # its doubles are the 56 bytes before the layout's end
    return 16, end - 56, (ts.header.frame_id, ts.child_frame_id)


def _pose_layout(b: bytes | memoryview) -> tuple[int, int, tuple[str, ...]] | None:
    """(start of the bytes that fix the layout, offset of the doubles, (frame,)) of a
    PoseStamped as :func:`pose_stamped` decodes it; None otherwise."""
    if bytes(b[:2]) not in _LE:
        return None
    head = _pose_head(b)
    return None if head is None else (12, head[1], (head[0].frame_id,))


class Rows:
    """Messages of one type decoded together: per message its layout (``layout[i]`` indexes
    ``names``; -1: not decoded here, decode it on its own), header stamp and 7 doubles
    (position or translation x, y, z, then the quaternion x, y, z, w)."""

    __slots__ = ("layout", "names", "sec", "nanosec", "values")

    def __init__(self, m: int) -> None:
        self.layout = np.full(m, -1, dtype=np.int64)
        self.names: list[tuple[str, ...]] = []
        self.sec = np.zeros(m, dtype=np.int64)
        self.nanosec = np.zeros(m, dtype=np.int64)
        self.values = np.zeros((m, 7), dtype=np.float64)


def decode_rows(msgtype: str, payloads: Sequence[bytes | memoryview]) -> Rows:
    """The ``tf2_msgs/msg/TFMessage`` (one transform each) or ``geometry_msgs/msg/PoseStamped``
    payloads that :func:`tf_message` / :func:`pose_stamped` decode with the standard layout,
    decoded with NumPy over all messages of the same length and layout at once; the same
    numbers those decoders give. Any other message is left (layout -1) to the caller."""
    tf = msgtype == "tf2_msgs/msg/TFMessage"
    layout_of = _tf_layout if tf else _pose_layout
    st = 8 if tf else 4  # offset of the header stamp
    m = len(payloads)
    out = Rows(m)
    if m == 0:
        return out
    lengths = np.fromiter((len(p) for p in payloads), dtype=np.int64, count=m)
    for n in sorted(set(lengths.tolist())):
        idx = np.flatnonzero(lengths == n)
        if n < 24:
            continue
        a = np.frombuffer(b"".join([payloads[i] for i in idx.tolist()]), dtype=np.uint8)
        a = a.reshape(idx.size, n)
        rem = np.arange(idx.size)
        tries = 0
        while rem.size and tries < _MAX_LAYOUTS:
            tries += 1
            lay = layout_of(payloads[int(idx[rem[0]])])
            if lay is None or lay[1] + 56 > n:
                rem = rem[1:]
                continue
            ms, od, names = lay
            sub = a[rem]
            ok = (sub[:, 0] == 0) & (sub[:, 1] == 1) & (sub[:, ms:od] == sub[0, ms:od]).all(axis=1)
            if tf:
                ok &= (sub[:, 4:8] == np.array([1, 0, 0, 0], dtype=np.uint8)).all(axis=1)
            rows = idx[rem[ok]]
            got = sub[ok]
            out.layout[rows] = len(out.names)
            out.names.append(names)
            out.sec[rows] = np.ascontiguousarray(got[:, st : st + 4]).view("<i4").reshape(-1)
            out.nanosec[rows] = (
                np.ascontiguousarray(got[:, st + 4 : st + 8]).view("<u4").reshape(-1)
            )
            out.values[rows] = np.ascontiguousarray(got[:, od : od + 56]).view("<f8").reshape(-1, 7)
            rem = rem[~ok]
    return out

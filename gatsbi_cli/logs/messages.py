"""Readers for the few message types gatsbi uses, over both message flavours.

rosbags objects (``stamp.sec``/``stamp.nanosec``, ``data`` as a uint8 array) and genpy objects
from ``mcap_ros1`` (``stamp.secs``/``stamp.nsecs``, ``data`` as bytes) share field names
otherwise, so small accessors here hide the difference.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from datetime import datetime, timezone
from typing import Protocol, cast

import numpy as np

from gatsbi_cli.logs.pointcloud import Cloud, FieldLike, Payload, decode_pointcloud2

POINTCLOUD2 = "sensor_msgs/msg/PointCloud2"
NAVSATFIX = "sensor_msgs/msg/NavSatFix"
TFMESSAGE = "tf2_msgs/msg/TFMessage"
POSE_TYPES = (
    "geometry_msgs/msg/PoseStamped",
    "geometry_msgs/msg/PoseWithCovarianceStamped",
    "nav_msgs/msg/Odometry",
)


# The message fields gatsbi reads, as read-only protocols: a rosbags dataclass and a genpy
# object from ``mcap_ros1`` both fit, and a test can hand in a ``SimpleNamespace``.


class Ros2Time(Protocol):
    """``builtin_interfaces/Time`` (rosbags, ROS2 and ROS1 alike): ``sec``, ``nanosec``."""

    @property
    def sec(self) -> int: ...
    @property
    def nanosec(self) -> int: ...


class Ros1Time(Protocol):
    """A genpy ``rospy.Time`` (``mcap_ros1``): ``secs``, ``nsecs``."""

    @property
    def secs(self) -> int: ...
    @property
    def nsecs(self) -> int: ...


class HeaderMsg(Protocol):
    """``std_msgs/Header``: the stamp and the frame name."""

    @property
    def stamp(self) -> Ros2Time | Ros1Time: ...
    @property
    def frame_id(self) -> str: ...


class StampedMsg(Protocol):
    """Any message with a ``header``."""

    @property
    def header(self) -> HeaderMsg: ...


class PointCloud2Msg(StampedMsg, Protocol):
    """``sensor_msgs/PointCloud2``: the layout and the payload."""

    @property
    def height(self) -> int: ...
    @property
    def width(self) -> int: ...
    @property
    def fields(self) -> Sequence[FieldLike]: ...
    @property
    def is_bigendian(self) -> bool: ...
    @property
    def point_step(self) -> int: ...
    @property
    def row_step(self) -> int: ...
    @property
    def data(self) -> Payload: ...
    @property
    def is_dense(self) -> bool: ...


class XyzMsg(Protocol):
    """``geometry_msgs/Point`` or ``Vector3``."""

    @property
    def x(self) -> float: ...
    @property
    def y(self) -> float: ...
    @property
    def z(self) -> float: ...


class QuaternionMsg(XyzMsg, Protocol):
    """``geometry_msgs/Quaternion``: x, y, z, w."""

    @property
    def w(self) -> float: ...


class PoseMsg(Protocol):
    """``geometry_msgs/Pose``."""

    @property
    def position(self) -> XyzMsg: ...
    @property
    def orientation(self) -> QuaternionMsg: ...


class PoseStampedMsg(StampedMsg, Protocol):
    """``geometry_msgs/PoseStamped``."""

    @property
    def pose(self) -> PoseMsg: ...


class PoseWithCovarianceMsg(Protocol):
    """``geometry_msgs/PoseWithCovariance`` (the covariance is not read)."""

    @property
    def pose(self) -> PoseMsg: ...


class PoseWithCovarianceStampedMsg(StampedMsg, Protocol):
    """``geometry_msgs/PoseWithCovarianceStamped``."""

    @property
    def pose(self) -> PoseWithCovarianceMsg: ...


class OdometryMsg(PoseWithCovarianceStampedMsg, Protocol):
    """``nav_msgs/Odometry`` (the twist is not read)."""

    @property
    def child_frame_id(self) -> str: ...


#: The message types :data:`POSE_TYPES` name, in that order.
PoseTypeMsg = PoseStampedMsg | PoseWithCovarianceStampedMsg | OdometryMsg


class TransformMsg(Protocol):
    """``geometry_msgs/Transform``."""

    @property
    def translation(self) -> XyzMsg: ...
    @property
    def rotation(self) -> QuaternionMsg: ...


class TransformStampedMsg(StampedMsg, Protocol):
    """``geometry_msgs/TransformStamped``."""

    @property
    def child_frame_id(self) -> str: ...
    @property
    def transform(self) -> TransformMsg: ...


class TFMessageMsg(Protocol):
    """``tf2_msgs/TFMessage``."""

    @property
    def transforms(self) -> Sequence[TransformStampedMsg]: ...


class NavSatStatusMsg(Protocol):
    """``sensor_msgs/NavSatStatus``: ``status`` -1 no fix, >= 0 fix."""

    @property
    def status(self) -> int: ...


class NavSatFixMsg(StampedMsg, Protocol):
    """``sensor_msgs/NavSatFix``."""

    @property
    def latitude(self) -> float: ...
    @property
    def longitude(self) -> float: ...
    @property
    def altitude(self) -> float: ...
    @property
    def status(self) -> NavSatStatusMsg: ...


def norm_frame(name: str) -> str:
    """A TF frame name as compared: without a leading ``/`` (tf1 style ``/base_link``).

    Parameters
    ----------
    name : str
        The frame name.

    Returns
    -------
    str
    """
    return str(name).lstrip("/")


def stamp_ns(header: HeaderMsg) -> int:
    """A header stamp in integer nanoseconds.

    Parameters
    ----------
    header : HeaderMsg
        Either flavour (``sec``/``nanosec`` or ``secs``/``nsecs``).

    Returns
    -------
    int
        0 when the stamp is unset.
    """
    st = header.stamp
    if hasattr(st, "sec"):  # rosbags (both ROS versions)
        t2 = cast(Ros2Time, st)
        return int(t2.sec) * 1_000_000_000 + int(t2.nanosec)
    t1 = cast(Ros1Time, st)  # genpy, from mcap_ros1
    return int(t1.secs) * 1_000_000_000 + int(t1.nsecs)


def msg_time(header: HeaderMsg, log_ns: int) -> tuple[float, bool]:
    """A message's time: the header stamp, or the log time when the header's is zero.

    Parameters
    ----------
    header : HeaderMsg
        The message's header.
    log_ns : int
        The log time of the message, nanoseconds.

    Returns
    -------
    stamp : float
        Seconds.
    from_header : bool
        False when the log time was used.
    """
    ns = stamp_ns(header)
    if ns == 0:
        return log_ns * 1e-9, False
    return ns * 1e-9, True


def cloud_from_msg(msg: PointCloud2Msg, stamp: float) -> Cloud:
    """Decode a PointCloud2 message (either flavour).

    Parameters
    ----------
    msg : PointCloud2Msg
        The message.
    stamp : float
        Its time, seconds (see :func:`msg_time`).

    Returns
    -------
    Cloud
        Points in the sensor frame, invalid returns removed, every other field kept.

    Raises
    ------
    LogError
        No ``x``, ``y``, ``z`` fields, or a payload that does not match the layout.
    """
    return decode_pointcloud2(
        msg.height,
        msg.width,
        msg.fields,
        bool(msg.is_bigendian),
        msg.point_step,
        msg.row_step,
        msg.data,
        stamp=stamp,
        frame_id=norm_frame(msg.header.frame_id),
    )


@dataclass
class PoseSample:
    """A pose of ``child`` (may be '' when the message does not say) in ``frame`` at ``stamp``.

    ``p``: (3,) float64, ``q``: (4,) float64 quaternion x, y, z, w.
    """

    stamp: float
    frame: str
    child: str
    p: np.ndarray
    q: np.ndarray


def _vec(v: XyzMsg) -> np.ndarray:
    return np.array([float(v.x), float(v.y), float(v.z)], dtype=np.float64)


def _quat(q: QuaternionMsg) -> np.ndarray:
    return np.array([float(q.x), float(q.y), float(q.z), float(q.w)], dtype=np.float64)


def pose_from_msg(msg: PoseTypeMsg, msgtype: str, log_ns: int) -> tuple[PoseSample, bool]:
    """A pose sample of a PoseStamped, PoseWithCovarianceStamped or Odometry message.

    Parameters
    ----------
    msg : PoseStampedMsg, PoseWithCovarianceStampedMsg or OdometryMsg
        The message.
    msgtype : str
        Its type name (ROS2 spelling, one of :data:`POSE_TYPES`).
    log_ns : int
        Its log time, nanoseconds.

    Returns
    -------
    sample : PoseSample
        The pose in the header's frame; ``child`` is Odometry's ``child_frame_id``, else ''.
    from_header : bool
        False when the log time stood in for a zero header stamp.
    """
    stamp, from_header = msg_time(msg.header, log_ns)
    pose: PoseMsg
    if msgtype.endswith("/PoseStamped"):
        pose, child = cast(PoseStampedMsg, msg).pose, ""
    elif msgtype.endswith("/Odometry"):
        odom = cast(OdometryMsg, msg)
        pose, child = odom.pose.pose, norm_frame(odom.child_frame_id)
    else:
        pose, child = cast(PoseWithCovarianceStampedMsg, msg).pose.pose, ""
    sample = PoseSample(
        stamp, norm_frame(msg.header.frame_id), child, _vec(pose.position), _quat(pose.orientation)
    )
    return sample, from_header


def transforms_from_tf(msg: TFMessageMsg, log_ns: int) -> list[tuple[PoseSample, bool]]:
    """Every TransformStamped of a TFMessage as a pose sample parent -> child.

    Parameters
    ----------
    msg : TFMessageMsg
        The message.
    log_ns : int
        Its log time, nanoseconds.

    Returns
    -------
    list of (PoseSample, bool)
        Per transform the sample and whether its stamp came from its header.
    """
    out: list[tuple[PoseSample, bool]] = []
    for tr in msg.transforms:
        stamp, from_header = msg_time(tr.header, log_ns)
        out.append(
            (
                PoseSample(
                    stamp,
                    norm_frame(tr.header.frame_id),
                    norm_frame(tr.child_frame_id),
                    _vec(tr.transform.translation),
                    _quat(tr.transform.rotation),
                ),
                from_header,
            )
        )
    return out


@dataclass
class Fix:
    """A NavSatFix: WGS84 degrees / metres; ``status`` -1 no fix, >= 0 fix."""

    stamp: float
    lat: float
    lon: float
    alt: float
    status: int

    @property
    def valid(self) -> bool:
        """True when the status is >= 0 (a fix) and latitude, longitude, altitude are finite and in range."""
        return (
            self.status >= 0
            and bool(np.isfinite([self.lat, self.lon, self.alt]).all())
            and (-90.0 <= self.lat <= 90.0 and -180.0 <= self.lon <= 180.0)
        )


def fix_from_msg(msg: NavSatFixMsg, log_ns: int) -> Fix:
    """A :class:`Fix` from a ``sensor_msgs/NavSatFix`` message.

    Parameters
    ----------
    msg : NavSatFixMsg
        The message.
    log_ns : int
        Its log time, nanoseconds (used when the header stamp is zero).

    Returns
    -------
    Fix
        Valid or not (see :attr:`Fix.valid`).
    """
    stamp, _ = msg_time(msg.header, log_ns)
    return Fix(
        stamp,
        float(msg.latitude),
        float(msg.longitude),
        float(msg.altitude),
        int(msg.status.status),
    )


def iso(t: float) -> str:
    """Seconds since the epoch as ISO 8601 UTC with milliseconds.

    Parameters
    ----------
    t : float
        Seconds since the Unix epoch.

    Returns
    -------
    str
        E.g. ``2023-11-14T22:13:20.000Z``.
    """
    return (
        datetime.fromtimestamp(t, tz=timezone.utc)
        .isoformat(timespec="milliseconds")
        .replace("+00:00", "Z")
    )


#: Header stamps this far (seconds) from log times are reported.
STAMP_DISAGREE_S = 10.0

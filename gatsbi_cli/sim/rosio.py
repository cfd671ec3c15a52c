"""Write a simulated :class:`~gatsbi_cli.sim.flight.Flight` as a ROS1 bag, a ROS2 bag or a bare MCAP.

Writers are rosbags' own (``rosbags.rosbag1.Writer``; ``rosbags.rosbag2.Writer`` with mcap
storage); types come from rosbags typestores (ROS1 Noetic for ``.bag``, ROS2 Humble otherwise).

Topics: ``/lidar/points`` and (optional) ``/lidar/bridge_points`` sensor_msgs/PointCloud2 in frame
``lidar``: x, y, z, intensity, time float32, ring uint16, label uint8 (point_step 24, little
endian, unorganized, ``is_dense`` false because drop-outs are NaN rows). ``time`` is the firing time
in seconds after the header stamp (the sweep start); each point is in the lidar frame at its own
firing, so exact placement needs the pose at ``stamp + time``. ``/tf`` map -> base_link and
``/pose`` geometry_msgs/PoseStamped (frame map) at the pose rate, ``/tf_static`` base_link -> lidar
once (latched / transient-local), ``/fix`` sensor_msgs/NavSatFix (frame base_link). Clouds are
recorded when their sweep ends (record time = stamp + sweep period), everything else at its stamp.
A flight with photos (``gatsbi sim --fly-mission``) also writes ``/mavros/camera/image_captured``
mavros_msgs/CameraImageCaptured, one per photo: ``geo`` the camera's WGS84 position (altitude
above the ellipsoid, as mavros publishes it), ``orientation`` the camera (x forward, y left, z
up) in ENU, ``relative_alt`` metres above the take-off pose, ``capture_result`` 1.
"""

from __future__ import annotations

import contextlib
import os
import shutil
import tempfile
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from gatsbi_cli.errors import SimError
from gatsbi_cli.sim.flight import Flight, SimScan, matrix_to_quat

CLOUD_TOPIC = "/lidar/points"
PHOTO_TOPIC = "/mavros/camera/image_captured"
BRIDGE_TOPIC = "/lidar/bridge_points"
FORMATS = ("ros1", "ros2", "mcap")

POINT_DTYPE = np.dtype(
    {
        "names": ["x", "y", "z", "intensity", "time", "ring", "label"],
        "formats": ["<f4", "<f4", "<f4", "<f4", "<f4", "<u2", "u1"],
        "offsets": [0, 4, 8, 12, 16, 20, 22],
        "itemsize": 24,
    }
)
# name, offset, PointField datatype (7 FLOAT32, 4 UINT16, 2 UINT8)
_FIELDS = [
    ("x", 0, 7),
    ("y", 4, 7),
    ("z", 8, 7),
    ("intensity", 12, 7),
    ("time", 16, 7),
    ("ring", 20, 4),
    ("label", 22, 2),
]


def format_for(path: str | os.PathLike[str], fmt: str | None = None) -> str:
    """The log format of an output path.

    Parameters
    ----------
    path : str or os.PathLike
        The output: ``.bag`` is ros1, ``.mcap`` bare mcap, no suffix a ros2 bag directory.
    fmt : str, optional
        ``ros1``, ``ros2`` or ``mcap`` (or ``auto``/None: by the suffix).

    Returns
    -------
    str

    Raises
    ------
    SimError
        An unknown format, or a suffix that says none.
    """
    if fmt not in (None, "auto"):
        if fmt not in FORMATS:
            raise SimError(f"log format {fmt!r} unknown; choose auto, {', '.join(FORMATS)}")
        return fmt
    p = Path(path)
    suffix = p.suffix.lower()
    if suffix == ".bag":
        return "ros1"
    if suffix == ".mcap":
        return "mcap"
    if suffix == "" or p.is_dir():
        return "ros2"
    raise SimError(
        f"cannot tell the log format of {str(path)!r} from its suffix {suffix!r}; "
        "use .bag (ROS1), .mcap (bare MCAP), a directory name (ROS2 bag) or --format"
    )


def _typestore(ros1: bool) -> Any:
    from rosbags.typesys import Stores, get_types_from_msg, get_typestore

    ts = get_typestore(Stores.ROS1_NOETIC if ros1 else Stores.ROS2_HUMBLE)
    if "tf2_msgs/msg/TFMessage" not in ts.types:
        ts.register(
            get_types_from_msg(
                "geometry_msgs/TransformStamped[] transforms", "tf2_msgs/msg/TFMessage"
            )
        )
    from gatsbi_cli.logs.photos import register_photo_types

    register_photo_types(ts)
    return ts


class _Msgs:
    """Message builders for one typestore (ROS1 headers carry ``seq``)."""

    def __init__(self, ts: Any, ros1: bool) -> None:
        self.ts = ts
        self.ros1 = ros1
        self.T = ts.types
        self.seq: dict[str, int] = {}

    def header(self, stamp: float, frame: str, topic: str) -> Any:
        sec = int(np.floor(stamp))
        nsec = int(round((stamp - sec) * 1e9))
        if nsec >= 1_000_000_000:
            sec, nsec = sec + 1, nsec - 1_000_000_000
        t = self.T["builtin_interfaces/msg/Time"](sec=sec, nanosec=nsec)
        if self.ros1:
            n = self.seq.get(topic, 0)
            self.seq[topic] = n + 1
            return self.T["std_msgs/msg/Header"](seq=n, stamp=t, frame_id=frame)
        return self.T["std_msgs/msg/Header"](stamp=t, frame_id=frame)

    def cloud(self, stamp: float, scan: SimScan, mask: NDArray[np.bool_] | None, topic: str) -> Any:
        sel = slice(None) if mask is None else mask
        rec = np.zeros(len(scan.points_lidar[sel]), dtype=POINT_DTYPE)
        for i, name in enumerate("xyz"):
            rec[name] = scan.points_lidar[sel][:, i]
        rec["intensity"] = scan.intensity[sel]
        rec["time"] = scan.time[sel]
        rec["ring"] = scan.ring[sel]
        rec["label"] = scan.label[sel]
        pf = self.T["sensor_msgs/msg/PointField"]
        fields = [pf(name=n, offset=o, datatype=d, count=1) for n, o, d in _FIELDS]
        data = np.frombuffer(rec.tobytes(), dtype=np.uint8)
        return self.T["sensor_msgs/msg/PointCloud2"](
            header=self.header(stamp, "lidar", topic),
            height=1,
            width=len(rec),
            fields=fields,
            is_bigendian=False,
            point_step=POINT_DTYPE.itemsize,
            row_step=POINT_DTYPE.itemsize * len(rec),
            data=data,
            is_dense=bool(np.isfinite(rec["x"]).all()),
        )

    def transform(
        self,
        stamp: float,
        parent: str,
        child: str,
        p: NDArray[np.float64],
        q: NDArray[np.float64],
        topic: str,
    ) -> Any:
        T = self.T
        tr = T["geometry_msgs/msg/Transform"](
            translation=T["geometry_msgs/msg/Vector3"](x=float(p[0]), y=float(p[1]), z=float(p[2])),
            rotation=T["geometry_msgs/msg/Quaternion"](
                x=float(q[0]), y=float(q[1]), z=float(q[2]), w=float(q[3])
            ),
        )
        ts = T["geometry_msgs/msg/TransformStamped"](
            header=self.header(stamp, parent, topic), child_frame_id=child, transform=tr
        )
        return T["tf2_msgs/msg/TFMessage"](transforms=[ts])

    def pose(self, stamp: float, p: NDArray[np.float64], q: NDArray[np.float64], topic: str) -> Any:
        T = self.T
        pose = T["geometry_msgs/msg/Pose"](
            position=T["geometry_msgs/msg/Point"](x=float(p[0]), y=float(p[1]), z=float(p[2])),
            orientation=T["geometry_msgs/msg/Quaternion"](
                x=float(q[0]), y=float(q[1]), z=float(q[2]), w=float(q[3])
            ),
        )
        return T["geometry_msgs/msg/PoseStamped"](
            header=self.header(stamp, "map", topic), pose=pose
        )

    def fix(self, stamp: float, lla: NDArray[np.float64], topic: str) -> Any:
        T = self.T
        status = T["sensor_msgs/msg/NavSatStatus"](status=0, service=1)
        cov = np.diag([0.25, 0.25, 0.64]).ravel().astype(np.float64)
        return T["sensor_msgs/msg/NavSatFix"](
            header=self.header(stamp, "base_link", topic),
            status=status,
            latitude=float(lla[0]),
            longitude=float(lla[1]),
            altitude=float(lla[2]),
            position_covariance=cov,
            position_covariance_type=2,
        )

    def photo(self, stamp: float, flight: Flight, i: int, topic: str) -> Any:
        T = self.T
        sh = flight.shots
        assert sh is not None
        lla = flight.home.map_to_geodetic(sh.p[i : i + 1])[0]
        q = sh.quaternions()[i]
        return T["mavros_msgs/msg/CameraImageCaptured"](
            header=self.header(stamp, "map", topic),
            orientation=T["geometry_msgs/msg/Quaternion"](
                x=float(q[0]), y=float(q[1]), z=float(q[2]), w=float(q[3])
            ),
            geo=T["geographic_msgs/msg/GeoPoint"](
                latitude=float(lla[0]), longitude=float(lla[1]), altitude=float(lla[2])
            ),
            relative_alt=float(sh.p[i, 2] - flight.home.p_map[2]),
            image_index=i,
            capture_result=1,
            file_url=f"photo_{i:05d}.jpg",
        )

    def serialize(self, msg: Any) -> bytes:
        if self.ros1:
            return bytes(self.ts.serialize_ros1(msg, msg.__msgtype__))
        return bytes(self.ts.serialize_cdr(msg, msg.__msgtype__))


def _events(flight: Flight, bridge_topic: bool) -> list[tuple[int, int, str, Any]]:
    """All messages as (record time ns, order, topic, payload spec), sorted by record time."""
    ev: list[tuple[int, int, str, Any]] = []
    period = 1.0 / flight.config.lidar.rate_hz
    t0 = float(flight.pose_t[0])
    ev.append((int(round(t0 * 1e9)), 0, "/tf_static", None))
    for i, s in enumerate(flight.scans):
        ns = int(round((s.stamp + period) * 1e9))
        ev.append((ns, 1, CLOUD_TOPIC, i))
        if bridge_topic:
            ev.append((ns, 2, BRIDGE_TOPIC, i))
    for i, t in enumerate(flight.pose_t):
        ns = int(round(float(t) * 1e9))
        ev.append((ns, 3, "/tf", i))
        ev.append((ns, 4, "/pose", i))
    for i, t in enumerate(flight.fix_t):
        ev.append((int(round(float(t) * 1e9)), 5, "/fix", i))
    for i, t in enumerate(flight.shots.t if flight.shots is not None else []):
        ev.append((int(round(float(t) * 1e9)), 6, PHOTO_TOPIC, i))
    ev.sort(key=lambda e: (e[0], e[1], e[3] if isinstance(e[3], int) else -1))
    return ev


def _payloads(flight: Flight, m: _Msgs, bridge_topic: bool) -> Any:
    q_bl = matrix_to_quat(flight.T_base_lidar[None, :3, :3])[0]
    for ns, _, topic, i in _events(flight, bridge_topic):
        if topic == "/tf_static":
            msg = m.transform(
                float(flight.pose_t[0]),
                "base_link",
                "lidar",
                flight.T_base_lidar[:3, 3],
                q_bl,
                topic,
            )
        elif topic == CLOUD_TOPIC:
            msg = m.cloud(flight.scans[i].stamp, flight.scans[i], None, topic)
        elif topic == BRIDGE_TOPIC:
            msg = m.cloud(flight.scans[i].stamp, flight.scans[i], flight.scans[i].label == 1, topic)
        elif topic == "/tf":
            msg = m.transform(
                float(flight.pose_t[i]),
                "map",
                "base_link",
                flight.pose_p[i],
                flight.pose_q[i],
                topic,
            )
        elif topic == "/pose":
            msg = m.pose(float(flight.pose_t[i]), flight.pose_p[i], flight.pose_q[i], topic)
        elif topic == PHOTO_TOPIC:
            assert flight.shots is not None
            msg = m.photo(float(flight.shots.t[i]), flight, i, topic)
        else:
            msg = m.fix(float(flight.fix_t[i]), flight.fix_lla[i], topic)
        yield ns, topic, msg


_TYPES = {
    CLOUD_TOPIC: "sensor_msgs/msg/PointCloud2",
    BRIDGE_TOPIC: "sensor_msgs/msg/PointCloud2",
    "/tf": "tf2_msgs/msg/TFMessage",
    "/tf_static": "tf2_msgs/msg/TFMessage",
    "/pose": "geometry_msgs/msg/PoseStamped",
    "/fix": "sensor_msgs/msg/NavSatFix",
    PHOTO_TOPIC: "mavros_msgs/msg/CameraImageCaptured",
}


def _topics(flight: Flight, bridge_topic: bool) -> dict[str, str]:
    """The topics (name -> type) of ``flight``'s log."""
    return {
        t: typ
        for t, typ in _TYPES.items()
        if (t != BRIDGE_TOPIC or bridge_topic) and (t != PHOTO_TOPIC or flight.shots is not None)
    }


def _write_ros1(flight: Flight, path: Path, bridge_topic: bool, compression: str) -> None:
    from rosbags.rosbag1 import Writer

    ts = _typestore(True)
    m = _Msgs(ts, True)
    w = Writer(path)
    if compression == "lz4":
        w.set_compression(Writer.CompressionFormat.LZ4)
    elif compression == "bz2":
        w.set_compression(Writer.CompressionFormat.BZ2)
    with w:
        conns = {}
        for topic, typ in _topics(flight, bridge_topic).items():
            conns[topic] = w.add_connection(
                topic,
                typ,
                typestore=ts,
                callerid="/gatsbi_sim",
                latching=1 if topic == "/tf_static" else None,
            )
        for ns, topic, msg in _payloads(flight, m, bridge_topic):
            w.write(conns[topic], ns, m.serialize(msg))


def _write_ros2(flight: Flight, path: Path, bridge_topic: bool, compression: str) -> None:
    from rosbags.interfaces import (
        Qos,
        QosDurability,
        QosHistory,
        QosLiveliness,
        QosReliability,
        QosTime,
    )
    from rosbags.rosbag2 import StoragePlugin, Writer
    from rosbags.rosbag2.enums import CompressionFormat, CompressionMode

    ts = _typestore(False)
    m = _Msgs(ts, False)
    zero = QosTime(0, 0)
    latched = Qos(
        QosHistory.KEEP_LAST,
        1,
        QosReliability.RELIABLE,
        QosDurability.TRANSIENT_LOCAL,
        zero,
        zero,
        QosLiveliness.AUTOMATIC,
        zero,
        False,
    )
    w = Writer(path, version=9, storage_plugin=StoragePlugin.MCAP)
    if compression == "zstd":
        w.set_compression(CompressionMode.STORAGE, CompressionFormat.ZSTD)
    with w:
        conns = {}
        for topic, typ in _topics(flight, bridge_topic).items():
            qos = (latched,) if topic == "/tf_static" else ()
            conns[topic] = w.add_connection(topic, typ, typestore=ts, offered_qos_profiles=qos)
        for ns, topic, msg in _payloads(flight, m, bridge_topic):
            w.write(conns[topic], ns, m.serialize(msg))


def write_log(
    flight: Flight,
    path: str | os.PathLike[str],
    fmt: str | None = None,
    bridge_topic: bool = False,
    compression: str = "auto",
) -> dict[str, Any]:
    """Write a simulated flight as a log; files are written beside the target and renamed into
    place (an existing file is replaced; a ROS2 bag directory must not exist yet).

    Parameters
    ----------
    flight : Flight
        What :func:`gatsbi_cli.sim.flight.simulate_flight` flew.
    path : str or os.PathLike
        ``NAME.bag`` (ROS1), ``NAME.mcap`` (bare MCAP) or a new directory ``NAME`` (ROS2 bag).
    fmt : {"ros1", "ros2", "mcap"}, optional
        Default: by the suffix of ``path``.
    bridge_topic : bool
        Also write ``/lidar/bridge_points`` (the label-1 points of each sweep).
    compression : str
        auto (lz4 chunks for ros1, zstd chunks for ros2/mcap), none, lz4 or bz2 (ros1 only),
        zstd (ros2/mcap only).

    Returns
    -------
    dict
        The flight's summary plus ``path``, ``format``, ``topics``, ``compression``, ``bytes``.

    Raises
    ------
    SimError
        The folder is missing, the format and compression do not go together, or a ROS2 bag
        directory exists already.
    """
    kind, compression = resolve_output(path, fmt, compression)
    target = Path(path)
    parent = target.parent if str(target.parent) else Path(".")
    if not parent.is_dir():
        raise SimError(f"output directory {str(parent)!r} does not exist; create it first")
    if kind == "ros2" and target.exists():
        raise SimError(
            f"{str(target)!r} exists already; a ROS2 bag is a new directory, remove it or choose another name"
        )
    if kind != "ros2" and target.is_dir():
        raise SimError(f"{str(target)!r} is a directory; give a file name ending in .bag or .mcap")
    tmpdir = Path(tempfile.mkdtemp(prefix=f".{target.name}.", dir=parent))
    try:
        if kind == "ros1":
            tmp = tmpdir / "log.bag"
            _write_ros1(flight, tmp, bridge_topic, compression)
            os.replace(tmp, target)
        elif kind == "mcap":
            bag = tmpdir / "bag"
            _write_ros2(flight, bag, bridge_topic, compression)
            os.replace(bag / "bag.mcap", target)
        else:
            bag = tmpdir / target.name
            _write_ros2(flight, bag, bridge_topic, compression)
            os.replace(bag, target)
    finally:
        with contextlib.suppress(OSError):
            shutil.rmtree(tmpdir)
    summary = flight.summary()
    summary.update(
        {
            "path": str(target),
            "format": kind,
            "topics": list(_topics(flight, bridge_topic)),
            "compression": compression,
            "bytes": _size(target),
        }
    )
    return summary


COMPRESSIONS = ("auto", "none", "lz4", "bz2", "zstd")


def resolve_output(
    path: str | os.PathLike[str], fmt: str | None, compression: str
) -> tuple[str, str]:
    """The format and compression of an output path, checked before any simulation runs.

    Parameters
    ----------
    path : str or os.PathLike
        The output (see :func:`format_for`).
    fmt : str, optional
        The format asked for.
    compression : str
        ``auto``, ``none``, ``lz4``, ``bz2`` or ``zstd``.

    Returns
    -------
    format, compression : str
        ``auto`` resolved (lz4 for ros1, zstd for ros2 and mcap).

    Raises
    ------
    SimError
        An unknown format or compression, or one the format cannot use.
    """
    kind = format_for(path, fmt)
    return kind, _compression_for(kind, compression)


def _compression_for(kind: str, compression: str) -> str:
    if compression not in COMPRESSIONS:
        raise SimError(f"compression {compression!r} unknown; choose {', '.join(COMPRESSIONS)}")
    if compression == "auto":
        return "lz4" if kind == "ros1" else "zstd"
    allowed = ("none", "lz4", "bz2") if kind == "ros1" else ("none", "zstd")
    if compression not in allowed:
        raise SimError(
            f"compression {compression!r} is not available for {kind} logs; use {' or '.join(allowed)}"
        )
    return compression


def _size(p: Path) -> int:
    if p.is_dir():
        return sum(f.stat().st_size for f in p.rglob("*") if f.is_file())
    return p.stat().st_size

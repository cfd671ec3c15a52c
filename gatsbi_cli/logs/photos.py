"""Photo events of a flown log: where each photo was taken from and where the camera looked.

Three sources, tried in this order (see :func:`read_photos`):

1. a ``mavros_msgs/CameraImageCaptured`` topic (MAVLink ``CAMERA_IMAGE_CAPTURED`` as mavros
   publishes it): the camera's WGS84 position (``geo``; mavros gives the altitude above the
   ellipsoid) and its orientation quaternion (camera x forward, y left, z up, rotated into ENU).
   The camera's forward axis gives the ENU yaw and the pitch. Failed captures
   (``capture_result`` 0) and photos without an orientation (zero quaternion) are skipped;
2. the stamps of a ``sensor_msgs/Image`` / ``CompressedImage`` topic: the pose of the body at
   each stamp gives position and heading; the gimbal pitch is the flown mission's at the photo
   point nearest to that pose (``--flown-mission`` is needed);
3. ``--flown-mission`` alone: a photo point of the mission counts as taken when the flown
   poses passed within its acceptance radius (MAVLink param 2, at least
   :data:`MIN_ACCEPT_M`); position, heading and gimbal pitch are the mission's.

Positions are in the frame of the log's poses plus ``shift`` (a later flight's frame placed in
the map frame, :mod:`gatsbi_cli.flights`). The message definition below is mavros' own
(``mavros_msgs/msg/CameraImageCaptured.msg``); it is registered into rosbags' typestores when a
log does not carry it.
"""

from __future__ import annotations

import math
import os
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from gatsbi_cli.errors import LogError, UsageError
from gatsbi_cli.geo import GeoHome

CAMERA_CAPTURED = "mavros_msgs/msg/CameraImageCaptured"
GEOPOINT = "geographic_msgs/msg/GeoPoint"
IMAGE_TYPES = ("sensor_msgs/msg/Image", "sensor_msgs/msg/CompressedImage")
CAMERA_CAPTURED_MSG = """\
std_msgs/Header header
geometry_msgs/Quaternion orientation
geographic_msgs/GeoPoint geo
float32 relative_alt
int32 image_index
int8 capture_result
string file_url
"""
GEOPOINT_MSG = "float64 latitude\nfloat64 longitude\nfloat64 altitude\n"
#: A mission photo point counts as flown within at least this distance (m).
MIN_ACCEPT_M = 1.0


def register_photo_types(store: object) -> None:
    """Add ``geographic_msgs/GeoPoint`` and ``mavros_msgs/CameraImageCaptured`` to a rosbags
    typestore that lacks them."""
    from rosbags.typesys import get_types_from_msg

    fielddefs = getattr(store, "fielddefs", {})
    types = {}
    if GEOPOINT not in fielddefs:
        types.update(get_types_from_msg(GEOPOINT_MSG, GEOPOINT))
    if CAMERA_CAPTURED not in fielddefs:
        types.update(get_types_from_msg(CAMERA_CAPTURED_MSG, CAMERA_CAPTURED))
    if types:
        store.register(types)  # type: ignore[attr-defined]


@dataclass
class PhotoEvents:
    """Photos of one flight: ``stamp (P,)`` s, ``position (P, 3)`` map frame, ``yaw (P,)`` rad
    ENU, ``pitch (P,)`` deg; ``source`` says where they came from; ``skipped`` counts events
    that could not be used (failed capture, no orientation, no pose at the stamp)."""

    stamp: NDArray[np.float64]
    position: NDArray[np.float64]
    yaw: NDArray[np.float64]
    pitch: NDArray[np.float64]
    source: str
    skipped: int = 0

    def __len__(self) -> int:
        return int(len(self.stamp))


def forward_angles(q_xyzw: NDArray[np.float64]) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """ENU yaw (rad) and pitch (deg) of the x axis of rotations ``q (N, 4)`` x, y, z, w."""
    q = np.asarray(q_xyzw, dtype=np.float64).reshape(-1, 4)
    x, y, z, w = q.T
    fx = 1 - 2 * (y * y + z * z)
    fy = 2 * (x * y + w * z)
    fz = 2 * (x * z - w * y)
    return np.arctan2(fy, fx), np.degrees(np.arcsin(np.clip(fz, -1.0, 1.0)))


def _topics(src: object, types: Sequence[str]) -> list[str]:
    return sorted(
        t.name
        for t in src.topics.values()  # type: ignore[attr-defined]
        if t.msgtype in types and t.count > 0
    )


def _choose(src: object, topic: str | None) -> tuple[str | None, str | None]:
    """(camera-event topic, image topic): ``topic`` by its type, else the only one of each."""
    cams, imgs = _topics(src, (CAMERA_CAPTURED,)), _topics(src, IMAGE_TYPES)
    if topic is not None:
        info = src.topics.get(topic)  # type: ignore[attr-defined]
        if info is not None and info.msgtype == CAMERA_CAPTURED:
            return topic, None
        if info is not None and info.msgtype in IMAGE_TYPES:
            return None, topic
        raise UsageError(
            f"--photo-topic {topic!r} is not a {CAMERA_CAPTURED} or image topic of the log "
            f"(such topics: {', '.join(cams + imgs) or 'none'})"
        )
    for found in (cams, imgs):
        if len(found) > 1:
            raise UsageError(
                "the log has several photo topics; choose one with "
                + " or ".join(f"--photo-topic {t}" for t in found)
            )
    return (cams[0] if cams else None), (imgs[0] if imgs else None)


def _ensure_decodable(src: object) -> None:
    backend = src.backend  # type: ignore[attr-defined]
    for store in getattr(backend, "fallbacks", []):
        register_photo_types(store)
    cache = getattr(backend, "_stores", None)
    if isinstance(cache, dict):
        cache.pop(CAMERA_CAPTURED, None)
        cache.pop(GEOPOINT, None)


class _Poses:
    """Body poses of a log at given times, shifted into the map frame."""

    def __init__(self, src: object, pose_topic: str | None, shift: NDArray[np.float64]) -> None:
        self.poses = src._load_poses(pose_topic)  # type: ignore[attr-defined]
        self.src = src
        self.shift = shift

    def at(self, t: NDArray[np.float64]) -> tuple[NDArray[np.bool_], NDArray[np.float64]]:
        """(ok (K,), T_map_body (K, 4, 4)) at times ``t (K,)``."""
        t = np.asarray(t, dtype=np.float64).reshape(-1)
        if self.poses.track is not None:
            ok, T = self.poses.track.at_many(t, self.src.tol)  # type: ignore[attr-defined]
        else:
            frame = self.src._cloud_frame(None)  # type: ignore[attr-defined]
            tf = self.poses.tf
            ok, T = tf.to_ancestor_many(tf.moving_frame(frame), tf.root(frame), t)
        T = T.copy()
        T[:, :3, 3] += self.shift
        return ok, T

    def path(self, step_s: float = 0.1) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """Stamps ``(K,)`` and map-frame positions ``(K, 3)`` every ``step_s`` over the poses."""
        if self.poses.track is not None:
            lo, hi = self.poses.track.start, self.poses.track.end
        else:
            frame = self.src._cloud_frame(None)  # type: ignore[attr-defined]
            tf = self.poses.tf
            cov = tf.coverage(tf.moving_frame(frame), tf.root(frame)) or (0.0, 0.0)
            lo, hi = cov
        t = np.arange(lo, hi + 1e-9, step_s)
        ok, T = self.at(t)
        return t[ok], T[ok, :3, 3]


def _from_camera_topic(src: object, topic: str, poses: _Poses, geo: GeoHome | None) -> PhotoEvents:
    from gatsbi_cli.logs.messages import msg_time

    _ensure_decodable(src)
    stamps, lla, quat = [], [], []
    skipped = 0
    for _t, log_ns, msg in src.backend.messages([topic]):  # type: ignore[attr-defined]
        q = msg.orientation
        qv = [float(q.x), float(q.y), float(q.z), float(q.w)]
        if int(msg.capture_result) == 0 or not np.isfinite(qv).all() or np.dot(qv, qv) < 1e-6:
            skipped += 1
            continue
        stamp, _ = msg_time(msg.header, log_ns)
        stamps.append(stamp)
        g = msg.geo
        lla.append([float(g.latitude), float(g.longitude), float(g.altitude)])
        quat.append(np.asarray(qv) / math.sqrt(float(np.dot(qv, qv))))
    t = np.asarray(stamps, dtype=np.float64)
    if geo is not None and len(t):
        pos = geo.geodetic_to_map(np.asarray(lla))
    else:  # no geo-reference: the camera sits where the body is at the stamp
        ok, T = poses.at(t)
        skipped += int((~ok).sum())
        t, pos = t[ok], T[ok, :3, 3]
        quat = [q for q, k in zip(quat, ok, strict=True) if k]
    yaw, pitch = forward_angles(np.asarray(quat).reshape(-1, 4))
    return PhotoEvents(t, pos.reshape(-1, 3), yaw, pitch, f"camera topic {topic}", skipped)


@dataclass
class _MissionPhotos:
    position: NDArray[np.float64]
    yaw: NDArray[np.float64]
    pitch: NDArray[np.float64]
    accept: NDArray[np.float64]


def _mission_photos(path: str | os.PathLike[str], geo: GeoHome) -> _MissionPhotos:
    from gatsbi_cli.mission.reader import mission_points, points_to_map, read_mission

    mf = read_mission(path)
    pts = mission_points(mf)
    ph = [p for p in pts if p.kind == "photo"]
    if not ph:
        raise UsageError(f"--flown-mission {str(path)!r} has no photo point")
    bad = [p.item_index + 1 for p in ph if p.yaw_enu is None or p.pitch_deg is None]
    if bad:
        raise UsageError(
            f"--flown-mission {str(path)!r} item {bad[0]}: a photo point without a heading or a "
            "gimbal pitch"
        )
    acc = [max(MIN_ACCEPT_M, float(np.nan_to_num(mf.items[p.item_index].params[1]))) for p in ph]
    return _MissionPhotos(
        points_to_map(ph, geo),
        np.array([p.yaw_enu for p in ph], dtype=np.float64),
        np.array([p.pitch_deg for p in ph], dtype=np.float64),
        np.asarray(acc, dtype=np.float64),
    )


def _from_image_topic(topic: str, src: object, poses: _Poses, mp: _MissionPhotos) -> PhotoEvents:
    from scipy.spatial import cKDTree

    from gatsbi_cli.logs.messages import msg_time

    t = np.asarray(
        [
            msg_time(msg.header, log_ns)[0]
            for _t, log_ns, msg in src.backend.messages([topic])  # type: ignore[attr-defined]
        ],
        dtype=np.float64,
    )
    ok, T = poses.at(t)
    t, T = t[ok], T[ok]
    pos = T[:, :3, 3]
    yaw, _ = forward_angles(_quat_of(T[:, :3, :3]))
    _, near = cKDTree(mp.position).query(pos) if len(pos) else (None, np.zeros(0, np.int64))
    pitch = mp.pitch[np.asarray(near, dtype=np.int64)]
    return PhotoEvents(t, pos, yaw, pitch, f"image stamps of {topic}", int((~ok).sum()))


def _quat_of(R: NDArray[np.float64]) -> NDArray[np.float64]:
    from scipy.spatial.transform import Rotation

    if len(R) == 0:
        return np.zeros((0, 4))
    return np.asarray(Rotation.from_matrix(R).as_quat(), dtype=np.float64)


def _from_flown_mission(poses: _Poses, mp: _MissionPhotos, name: str) -> PhotoEvents:
    from scipy.spatial import cKDTree

    t, p = poses.path(0.05)
    if len(p) == 0:
        raise LogError("the log's poses cover no time; no photo point can be matched")
    d, i = cKDTree(p).query(mp.position)
    hit = np.asarray(d) <= mp.accept
    return PhotoEvents(
        np.asarray(t)[np.asarray(i)[hit]],
        mp.position[hit],
        mp.yaw[hit],
        mp.pitch[hit],
        f"photo points of {name} passed within their acceptance radius",
        int((~hit).sum()),
    )


def read_photos(
    log: str | os.PathLike[str],
    geo: GeoHome | None,
    pose_topic: str | None = None,
    photo_topic: str | None = None,
    flown_mission: str | os.PathLike[str] | None = None,
    shift: Sequence[float] = (0.0, 0.0, 0.0),
) -> PhotoEvents:
    """The photos of ``log`` (see the module docstring), positions in the map frame of ``geo``
    (the site map's geo-reference; ``None``: the log's own frame plus ``shift``)."""
    from gatsbi_cli.logs import open_log

    dp = np.asarray(shift, dtype=np.float64).reshape(3)
    with open_log(log) as src:
        poses = _Poses(src, pose_topic, dp)
        cam, img = _choose(src, photo_topic)
        if cam is not None:
            return _from_camera_topic(src, cam, poses, geo)
        if flown_mission is None:
            raise UsageError(
                f"log {str(log)!r} has no {CAMERA_CAPTURED} topic; "
                + (
                    f"the image stamps of {img} need --flown-mission MISSION.plan for the gimbal pitch"
                    if img
                    else "give --flown-mission MISSION.plan (the mission this flight flew)"
                )
            )
        if geo is None:
            raise UsageError(
                "--flown-mission needs a geo-referenced map (NavSatFix in the logs, or --home) to "
                "place the mission's photo points"
            )
        mp = _mission_photos(flown_mission, geo)
        if img is not None:
            return _from_image_topic(img, src, poses, mp)
        return _from_flown_mission(poses, mp, os.path.basename(str(flown_mission)))


__all__ = [
    "CAMERA_CAPTURED",
    "CAMERA_CAPTURED_MSG",
    "PhotoEvents",
    "forward_angles",
    "read_photos",
    "register_photo_types",
]

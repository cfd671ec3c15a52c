"""``LogSource``: topics, topic choice, poses, scans in the map frame, geo-reference.

Stamp rules: a message's time is its header stamp, or its log (record) time when the header
stamp is zero. Clouds and poses are matched on that time. Scans whose stamp lies outside the
pose coverage by more than ``tol`` (0.1 s) are skipped and counted, never extrapolated.

Pose source: a PoseStamped / PoseWithCovarianceStamped / Odometry topic (map frame = its header
frame) or TF (``pose_topic='/tf'``, or automatically when the log has no pose topic; map frame
= the TF root of the cloud frame). The LiDAR extrinsic body -> cloud frame comes from TF or the
``extrinsic`` argument.
"""

from __future__ import annotations

import math
import os
from collections.abc import Iterator, Sequence
from dataclasses import dataclass, field
from itertools import compress
from typing import TYPE_CHECKING, cast

import numpy as np
from numpy.typing import NDArray

from gatsbi_cli.errors import LogError
from gatsbi_cli.geo import GeoHome
from gatsbi_cli.logs import cdr_fast
from gatsbi_cli.logs.formats import Backend, TopicInfo, open_backend
from gatsbi_cli.logs.mcap_chunks import McapCdrBackend
from gatsbi_cli.logs.messages import (
    NAVSATFIX,
    POINTCLOUD2,
    POSE_TYPES,
    STAMP_DISAGREE_S,
    TFMESSAGE,
    Fix,
    NavSatFixMsg,
    PointCloud2Msg,
    PoseSample,
    StampedMsg,
    TFMessageMsg,
    cloud_from_msg,
    fix_from_msg,
    iso,
    msg_time,
    norm_frame,
    transforms_from_tf,
)
from gatsbi_cli.logs.placement import (
    TF,
    Placer,
    PoseSource,
    PoseTopic,
    ScanStats,
    make_placer,
    place_cloud,
)
from gatsbi_cli.logs.pointcloud import Cloud, Column
from gatsbi_cli.logs.poses import (
    DEFAULT_TOL,
    GAP_FACTOR,
    MIN_GAP_S,
    TfBuffer,
)

if TYPE_CHECKING:
    from gatsbi_cli.logs.describe import DescriptionJson


@dataclass
class Scan:
    """One LiDAR scan placed in the map frame.

    ``points``: (N, 3) float64 map frame; ``origin``: (3,) float64 sensor position, map frame;
    ``fields``: name -> (N,) (or (N, count)) array, same order as ``points``.
    """

    stamp: float
    points: NDArray[np.float64]
    origin: NDArray[np.float64]
    fields: dict[str, Column] = field(default_factory=dict)
    frame_id: str = ""


def _fmt_topics(topics: Sequence[TopicInfo], option: str) -> str:
    return "; ".join(f"{option} {t.name} ({t.msgtype}, {t.count} msgs)" for t in topics)


class LogSource:
    """An opened log. Use :func:`open_log`; a context manager (``close()`` releases files)."""

    def __init__(self, backend: Backend, tol: float = DEFAULT_TOL) -> None:
        self.backend = backend
        self.tol = tol
        self.last_stats: ScanStats | None = None
        self._poses: dict[str, PoseSource] = {}
        self._tf: TfBuffer | None = None
        self._last: tuple[str | None, str | None] = (None, None)
        self.geo_reason = ""
        self._frames: dict[str, str] = {}

    # -- plumbing -------------------------------------------------------------------------
    def __enter__(self) -> LogSource:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def close(self) -> None:
        """Release the log's files."""
        self.backend.close()

    @property
    def format(self) -> str:
        """The log format, e.g. ``mcap (ros2 profile)``."""
        return self.backend.format

    @property
    def topics(self) -> dict[str, TopicInfo]:
        """Topic name -> :class:`TopicInfo` (type, count)."""
        return self.backend.topics

    def _of_type(self, *types: str) -> list[TopicInfo]:
        found = [t for t in self.topics.values() if t.msgtype in types and t.count > 0]
        return sorted(found, key=lambda t: t.name)

    def _first(self, topic: str) -> tuple[int, object] | None:
        for _t, log_ns, msg in self.backend.messages([topic]):
            return log_ns, msg
        return None

    # -- topic choice ---------------------------------------------------------------------
    def choose_cloud_topic(self, cloud_topic: str | None = None) -> str:
        """The PointCloud2 topic to read: ``cloud_topic`` checked, else the only candidate (LogError lists the candidates)."""
        cands = self._of_type(POINTCLOUD2)
        if cloud_topic is not None:
            info = self.topics.get(cloud_topic)
            if info is None or info.msgtype != POINTCLOUD2:
                what = "not found" if info is None else f"is {info.msgtype}, not PointCloud2"
                have = _fmt_topics(cands, "--cloud-topic") or "none"
                raise LogError(
                    f"cloud topic {cloud_topic!r} {what}; PointCloud2 topics in this log: {have}"
                )
            return cloud_topic
        if not cands:
            others = (
                ", ".join(
                    f"{t.name} ({t.msgtype}{'' if t.known else ', no message definition'})"
                    for t in self.topics.values()
                )
                or "none"
            )
            raise LogError(
                f"no sensor_msgs/PointCloud2 topic in {self._label()!r}; gatsbi needs LiDAR point "
                f"clouds (topics: {others})"
            )
        if len(cands) > 1:
            raise LogError(
                f"several PointCloud2 topics; choose one: {_fmt_topics(cands, '--cloud-topic')}"
            )
        return cands[0].name

    def choose_pose_topic(self, pose_topic: str | None = None) -> str:
        """A pose topic, or ``'/tf'`` for TF: ``pose_topic`` checked, else the only pose topic, else TF."""
        cands = self._of_type(*POSE_TYPES)
        tf_topics = self._tf_topics()
        if pose_topic is not None:
            if pose_topic == TF:
                if not tf_topics:
                    raise LogError(f"--pose-topic /tf given but {self._label()!r} has no TF topic")
                return TF
            info = self.topics.get(pose_topic)
            if info is None or info.msgtype not in POSE_TYPES:
                what = "not found" if info is None else f"is {info.msgtype}, not a pose type"
                have = _fmt_topics(cands, "--pose-topic")
                if tf_topics:
                    have = (have + "; " if have else "") + "--pose-topic /tf (TF tree)"
                raise LogError(
                    f"pose topic {pose_topic!r} {what}; pose sources in this log: {have or 'none'}"
                )
            return pose_topic
        if len(cands) == 1:
            return cands[0].name
        if len(cands) > 1:
            extra = "; --pose-topic /tf (TF tree)" if tf_topics else ""
            raise LogError(
                f"several pose topics; choose one: {_fmt_topics(cands, '--pose-topic')}{extra}"
            )
        if tf_topics:
            return TF
        raise LogError(
            f"no poses in {self._label()!r}: no PoseStamped, PoseWithCovarianceStamped, Odometry or "
            "TF topic, so scans cannot be placed in a map frame"
        )

    def choose_geo_topic(self, geo_topic: str | None = None) -> str | None:
        """The NavSatFix topic: ``geo_topic`` checked, else the only one (None when the log has none)."""
        cands = self._of_type(NAVSATFIX)
        if geo_topic is not None:
            if geo_topic not in {t.name for t in cands}:
                raise LogError(
                    f"geo topic {geo_topic!r} is not a NavSatFix topic of this log; candidates: "
                    f"{_fmt_topics(cands, '--geo-topic') or 'none'}"
                )
            return geo_topic
        if len(cands) > 1:
            raise LogError(
                f"several NavSatFix topics; choose one: {_fmt_topics(cands, '--geo-topic')}"
            )
        return cands[0].name if cands else None

    def _tf_topics(self) -> list[TopicInfo]:
        return self._of_type(TFMESSAGE)

    def _label(self) -> str:
        p = self.backend.paths
        return str(p[0]) if len(p) == 1 else f"{p[0]} (+{len(p) - 1} more)"

    # -- poses ----------------------------------------------------------------------------
    def _tf_buffer(self, also: PoseTopic | None = None) -> TfBuffer:
        """The TF tree of the log, read once; ``also`` (a pose topic) is read in the same pass
        (one decompression of the log, not two)."""
        if self._tf is None:
            tf = TfBuffer(self.tol)
            topics = [t.name for t in self._tf_topics()]
            static = {t for t in topics if t.endswith("tf_static")}
            wanted = [*topics, *([also.topic] if also else [])]
            self._read_pass(wanted, static, tf, also)
            tf.finalize()
            self._tf = tf
        elif also is not None:
            self._read_pass([also.topic], set(), None, also)
        return self._tf

    def _read_pass(
        self, topics: list[str], static: set[str], tf: TfBuffer | None, also: PoseTopic | None
    ) -> None:
        """One pass over ``topics``: TF messages into ``tf`` (``static`` the latched topics),
        the pose topic ``also`` into it; batched where the backend reads MCAP chunks itself."""
        if isinstance(self.backend, McapCdrBackend):
            _read_batched(self.backend, topics, static, tf, also)
            return
        for topic, log_ns, msg in self.backend.messages(topics):
            if also is not None and topic == also.topic:
                also.take(log_ns, msg)
            elif tf is not None:
                for s, _ in transforms_from_tf(cast(TFMessageMsg, msg), log_ns):
                    tf.add(s, topic in static)

    def _load_poses(self, pose_topic: str | None) -> PoseSource:
        topic = self.choose_pose_topic(pose_topic)
        if topic in self._poses:
            return self._poses[topic]
        if topic == TF:
            tf = self._tf_buffer()
            if not tf.parent:
                raise LogError(f"the TF topics of {self._label()!r} hold no usable transform")
            res = PoseSource(TF, "", "", None, tf, True, [])
        else:
            got = PoseTopic(topic, self.topics[topic].msgtype)
            tf = self._tf_buffer(got)
            res = got.source(tf)
        self._poses[topic] = res
        return res

    def _placer(
        self, poses: PoseSource, cloud_frame: str, extrinsic: Sequence[float] | None
    ) -> tuple[str, Placer, str, bool]:
        return make_placer(poses, cloud_frame, extrinsic, self.tol)

    # -- public API -----------------------------------------------------------------------
    def iter_clouds(
        self, cloud_topic: str | None = None, start: float | None = None, end: float | None = None
    ) -> Iterator[Cloud]:
        """Decoded clouds in their sensor frame (no poses needed), invalid returns removed.

        Parameters
        ----------
        cloud_topic : str, optional
            See :meth:`choose_cloud_topic`.
        start, end : float, optional
            Seconds from the first message of the log (log time).

        Yields
        ------
        Cloud

        Raises
        ------
        LogError
            No such topic, an empty window, or a message that cannot be decoded.
        """
        topic = self.choose_cloud_topic(cloud_topic)
        lo, hi = self._window(start, end)
        for _t, log_ns, raw in self.backend.messages([topic], lo, hi):
            msg = cast(PointCloud2Msg, raw)
            stamp, _ = msg_time(msg.header, log_ns)
            yield cloud_from_msg(msg, stamp)

    def _window(self, start: float | None, end: float | None) -> tuple[int | None, int | None]:
        """start/end (seconds from the log's first message, log time) -> reader bounds in ns."""
        if start is not None and end is not None and end <= start:
            raise LogError(f"time window start {start!r} s .. end {end!r} s is empty")
        t0 = self.backend.start_ns
        lo = None if start is None else t0 + int(round(start * 1e9))
        hi = None if end is None else t0 + int(round(end * 1e9))
        return lo, hi

    def iter_scans(
        self,
        cloud_topic: str | None = None,
        pose_topic: str | None = None,
        extrinsic: Sequence[float] | None = None,
        start: float | None = None,
        end: float | None = None,
        *,
        per_point_time: bool = True,
    ) -> Iterator[Scan]:
        """Scans in the map frame, streamed one message at a time.

        Poses and TF are read first (one pass over those topics only). With ``per_point_time`` and
        a per-point time field (see :func:`point_times`) each point is placed with the pose at its
        own time (1 ms bins); ``origin`` is the sensor at the scan stamp. After the loop
        :attr:`last_stats` holds ``scans, placed, skipped_no_pose, points, ...``.

        Parameters
        ----------
        cloud_topic, pose_topic : str, optional
            See :meth:`choose_cloud_topic` and :meth:`choose_pose_topic`.
        extrinsic : sequence of float, optional
            Body -> sensor ``x, y, z, roll, pitch, yaw`` (metres, radians) when TF lacks it.
        start, end : float, optional
            Seconds from the first message of the log (log time).
        per_point_time : bool
            Place each point with the pose at its own time when the cloud has a time field.

        Yields
        ------
        Scan

        Raises
        ------
        LogError
            A topic cannot be chosen, the poses are unusable, or no scan can be placed.
        """
        topic = self.choose_cloud_topic(cloud_topic)
        poses = self._load_poses(pose_topic)
        self._last = (topic, poses.topic)
        lo, hi = self._window(start, end)
        placers: dict[str, tuple[str, Placer, str, bool]] = {}
        stats = ScanStats(topic, poses.topic, warnings=list(self.backend.warnings))
        self.last_stats = stats
        stamps: list[float] = []
        offsets: list[float] = []
        header_count = 0
        for _t, log_ns, raw in self.backend.messages([topic], lo, hi):
            msg = cast(PointCloud2Msg, raw)
            stamp, from_header = msg_time(msg.header, log_ns)
            if from_header:
                header_count += 1
                offsets.append(stamp - log_ns * 1e-9)
            stats.scans += 1
            stamps.append(stamp)
            cloud = cloud_from_msg(msg, stamp)
            stats.raw_points += cloud.raw_points
            stats.invalid_points += cloud.raw_points - cloud.xyz.shape[0]
            if cloud.frame_id not in placers:
                placers[cloud.frame_id] = self._placer(poses, cloud.frame_id, extrinsic)
                if "not in TF" in placers[cloud.frame_id][2]:
                    stats.warnings.append(
                        f"cloud frame {cloud.frame_id!r} is not in the TF tree "
                        f"({', '.join(poses.tf.frames)}): scans placed with an identity extrinsic; "
                        "give an extrinsic if the LiDAR is offset from the body"
                    )
            map_frame, place, how, registered = placers[cloud.frame_id]
            if stats.map_frame is None:
                stats.map_frame, stats.placement = map_frame, how
            elif map_frame != stats.map_frame:
                raise LogError(
                    f"clouds of {topic!r} resolve to two map frames {stats['map_frame']!r} and "
                    f"{map_frame!r}; give --pose-topic"
                )
            placed = place_cloud(cloud, stamp, place, registered, per_point_time, stats)
            if placed is None:
                stats.skipped_no_pose += 1
                continue
            pts, origin = placed
            stats.placed += 1
            stats.points += int(pts.shape[0])
            yield Scan(stamp, pts, origin, cloud.fields, cloud.frame_id)
        stats.stamp_source = (
            "header"
            if header_count == stats.scans
            else "log time"
            if header_count == 0
            else "mixed"
        )
        all_offsets = offsets + poses.offsets
        if all_offsets:
            worst = max(all_offsets, key=abs)
            stats.stamp_offset_s = worst
            if abs(worst) > STAMP_DISAGREE_S:
                stats.warnings.append(_disagree(worst))
        if stats.placed == 0:
            raise LogError(self._why_none(topic, poses, stamps, placers, stats))

    def _why_none(
        self,
        topic: str,
        poses: PoseSource,
        stamps: list[float],
        placers: dict[str, tuple[str, Placer, str, bool]],
        stats: ScanStats,
    ) -> str:
        if not stamps:
            return f"no message on {topic!r} in the requested time window"
        lo, hi = min(stamps), max(stamps)
        if poses.track is not None:
            cov = f"poses of {poses.topic!r} cover {_span(poses.track.start, poses.track.end)}"
        else:
            frame = next(iter(placers))
            root = poses.tf.root(frame)
            c = poses.tf.coverage(frame, root)
            cov = "TF covers " + (_span(*c) if c else "nothing") + f" for {frame!r} -> {root!r}"
        msg = (
            f"no scan of {topic!r} could be placed: {stats['scans']} scans at {_span(lo, hi)} but "
            f"{cov} (tolerance {self.tol} s; gaps between poses longer than "
            f"max({MIN_GAP_S} s, {GAP_FACTOR:g} x the median step) are not bridged)"
        )
        if stats.stamp_offset_s is not None and abs(stats.stamp_offset_s) > STAMP_DISAGREE_S:
            msg += f"; {_disagree(stats.stamp_offset_s)}"
        return msg

    @property
    def map_frame(self) -> str:
        """The frame scans are placed in (from the last :meth:`iter_scans`, else the default choice)."""
        if self.last_stats is not None and self.last_stats.map_frame:
            return self.last_stats.map_frame
        cloud_topic, pose_topic = self._last
        poses = self._load_poses(pose_topic)
        if poses.topic != TF:
            return poses.frame
        frame = self._cloud_frame(cloud_topic)
        return poses.tf.root(frame)

    def _cloud_frame(self, cloud_topic: str | None) -> str:
        """Frame id of the first message of the (chosen) cloud topic, cached."""
        topic = self.choose_cloud_topic(cloud_topic)
        if topic not in self._frames:
            first = self._first(topic)
            if first is None:
                raise LogError(f"cloud topic {topic!r} has no message")
            self._frames[topic] = norm_frame(cast(StampedMsg, first[1]).header.frame_id)
        return self._frames[topic]

    def _body_position(
        self, poses: PoseSource, t: float, cloud_topic: str | None
    ) -> NDArray[np.float64] | None:
        if poses.track is not None:
            T = poses.track.at(t, self.tol)
        else:
            frame = self._cloud_frame(cloud_topic)
            body = poses.tf.moving_frame(frame)
            T = poses.tf.to_ancestor(body, poses.tf.root(frame), t)
        return None if T is None else T[:3, 3].copy()

    def first_position(
        self, pose_topic: str | None = None, cloud_topic: str | None = None
    ) -> NDArray[np.float64]:
        """(3,) float64 map-frame position of the first pose (the take-off point).

        With TF poses it is the moving body frame above the cloud frame at the start of TF coverage.
        """
        poses = self._load_poses(pose_topic if pose_topic is not None else self._last[1])
        if poses.track is not None:
            return poses.track.p[0].copy()
        cloud_topic = cloud_topic if cloud_topic is not None else self._last[0]
        frame = self._cloud_frame(cloud_topic)
        body = poses.tf.moving_frame(frame)
        root = poses.tf.root(frame)
        cov = poses.tf.coverage(body, root)
        T = poses.tf.to_ancestor(body, root, cov[0] if cov else 0.0)
        if T is None:  # pragma: no cover - coverage start is always covered
            raise LogError(f"TF does not place {body!r} in {root!r}")
        return T[:3, 3].copy()

    def fixes(self, geo_topic: str | None = None) -> Iterator[Fix]:
        """Every message of the NavSatFix topic (``geo_topic`` or the automatic choice) as a :class:`Fix`, valid or not, in log order."""
        topic = self.choose_geo_topic(geo_topic)
        if topic is None:
            return
        for _t, log_ns, msg in self.backend.messages([topic]):
            yield fix_from_msg(cast(NavSatFixMsg, msg), log_ns)

    def geo_home(
        self,
        pose_topic: str | None = None,
        geo_topic: str | None = None,
        cloud_topic: str | None = None,
    ) -> GeoHome | None:
        """The first valid NavSatFix (status >= 0, finite) paired with the local pose at its stamp.

        None when the log has no NavSatFix topic or no valid fix inside the pose coverage
        (the reason is kept in :attr:`geo_reason`).
        """
        topic = self.choose_geo_topic(geo_topic)
        if topic is None:
            self.geo_reason = "no sensor_msgs/NavSatFix topic"
            return None
        poses = self._load_poses(pose_topic if pose_topic is not None else self._last[1])
        cloud_topic = cloud_topic if cloud_topic is not None else self._last[0]
        n = valid = 0
        for fix in self.fixes(topic):
            n += 1
            if not fix.valid:
                continue
            valid += 1
            p = self._body_position(poses, fix.stamp, cloud_topic)
            if p is None:
                continue
            return GeoHome(
                fix.lat,
                fix.lon,
                fix.alt,
                p_map=(float(p[0]), float(p[1]), float(p[2])),
                source=f"{topic} at {fix.stamp:.3f} s, pose {poses.topic}",
            )
        self.geo_reason = (
            f"{topic}: {n} fixes, {valid} valid, none inside the pose coverage of {poses.topic!r}"
            if valid
            else f"{topic}: {n} fixes, none valid (status < 0 or not finite)"
        )
        return None

    # -- description ----------------------------------------------------------------------
    def describe(self) -> DescriptionJson:
        """Everything ``gatsbi info`` shows, as its JSON document (see :mod:`.describe`)."""
        from gatsbi_cli.logs.describe import describe_log

        choosers = {
            "cloud": self.choose_cloud_topic,
            "pose": self.choose_pose_topic,
            "geo": self.choose_geo_topic,
        }
        return describe_log(self.backend, self.tol, self._tf, choosers).to_json()


def _stamps(
    sec: NDArray[np.int64], nanosec: NDArray[np.int64], log_ns: NDArray[np.int64]
) -> tuple[NDArray[np.float64], NDArray[np.bool_]]:
    """:func:`msg_time` of many headers: (seconds, from the header) per message."""
    ns = sec * 1_000_000_000 + nanosec
    fh = ns != 0
    return np.where(fh, ns, log_ns).astype(np.float64) * 1e-9, fh


def _read_batched(
    backend: McapCdrBackend,
    topics: list[str],
    static: set[str],
    tf: TfBuffer | None,
    also: PoseTopic | None,
) -> None:
    """The TF topics into ``tf`` and the pose topic ``also`` into it, as the message by message
    loop of :meth:`LogSource._tf_buffer` does, with the TFMessages (one transform each) and
    PoseStamped of the standard layouts decoded together (:func:`cdr_fast.decode_rows`); any
    other message is decoded on its own, in log order (the first that fails raises, as it
    would have, before a read error further on)."""
    pose_topic = also.topic if also is not None else None
    # payloads are copied out of their chunks (a TF or pose message is ~100 B): a view would
    # keep its whole decompressed chunk alive until the log is read
    tf_raw: list[bytes] = []
    tf_log: list[int] = []
    tf_topic: list[str] = []
    tf_order: list[int] = []
    pose_raw: list[bytes] = []
    pose_log: list[int] = []
    pose_order: list[int] = []
    types: list[str] = []  # per message, in log order
    failed: LogError | None = None
    try:
        for names, times, payloads, mts in backend.messages(topics, raw=True):
            n = len(types)
            types.extend(mts)
            payloads = [bytes(p) for p in payloads]
            if pose_topic not in names:  # TF only
                tf_raw.extend(payloads)
                tf_log.extend(times)
                tf_topic.extend(names)
                tf_order.extend(range(n, n + len(names)))
                continue
            is_pose = [topic == pose_topic for topic in names]
            is_tf = [not x for x in is_pose]
            order = range(n, n + len(names))
            pose_raw.extend(compress(payloads, is_pose))
            pose_log.extend(compress(times, is_pose))
            pose_order.extend(compress(order, is_pose))
            tf_raw.extend(compress(payloads, is_tf))
            tf_log.extend(compress(times, is_tf))
            tf_topic.extend(compress(names, is_tf))
            tf_order.extend(compress(order, is_tf))
    except LogError as exc:
        failed = exc
    tf_rows = cdr_fast.decode_rows(TFMESSAGE, tf_raw)
    if also is not None and also.msgtype == cdr_fast.POSE_STAMPED:
        pose_rows = cdr_fast.decode_rows(cdr_fast.POSE_STAMPED, pose_raw)
    else:  # other pose types: each on its own
        pose_rows = cdr_fast.Rows(len(pose_raw))
    # the messages decoded one by one, in log order
    # (a message's place in the log is its key: TF and pose messages share one numbering)
    alone: list[tuple[int, str, int, bytes]] = [
        (tf_order[i], tf_topic[i], tf_log[i], tf_raw[i])
        for i in np.flatnonzero(tf_rows.layout < 0).tolist()
    ] + [
        (pose_order[i], str(pose_topic), pose_log[i], pose_raw[i])
        for i in np.flatnonzero(pose_rows.layout < 0).tolist()
    ]
    alone.sort(key=lambda r: r[0])
    decoded = {
        order: backend.decode(types[order], topic, log_ns, raw)
        for order, topic, log_ns, raw in alone
    }
    if failed is not None:
        raise failed
    if tf is not None:
        _tf_rows(tf, tf_rows, tf_log, tf_topic, tf_order, static, decoded)
    if also is not None:
        log = np.array(pose_log, dtype=np.int64)
        t, fh = _stamps(pose_rows.sec, pose_rows.nanosec, log)
        i = 0
        m = len(pose_raw)
        while i < m:  # runs of one layout, and the messages decoded on their own
            lay = int(pose_rows.layout[i])
            if lay < 0:
                also.take(pose_log[i], decoded[pose_order[i]])
                i += 1
                continue
            j = i + 1
            while j < m and pose_rows.layout[j] == lay:
                j += 1
            v = pose_rows.values[i:j]
            frame = norm_frame(pose_rows.names[lay][0])
            also.take_rows(log[i:j], t[i:j], fh[i:j], frame, "", v[:, :3], v[:, 3:])
            i = j


def _tf_rows(
    tf: TfBuffer,
    rows: cdr_fast.Rows,
    log_ns: list[int],
    topics: list[str],
    order: list[int],
    static: set[str],
    decoded: dict[int, object],
) -> None:
    """Every transform of the TF messages into ``tf``, in log order."""
    m = rows.layout.size
    if m == 0:
        return
    pairs = [(norm_frame(a), norm_frame(b)) for a, b in rows.names]
    t, _ = _stamps(rows.sec, rows.nanosec, np.array(log_ns, dtype=np.int64))
    if (rows.layout >= 0).all():
        st = np.array([tp in static for tp in topics], dtype=bool)
        v = rows.values
        tf.add_rows(pairs, rows.layout, t, v[:, :3], v[:, 3:], st)
        return
    for i in range(m):  # some decoded on their own: one by one, in order
        lay = int(rows.layout[i])
        if lay < 0:
            msg = cast(TFMessageMsg, decoded[order[i]])
            for s, _ in transforms_from_tf(msg, log_ns[i]):
                tf.add(s, topics[i] in static)
            continue
        v = rows.values[i]
        f, c = pairs[lay]
        tf.add(PoseSample(float(t[i]), f, c, v[:3].copy(), v[3:].copy()), topics[i] in static)


def _span(lo: float, hi: float) -> str:
    if not (math.isfinite(lo) and math.isfinite(hi)):
        return "nothing"
    return f"{lo:.3f} .. {hi:.3f} s ({iso(lo)} .. {iso(hi)})"


def _disagree(offset: float) -> str:
    return (
        f"header stamps and log times disagree by {offset:+.1f} s ({abs(offset) / 86400:.1f} days); "
        "clouds and poses are matched on header stamps"
    )


def open_log(path: str | os.PathLike[str] | Sequence[str | os.PathLike[str]]) -> LogSource:
    """Open a log; the reader is chosen by what the path is (see :mod:`gatsbi_cli.logs.formats`).

    Parameters
    ----------
    path : str, os.PathLike or sequence of them
        A ROS1 ``.bag`` (or a list / directory of split bags), a ROS2 bag directory, a ``.db3``,
        or an ``.mcap`` (ros1 or ros2 profile).

    Returns
    -------
    LogSource
        Use it as a context manager so its files are released.

    Raises
    ------
    LogError
        Missing, empty, unreadable or of no known format.
    """
    return LogSource(open_backend(path))

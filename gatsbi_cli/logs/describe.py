"""What ``gatsbi info`` shows about a log, as typed records.

:func:`describe_log` reads only indexes/summaries plus the first message of each topic and at
most :data:`TF_SAMPLE_INFO` messages of each ``/tf`` topic, so it answers fast on long logs.
:meth:`LogDescription.to_json` gives the ``gatsbi info --json`` document.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from typing import TypedDict, cast

from gatsbi_cli.errors import LogError
from gatsbi_cli.logs.formats import Backend, TopicInfo
from gatsbi_cli.logs.messages import (
    POINTCLOUD2,
    STAMP_DISAGREE_S,
    TFMESSAGE,
    OdometryMsg,
    PointCloud2Msg,
    TFMessageMsg,
    cloud_from_msg,
    iso,
    msg_time,
    norm_frame,
    stamp_ns,
    transforms_from_tf,
)
from gatsbi_cli.logs.pointcloud import describe_fields, point_times
from gatsbi_cli.logs.poses import TfBuffer, TfEdge

TF_SAMPLE_INFO = 300  # `gatsbi info` reads at most this many /tf messages for the tree


class CloudJson(TypedDict, total=False):
    """``topics[].cloud`` of ``gatsbi info --json``."""

    height: int
    width: int
    point_step: int
    row_step: int
    is_bigendian: bool
    is_dense: bool
    fields: list[dict[str, str | int]]
    valid_points_first: int | None
    point_time: str | None
    error: str


class TopicJson(TypedDict, total=False):
    """``topics[]`` of ``gatsbi info --json``."""

    name: str
    type: str
    count: int
    rate_hz: float | None
    frame_ids: list[str]
    decodable: bool
    note: str
    error: str
    header_minus_log_s: float
    child_frame_id: str
    cloud: CloudJson


class ChoiceJson(TypedDict, total=False):
    """``choice.{cloud,pose,geo}`` of ``gatsbi info --json``."""

    topic: str | None
    error: str


class TfJson(TypedDict):
    """``tf`` of ``gatsbi info --json``."""

    frames: list[str]
    edges: list[TfEdge]
    roots: list[str]
    complete: bool
    note: str | None


class DescriptionJson(TypedDict):
    """The ``gatsbi info --json`` document."""

    path: str | list[str]
    format: str
    start: str | None
    end: str | None
    start_s: float
    end_s: float
    duration_s: float
    messages: int
    topics: list[TopicJson]
    choice: dict[str, ChoiceJson]
    tf: TfJson
    warnings: list[str]


@dataclass
class CloudLayout:
    """Layout of a topic's first PointCloud2 message.

    ``fields``: one ``{name, offset, datatype, count}`` per point field; ``valid_points_first``:
    finite points of that message; ``point_time``: the per-point time field used, if any;
    ``error``: why the message could not be decoded (then the two before are None).
    """

    height: int
    width: int
    point_step: int
    row_step: int
    is_bigendian: bool
    is_dense: bool
    fields: list[dict[str, str | int]]
    valid_points_first: int | None = None
    point_time: str | None = None
    error: str | None = None

    def to_json(self) -> CloudJson:
        """The ``topics[].cloud`` object of ``gatsbi info --json``."""
        out: CloudJson = {
            "height": self.height,
            "width": self.width,
            "point_step": self.point_step,
            "row_step": self.row_step,
            "is_bigendian": self.is_bigendian,
            "is_dense": self.is_dense,
            "fields": self.fields,
        }
        if self.error is not None:
            out["error"] = self.error
        else:
            out["valid_points_first"] = self.valid_points_first
            out["point_time"] = self.point_time
        return out


@dataclass
class TopicRow:
    """One topic: type, count, rate, frame ids, and what its first message shows."""

    name: str
    type: str
    count: int
    rate_hz: float | None
    frame_ids: list[str] = field(default_factory=list)
    decodable: bool = True
    note: str | None = None
    error: str | None = None
    header_minus_log_s: float | None = None
    child_frame_id: str | None = None
    cloud: CloudLayout | None = None

    def to_json(self) -> TopicJson:
        """The ``topics[]`` entry of ``gatsbi info --json`` (absent keys stay absent)."""
        out: TopicJson = {
            "name": self.name,
            "type": self.type,
            "count": self.count,
            "rate_hz": self.rate_hz,
            "frame_ids": self.frame_ids,
            "decodable": self.decodable,
        }
        if self.note is not None:
            out["note"] = self.note
        if self.error is not None:
            out["error"] = self.error
        if self.header_minus_log_s is not None:
            out["header_minus_log_s"] = self.header_minus_log_s
        if self.child_frame_id is not None:
            out["child_frame_id"] = self.child_frame_id
        if self.cloud is not None:
            out["cloud"] = self.cloud.to_json()
        return out


@dataclass
class TopicChoice:
    """The topic an automatic choice would take, or the error that says why it cannot."""

    topic: str | None
    error: str | None = None

    def to_json(self) -> ChoiceJson:
        """``{topic}`` or ``{topic: null, error}``."""
        if self.error is None:
            return {"topic": self.topic}
        return {"topic": None, "error": self.error}


@dataclass
class TfSummary:
    """The TF tree: frames, edges (parent, child, count, static), roots; ``complete`` is False
    when only a sample of ``/tf`` was read (``note`` says so)."""

    frames: list[str]
    edges: list[TfEdge]
    roots: list[str]
    complete: bool
    note: str | None

    def to_json(self) -> TfJson:
        """The ``tf`` object of ``gatsbi info --json``."""
        return {
            "frames": self.frames,
            "edges": self.edges,
            "roots": self.roots,
            "complete": self.complete,
            "note": self.note,
        }


@dataclass
class LogDescription:
    """Everything ``gatsbi info`` shows about a log (times in seconds since the epoch)."""

    path: str | list[str]
    format: str
    start: str | None
    end: str | None
    start_s: float
    end_s: float
    duration_s: float
    messages: int
    topics: list[TopicRow]
    choice: dict[str, TopicChoice]
    tf: TfSummary
    warnings: list[str]

    def to_json(self) -> DescriptionJson:
        """The ``gatsbi info --json`` document."""
        return {
            "path": self.path,
            "format": self.format,
            "start": self.start,
            "end": self.end,
            "start_s": self.start_s,
            "end_s": self.end_s,
            "duration_s": self.duration_s,
            "messages": self.messages,
            "topics": [t.to_json() for t in self.topics],
            "choice": {k: c.to_json() for k, c in self.choice.items()},
            "tf": self.tf.to_json(),
            "warnings": self.warnings,
        }


#: A topic choice of :class:`~gatsbi_cli.logs.source.LogSource` (``choose_cloud_topic`` ...):
#: the topic it would take, or None, or :class:`LogError` saying why it cannot choose.
Chooser = Callable[[], "str | None"]


def describe_log(
    b: Backend, tol: float, tf_full: TfBuffer | None, choosers: Mapping[str, Chooser]
) -> LogDescription:
    """Describe an opened log (see the module docstring for what is read).

    ``LogSource.describe()`` calls this with its own parts.

    Parameters
    ----------
    b : Backend
        The opened log.
    tol : float
        Pose tolerance of the TF buffer, seconds.
    tf_full : TfBuffer or None
        The TF tree if it has been read in full already, else None (a sample is read).
    choosers : mapping
        ``cloud``, ``pose``, ``geo`` -> the automatic topic choice.

    Returns
    -------
    LogDescription
        Format, span, topics, automatic topic choices, TF tree, warnings.
    """
    dur = (b.end_ns - b.start_ns) * 1e-9
    warnings: list[str] = []
    firsts: dict[str, tuple[float, float]] = {}  # topic -> (first header stamp, its log time)
    topics = [
        describe_topic(b, info, dur, firsts, warnings)
        for info in sorted(b.topics.values(), key=lambda t: t.name)
    ]
    bad = {k: h - t for k, (h, t) in firsts.items() if abs(h - t) > STAMP_DISAGREE_S}
    if bad:
        warnings.append(
            "header stamps and log times disagree: "
            + "; ".join(
                f"{k} header {iso(firsts[k][0])} vs log {iso(firsts[k][1])} ({v:+.1f} s)"
                for k, v in sorted(bad.items())
            )
            + "; clouds and poses are matched on header stamps"
        )
    tf = tf_full if tf_full is not None else tf_sample(b, tol)
    warnings += b.warnings + tf.warnings
    choice = topic_choices(choosers)
    ct, pt = choice["cloud"].topic, choice["pose"].topic
    if (
        ct in firsts
        and pt in firsts
        and ct is not None
        and pt is not None
        and abs(firsts[ct][0] - firsts[pt][0]) > STAMP_DISAGREE_S
    ):
        warnings.append(
            f"first header stamps of {ct} ({iso(firsts[ct][0])}) and {pt} "
            f"({iso(firsts[pt][0])}) are {firsts[ct][0] - firsts[pt][0]:+.1f} s apart: "
            "clouds and poses may not share a clock"
        )
    unknown = sorted({t.msgtype for t in b.topics.values() if not t.known})
    if unknown:
        warnings.append(f"message types without a definition (not decodable): {', '.join(unknown)}")
    return LogDescription(
        path=[str(p) for p in b.paths] if len(b.paths) > 1 else str(b.paths[0]),
        format=b.format,
        start=iso(b.start_ns * 1e-9) if b.end_ns else None,
        end=iso(b.end_ns * 1e-9) if b.end_ns else None,
        start_s=b.start_ns * 1e-9,
        end_s=b.end_ns * 1e-9,
        duration_s=round(dur, 6),
        messages=sum(t.count for t in b.topics.values()),
        topics=topics,
        choice=choice,
        tf=_tf_summary(b, tf, tf_full is not None),
        warnings=warnings,
    )


def tf_topics(b: Backend) -> list[TopicInfo]:
    """The log's TFMessage topics with messages, by name."""
    found = [t for t in b.topics.values() if t.msgtype == TFMESSAGE and t.count > 0]
    return sorted(found, key=lambda t: t.name)


def _tf_summary(b: Backend, tf: TfBuffer, full: bool) -> TfSummary:
    complete = full or all(
        t.count <= TF_SAMPLE_INFO or t.name.endswith("tf_static") for t in tf_topics(b)
    )
    return TfSummary(
        frames=tf.frames,
        edges=tf.tree(),
        roots=sorted({tf.root(f) for f in tf.frames}),
        complete=complete,
        note=None
        if complete
        else f"TF tree from /tf_static and the first {TF_SAMPLE_INFO} messages of each /tf topic",
    )


def topic_choices(choosers: Mapping[str, Chooser]) -> dict[str, TopicChoice]:
    """The topic each automatic choice would take, or why it cannot choose."""
    choice: dict[str, TopicChoice] = {}
    for key, fn in choosers.items():
        try:
            choice[key] = TopicChoice(fn())
        except LogError as exc:
            choice[key] = TopicChoice(None, str(exc))
    return choice


def describe_topic(
    b: Backend,
    info: TopicInfo,
    dur: float,
    firsts: dict[str, tuple[float, float]],
    warnings: list[str],
) -> TopicRow:
    """One topic, from the index plus its first message.

    ``firsts`` collects (first header stamp, its log time) per topic; ``warnings`` collects
    decoding problems.
    """
    row = TopicRow(
        name=info.name,
        type=info.msgtype,
        count=info.count,
        rate_hz=round(info.count / dur, 3) if dur > 0 and info.count > 1 else None,
        decodable=info.known,
    )
    if not info.known:
        reason = getattr(b, "unknown_reason", None)
        row.note = reason(info.msgtype) if reason else "no schema for this type"
        return row
    if info.count == 0:
        return row
    try:
        first = next(((log_ns, msg) for _t, log_ns, msg in b.messages([info.name])), None)
    except LogError as exc:
        row.error = str(exc)
        warnings.append(str(exc))
        return row
    if first is None:
        return row
    log_ns, msg = first
    header = getattr(msg, "header", None)
    if header is not None and hasattr(header, "stamp"):
        row.frame_ids = [norm_frame(header.frame_id)]
        if stamp_ns(header):
            firsts[info.name] = (stamp_ns(header) * 1e-9, log_ns * 1e-9)
            row.header_minus_log_s = round(firsts[info.name][0] - firsts[info.name][1], 3)
    if info.msgtype == "nav_msgs/msg/Odometry":
        row.child_frame_id = norm_frame(cast(OdometryMsg, msg).child_frame_id)
    if info.msgtype == POINTCLOUD2:
        row.cloud = describe_cloud(info.name, cast(PointCloud2Msg, msg), log_ns, warnings)
    return row


def describe_cloud(
    topic: str, msg: PointCloud2Msg, log_ns: int, warnings: list[str]
) -> CloudLayout:
    """Layout of a PointCloud2 message ``msg``, its valid points and per-point time field."""
    out = CloudLayout(
        height=int(msg.height),
        width=int(msg.width),
        point_step=int(msg.point_step),
        row_step=int(msg.row_step),
        is_bigendian=bool(msg.is_bigendian),
        is_dense=bool(msg.is_dense),
        fields=describe_fields(msg.fields),
    )
    try:
        stamp, _ = msg_time(msg.header, log_ns)
        cloud = cloud_from_msg(msg, stamp)
        _, ptime, problem = point_times(cloud, stamp)
        out.valid_points_first = int(cloud.xyz.shape[0])
        out.point_time = ptime
        if problem:
            warnings.append(f"{topic}: {problem}")
    except LogError as exc:
        out.error = str(exc)
        warnings.append(f"{topic}: {exc}")
    return out


def tf_sample(b: Backend, tol: float) -> TfBuffer:
    """The TF tree from /tf_static and the first TF_SAMPLE_INFO /tf messages (fast on long logs)."""
    tf = TfBuffer(tol)
    for info in tf_topics(b):
        if not info.known:
            continue
        static = info.name.endswith("tf_static")
        try:
            for i, (_t, log_ns, msg) in enumerate(b.messages([info.name])):
                if i >= TF_SAMPLE_INFO and not static:
                    break
                for s, _ in transforms_from_tf(cast(TFMessageMsg, msg), log_ns):
                    tf.add(s, static)
        except LogError as exc:  # describe what could be read; the reason is kept
            if not getattr(b, "truncated", None) and str(exc) not in tf.warnings:
                tf.warnings.append(str(exc))
    tf.finalize()
    return tf

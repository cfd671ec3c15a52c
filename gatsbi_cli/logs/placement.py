"""Placing clouds in the map frame: the resolved pose source, placers, per-scan statistics.

:func:`make_placer` turns a pose source (a pose topic's track, or TF) and a cloud frame into a
function ``times (K,) -> (ok (K,), T_map_cloud (K, 4, 4))``; :func:`place_cloud` applies it to
one cloud, per scan or per point (deskewing on a 1 ms grid of times), and counts what it did in
:class:`ScanStats`.
"""

from __future__ import annotations

from collections.abc import Callable, Iterator, Sequence
from dataclasses import asdict, dataclass, field
from types import ModuleType
from typing import Any, cast

import numpy as np
from numpy.typing import NDArray

from gatsbi_cli.ckernels import c_extension
from gatsbi_cli.errors import LogError
from gatsbi_cli.logs.messages import PoseTypeMsg, pose_from_msg
from gatsbi_cli.logs.pointcloud import Cloud, point_times
from gatsbi_cli.logs.poses import (
    Chunk,
    TfBuffer,
    Track,
    extrinsic_matrix,
    finite3,
    quat_ok,
    usable_rows,
)

TF = "/tf"
TIME_BIN_S = 1e-3  # per-point poses are evaluated on this grid of times

Placer = Callable[[NDArray[np.float64]], tuple[NDArray[np.bool_], NDArray[np.float64]]]


@dataclass
class ScanStats:
    """What :meth:`~gatsbi_cli.logs.source.LogSource.iter_scans` did (``last_stats``).

    Counts of scans and points, the map frame and how scans were placed, where stamps came
    from, the per-point time field used (if any), and warnings. Reads like a mapping too
    (``stats["placed"]``, ``dict(stats)``) with the keys of :meth:`to_json`.
    """

    cloud_topic: str
    pose_topic: str
    scans: int = 0
    placed: int = 0
    skipped_no_pose: int = 0
    points: int = 0
    raw_points: int = 0
    invalid_points: int = 0
    map_frame: str | None = None
    placement: str | None = None
    stamp_source: str | None = None
    per_point_time: str | None = None
    deskewed_scans: int = 0
    warnings: list[str] = field(default_factory=list)
    stamp_offset_s: float | None = None  # worst header - log time offset, when headers had stamps

    def to_json(self) -> dict[str, Any]:
        """The statistics as a JSON object (``stamp_offset_s`` only when known)."""
        out = asdict(self)
        if self.stamp_offset_s is None:
            del out["stamp_offset_s"]
        return out

    def keys(self) -> list[str]:
        """Keys of :meth:`to_json`."""
        return list(self.to_json())

    def __getitem__(self, key: str) -> Any:
        return self.to_json()[key]

    def __contains__(self, key: object) -> bool:
        return key in self.to_json()

    def __iter__(self) -> Iterator[str]:
        return iter(self.keys())

    def get(self, key: str, default: Any = None) -> Any:
        """``stats[key]``, or ``default`` when absent."""
        return self.to_json().get(key, default)


@dataclass
class PoseSource:
    """The pose source resolved for one pose topic choice."""

    topic: str  # '/tf' or a pose topic
    frame: str  # map frame ('' in TF mode: depends on the cloud frame)
    child: str  # Odometry child frame ('' when unknown)
    track: Track | None
    tf: TfBuffer
    from_header: bool
    offsets: list[float]  # header - log time of pose messages, seconds


@dataclass
class PoseTopic:
    """The messages of one pose topic, collected as they are read (see ``LogSource._tf_buffer``)."""

    topic: str
    msgtype: str
    samples: list[Chunk] = field(default_factory=list)  # runs of usable poses, in order
    offsets: list[float] = field(default_factory=list)
    frames: set[str] = field(default_factory=set)
    child: str = ""
    from_header: bool = True
    bad: int = 0

    def take(self, log_ns: int, msg: object) -> None:
        """Add one message (NaN or zero-quaternion poses are counted, not kept)."""
        s, fh = pose_from_msg(cast(PoseTypeMsg, msg), self.msgtype, log_ns)
        self.from_header = self.from_header and fh
        if fh:
            self.offsets.append(s.stamp - log_ns * 1e-9)
        if not (finite3(s.p) and quat_ok(s.q)):
            self.bad += 1
            return
        self.samples.append((np.array([s.stamp]), s.p.reshape(1, 3), s.q.reshape(1, 4)))
        self.frames.add(s.frame)
        self.child = self.child or s.child

    def take_rows(
        self,
        log_ns: NDArray[np.int64],
        stamp: NDArray[np.float64],
        from_header: NDArray[np.bool_],
        frame: str,
        child: str,
        p: NDArray[np.float64],
        q: NDArray[np.float64],
    ) -> None:
        """Many :meth:`take` calls at once, the same result: messages in order, all in
        ``frame`` (``child``), header stamps ``stamp`` (log times where ``from_header`` is
        False) and poses ``p (K, 3)``, ``q (K, 4)``."""
        if stamp.size == 0:
            return
        self.from_header = self.from_header and bool(from_header.all())
        fh = np.flatnonzero(from_header)
        if fh.size:
            self.offsets.extend((stamp[fh] - log_ns[fh].astype(np.float64) * 1e-9).tolist())
        good = usable_rows(p, q)
        self.bad += int(good.size - np.count_nonzero(good))
        if not good.any():
            return
        self.samples.append((stamp[good], p[good], q[good]))
        self.frames.add(frame)
        self.child = self.child or child

    def source(self, tf: TfBuffer) -> PoseSource:
        """The pose source, or LogError when the topic held no usable pose or changed frame."""
        if not self.samples:
            raise LogError(
                f"pose topic {self.topic!r} has no usable pose ({self.bad} with NaN or zero "
                "quaternion)"
            )
        if len(self.frames) > 1:
            raise LogError(f"pose topic {self.topic!r} changes frame: {sorted(self.frames)!r}")
        track = Track.from_chunks(self.samples)
        frame = next(iter(self.frames))
        return PoseSource(self.topic, frame, self.child, track, tf, self.from_header, self.offsets)


def make_placer(
    poses: PoseSource, cloud_frame: str, extrinsic: Sequence[float] | None, tol: float
) -> tuple[str, Placer, str, bool]:
    """(map frame, f(times (K,)) -> (ok (K,), T_map_cloud (K, 4, 4)), description, registered).

    ``registered``: the clouds are already in the map frame (the pose topic's frame); their
    points are kept as recorded and ``T`` is the body pose, used only for the origin.
    """
    tf = poses.tf
    E = extrinsic_matrix(extrinsic) if extrinsic is not None else None
    if poses.topic == TF:
        in_tf = cloud_frame in tf.parent or cloud_frame in tf.parent.values()
        leaves = sorted(set(tf.parent) - set(tf.parent.values()))
        if not in_tf and (E is None or len(leaves) != 1):
            raise LogError(
                f"cloud frame {cloud_frame!r} is not in the TF tree (frames: "
                f"{', '.join(tf.frames)}); give --pose-topic, or --extrinsic relative to the "
                + (
                    "only leaf frame"
                    if len(leaves) == 1
                    else "body when the tree has one leaf frame"
                )
                + f" (leaves: {', '.join(leaves) or 'none'})"
            )
        root = tf.root(cloud_frame if in_tf else leaves[0])
        if E is None:

            def place_tf(
                t: NDArray[np.float64],
            ) -> tuple[NDArray[np.bool_], NDArray[np.float64]]:
                return tf.to_ancestor_many(cloud_frame, root, t)

            return root, place_tf, f"TF {cloud_frame} -> {root}", False
        body = tf.parent.get(cloud_frame, cloud_frame) if in_tf else leaves[0]
        E_tf = E

        def place_tf_ext(
            t: NDArray[np.float64],
        ) -> tuple[NDArray[np.bool_], NDArray[np.float64]]:
            ok, T = tf.to_ancestor_many(body, root, t)
            return ok, T @ E_tf

        return (
            root,
            place_tf_ext,
            f"TF {body} -> {root}, extrinsic {body} -> {cloud_frame} given",
            False,
        )
    track = poses.track
    if track is None:  # pragma: no cover - only TF mode has no track
        raise LogError("internal: pose topic without a track")
    link: str | None = None
    if cloud_frame == poses.frame and E is None:

        def place_body(t: NDArray[np.float64]) -> tuple[NDArray[np.bool_], NDArray[np.float64]]:
            return track.at_many(t, tol)

        how = f"clouds already in {cloud_frame!r}: points as recorded, origin from the pose"
        return poses.frame, place_body, f"{poses.topic} ({how})", True
    if E is not None:
        how = "extrinsic given"
    else:
        pose_body = body_frame(poses, cloud_frame)
        if pose_body is None:
            how = f"cloud frame {cloud_frame!r} not in TF: identity extrinsic"
        elif pose_body == cloud_frame:
            how = "identity extrinsic: the cloud frame is the pose's body"
        else:
            link = pose_body
            how = f"extrinsic from TF {pose_body} -> {cloud_frame}"
    E_fixed = np.eye(4) if E is None else E

    def place_pose(t: NDArray[np.float64]) -> tuple[NDArray[np.bool_], NDArray[np.float64]]:
        ok, T = track.at_many(t, tol)
        if link is None:
            return ok, T @ E_fixed
        ok_x, X = tf.to_ancestor_many(cloud_frame, link, t)
        return ok & ok_x, T @ X

    return poses.frame, place_pose, f"{poses.topic} ({how})", False


def body_frame(poses: PoseSource, cloud_frame: str) -> str | None:
    """The frame a pose topic's poses belong to, found on the cloud frame's TF chain."""
    tf = poses.tf
    if cloud_frame not in tf.parent:
        return cloud_frame if cloud_frame in (poses.child, "") or not tf.parent else None
    chain = tf.chain(cloud_frame)
    if poses.child and poses.child in chain:
        return poses.child
    if poses.frame in chain:
        return chain[chain.index(poses.frame) - 1]
    return chain[-1]


def place_cloud(
    cloud: Cloud,
    stamp: float,
    place: Placer,
    registered: bool,
    per_point_time: bool,
    stats: ScanStats,
) -> tuple[NDArray[np.float64], NDArray[np.float64]] | None:
    """(points (N, 3) map frame, origin (3,)) of one cloud, or None when a pose is missing.

    Per point when the cloud has a usable time field (poses on a 1 ms grid), else per scan.
    """
    times = name = None
    problem = ""
    if not registered and per_point_time and cloud.xyz.shape[0]:
        times, name, problem = point_times(cloud, stamp)
    ck = c_extension("logs._clogs")
    if times is None:
        ok, T = place(np.array([stamp]))
    else:  # the scan stamp and every time bin in one call (each pose is computed on its own)
        tmin = times.min()
        uniq, inv = time_bins(times, tmin, ck)
        ok, T = place(np.concatenate([[stamp], tmin + uniq * TIME_BIN_S]))
    if not ok[0]:
        return None
    origin = T[0, :3, 3].copy()
    if registered:
        return cloud.xyz.copy(), origin
    if per_point_time and cloud.xyz.shape[0]:
        if problem and problem not in stats.warnings:
            stats.warnings.append(problem)
        stats.per_point_time = stats.per_point_time or name
    if times is None:
        return cloud.xyz @ T[0, :3, :3].T + origin, origin
    if not ok[1:].all():
        return None
    stats.deskewed_scans += 1
    return deskewed(cloud.xyz, inv, T[1:], ck), origin


def time_bins(
    times: NDArray[np.float64], tmin: float, ck: ModuleType | None = None
) -> tuple[NDArray[np.int64], NDArray[np.int64]]:
    """(bins (K,) ascending, each point's index into them (N,)) of per-point ``times`` on the
    :data:`TIME_BIN_S` grid from ``tmin``: ``np.unique(np.round((times - tmin) / TIME_BIN_S),
    return_inverse=True)``, in C when ``ck`` (the ``logs._clogs`` extension) is given."""
    if ck is not None:
        t = np.ascontiguousarray(times, dtype=np.float64)
        inv = np.empty(t.shape[0], dtype=np.int64)
        uniq = np.empty(t.shape[0], dtype=np.int64)
        k = ck.time_bins(t, float(tmin), TIME_BIN_S, inv, uniq)
        if k >= 0:
            return uniq[:k], inv
    bins = np.round((times - tmin) / TIME_BIN_S).astype(np.int64)
    uniq, inv = np.unique(bins, return_inverse=True)
    return uniq, inv.reshape(-1)


def deskewed(
    xyz: NDArray[np.float64],
    inv: NDArray[np.int64],
    T: NDArray[np.float64],
    ck: ModuleType | None = None,
) -> NDArray[np.float64]:
    """``xyz (N, 3)`` each moved by its own pose ``T[inv] (K, 4, 4)``: rotation, then
    translation, as ``np.einsum('nij,nj->ni') + t`` computes it (in C when ``ck`` is given)."""
    if ck is not None:
        out = np.empty((xyz.shape[0], 3), dtype=np.float64)
        ck.place_points(
            np.ascontiguousarray(xyz, dtype=np.float64),
            np.ascontiguousarray(inv, dtype=np.int64),
            np.ascontiguousarray(T, dtype=np.float64),
            out,
        )
        return out
    Tp = T[inv]
    out_np: NDArray[np.float64] = np.einsum("nij,nj->ni", Tp[:, :3, :3], xyz) + Tp[:, :3, 3]
    return out_np

"""The direct mcap reader (``logs.mcap_chunks``) and CDR decoders (``logs.cdr_fast``) against
rosbags, the general reader: the same messages in the same order with the same values."""

from __future__ import annotations

import shutil
import struct
from pathlib import Path

import numpy as np
import pytest

from gatsbi_cli.errors import LogError
from tests.conftest import SAMPLE_DATA

LOG = SAMPLE_DATA / "box_girder.mcap"


def _flat(obj: object, depth: int = 0) -> object:
    """A message as nested plain values (rosbags dataclasses and our slot objects alike)."""
    if isinstance(obj, np.ndarray):
        return obj.tolist()
    if isinstance(obj, (list, tuple)):
        return [_flat(x, depth + 1) for x in obj]
    if isinstance(obj, (int, float, str, bool)) or obj is None:
        return obj
    names = getattr(obj, "__slots__", None) or list(getattr(obj, "__dataclass_fields__", {}))
    # ROS constants (UPPER_CASE class attributes of rosbags' classes) are not fields
    return {
        n: _flat(getattr(obj, n), depth + 1)
        for n in names
        if not n.isupper() and n != "__msgtype__"
    }


def _both(topics: list[str]) -> tuple[list, list]:
    from gatsbi_cli.logs.formats import RosbagsBackend, _open_mcap
    from gatsbi_cli.logs.mcap_chunks import McapCdrBackend

    fast = _open_mcap(LOG)
    assert isinstance(fast, McapCdrBackend)
    slow = RosbagsBackend([LOG], "mcap (ros2 profile)", ros1=False)
    try:
        return list(fast.messages(topics)), list(slow.messages(topics))
    finally:
        fast.close()
        slow.close()


def test_every_message_of_the_sample_log_as_rosbags_reads_it() -> None:
    """Every TF, pose, cloud and fix of the sample log: the same topics and log times in the
    same order as rosbags', and the same decoded values (cloud bytes included)."""
    if not LOG.is_file():
        pytest.skip("sample_data/box_girder.mcap is missing")
    topics = ["/tf", "/tf_static", "/pose", "/lidar/points", "/fix"]
    fast, slow = _both(topics)
    assert len(fast) == len(slow) > 1000
    assert [(t, n) for t, n, _ in fast] == [(t, n) for t, n, _ in slow]
    kinds = set()
    for (topic, _, a), (_, _, b) in zip(fast, slow, strict=True):
        assert _flat(a) == _flat(b), topic
        kinds.add(type(a).__name__)
    assert kinds == {"TFMessage", "PoseStamped", "PointCloud2", "NavSatFix"}


def test_time_window_matches_rosbags() -> None:
    from gatsbi_cli.logs.formats import RosbagsBackend, _open_mcap

    fast = _open_mcap(LOG)
    slow = RosbagsBackend([LOG], "mcap (ros2 profile)", ros1=False)
    try:
        t0 = fast.start_ns
        assert t0 == slow.start_ns and fast.end_ns == slow.end_ns
        assert {k: (v.msgtype, v.count) for k, v in fast.topics.items()} == {
            k: (v.msgtype, v.count) for k, v in slow.topics.items()
        }
        lo, hi = t0 + 3_000_000_000, t0 + 7_500_000_000
        a = [(t, n) for t, n, _ in fast.messages(["/lidar/points", "/pose"], lo, hi)]
        b = [(t, n) for t, n, _ in slow.messages(["/lidar/points", "/pose"], lo, hi)]
        assert a == b and a and all(lo <= n < hi for _, n in a)
    finally:
        fast.close()
        slow.close()


def _store():  # type: ignore[no-untyped-def]
    from rosbags.typesys import Stores, get_typestore

    return get_typestore(Stores.ROS2_HUMBLE)


@pytest.mark.parametrize("seed", range(6))
def test_decoders_agree_with_rosbags_on_every_alignment(seed: int) -> None:
    """Messages built and serialised by rosbags, with frame names of every length mod 8 (so
    every padding case before the doubles and the point fields), decode to the same values."""
    from gatsbi_cli.logs import cdr_fast

    st = _store()
    rng = np.random.default_rng(seed)
    T = st.types

    def name() -> str:
        return "f" * int(rng.integers(0, 12))

    def header():  # type: ignore[no-untyped-def]
        stamp = T["builtin_interfaces/msg/Time"](sec=int(rng.integers(0, 2**31)), nanosec=7)
        return T["std_msgs/msg/Header"](stamp=stamp, frame_id=name())

    tfs = []
    for _ in range(int(rng.integers(0, 4))):
        tr = T["geometry_msgs/msg/Transform"](
            translation=T["geometry_msgs/msg/Vector3"](*rng.normal(size=3)),
            rotation=T["geometry_msgs/msg/Quaternion"](*rng.normal(size=4)),
        )
        tfs.append(
            T["geometry_msgs/msg/TransformStamped"](
                header=header(), child_frame_id=name(), transform=tr
            )
        )
    tf = T["tf2_msgs/msg/TFMessage"](transforms=tfs)
    pose = T["geometry_msgs/msg/PoseStamped"](
        header=header(),
        pose=T["geometry_msgs/msg/Pose"](
            position=T["geometry_msgs/msg/Point"](*rng.normal(size=3)),
            orientation=T["geometry_msgs/msg/Quaternion"](*rng.normal(size=4)),
        ),
    )
    PF = T["sensor_msgs/msg/PointField"]
    fields = [PF(name=name() + "x", offset=4 * i, datatype=7, count=1) for i in range(3)]
    cloud = T["sensor_msgs/msg/PointCloud2"](
        header=header(), height=1, width=5, fields=fields, is_bigendian=False, point_step=12,
        row_step=60, data=rng.integers(0, 255, 60).astype(np.uint8), is_dense=True,
    )  # fmt: skip
    fix = T["sensor_msgs/msg/NavSatFix"](
        header=header(),
        status=T["sensor_msgs/msg/NavSatStatus"](status=-1, service=3),
        latitude=40.4, longitude=-79.9, altitude=250.0,
        position_covariance=rng.normal(size=9), position_covariance_type=2,
    )  # fmt: skip
    for msg, mt in (
        (tf, "tf2_msgs/msg/TFMessage"),
        (pose, "geometry_msgs/msg/PoseStamped"),
        (cloud, "sensor_msgs/msg/PointCloud2"),
        (fix, "sensor_msgs/msg/NavSatFix"),
    ):
        raw = bytes(st.serialize_cdr(msg, mt))
        got = cdr_fast.DECODERS[mt](memoryview(raw))
        assert got is not None, mt
        assert _flat(got) == _flat(st.deserialize_cdr(raw, mt)), mt


def test_decoders_refuse_what_they_do_not_recognise() -> None:
    """Big-endian CDR, a payload cut short or one longer than the standard layout: None (the
    caller then uses rosbags), never a wrong message."""
    from gatsbi_cli.logs import cdr_fast

    st = _store()
    T = st.types
    stamp = T["builtin_interfaces/msg/Time"](sec=1, nanosec=2)
    pose = T["geometry_msgs/msg/PoseStamped"](
        header=T["std_msgs/msg/Header"](stamp=stamp, frame_id="map"),
        pose=T["geometry_msgs/msg/Pose"](
            position=T["geometry_msgs/msg/Point"](1.0, 2.0, 3.0),
            orientation=T["geometry_msgs/msg/Quaternion"](0.0, 0.0, 0.0, 1.0),
        ),
    )
    raw = bytes(st.serialize_cdr(pose, "geometry_msgs/msg/PoseStamped"))
    assert cdr_fast.pose_stamped(raw) is not None
    assert cdr_fast.pose_stamped(b"\x00\x00" + raw[2:]) is None  # big-endian header
    assert cdr_fast.pose_stamped(raw[:-8]) is None
    assert cdr_fast.pose_stamped(raw + b"\x00" * 8) is None
    assert cdr_fast.tf_message(raw) is None  # a pose is not a TF message
    assert cdr_fast.point_cloud2(raw[:20]) is None


def test_a_damaged_chunk_is_one_clear_error(tmp_path: Path) -> None:
    """Bytes of a chunk overwritten: reading says the log is corrupt, in one LogError."""
    from gatsbi_cli.logs.formats import _open_mcap
    from gatsbi_cli.logs.mcap_chunks import McapCdrBackend

    bad = tmp_path / "bad.mcap"
    shutil.copy(LOG, bad)
    back = _open_mcap(bad)
    assert isinstance(back, McapCdrBackend)
    first = back.chunked.chunks[0]
    back.close()
    with open(bad, "r+b") as fh:  # the chunk's compressed records: zstd will not decode this
        fh.seek(first.chunk_start_offset + 60)
        fh.write(struct.pack("<8Q", *([0xDEADBEEF] * 8)))
    back = _open_mcap(bad)
    with pytest.raises(LogError, match="corrupt or truncated"):
        list(back.messages(["/tf", "/lidar/points"]))
    back.close()


def test_a_remembered_layout_is_used_only_for_the_same_frames() -> None:
    """Two TF messages and two poses of the same length but other frame names: each decodes
    its own names and values (the layout remembered from the first does not apply)."""
    from gatsbi_cli.logs import cdr_fast

    st = _store()
    T = st.types

    def tf(frame: str, child: str, x: float):  # type: ignore[no-untyped-def]
        h = T["std_msgs/msg/Header"](
            stamp=T["builtin_interfaces/msg/Time"](sec=5, nanosec=6), frame_id=frame
        )
        tr = T["geometry_msgs/msg/Transform"](
            translation=T["geometry_msgs/msg/Vector3"](x, 0.0, 0.0),
            rotation=T["geometry_msgs/msg/Quaternion"](0.0, 0.0, 0.0, 1.0),
        )
        ts = T["geometry_msgs/msg/TransformStamped"](header=h, child_frame_id=child, transform=tr)
        msg = T["tf2_msgs/msg/TFMessage"](transforms=[ts])
        return bytes(st.serialize_cdr(msg, "tf2_msgs/msg/TFMessage"))

    a, b = tf("odom", "base", 1.0), tf("map1", "body", 2.0)
    assert len(a) == len(b)
    for raw, want in ((a, ("odom", "base", 1.0)), (b, ("map1", "body", 2.0)), (a, None)):
        got = cdr_fast.tf_message(raw)
        assert got is not None
        ts = got.transforms[0]
        name = (ts.header.frame_id, ts.child_frame_id, ts.transform.translation.x)
        assert name == (want or ("odom", "base", 1.0))


def _write_with_mcap_ros2(path: Path, compression: str, seed: int) -> list[tuple[str, int]]:
    """A log written by another writer, ``mcap_ros2`` (its own CDR encoder), in small chunks and
    with log times out of order, so chunks overlap in time; returns (topic, log time) sent."""
    from mcap.writer import CompressionType
    from mcap_ros2.writer import Writer

    st = _store()
    rng = np.random.default_rng(seed)
    defs = {
        mt: st.generate_msgdef(mt, ros_version=2)[0]
        for mt in (
            "tf2_msgs/msg/TFMessage",
            "geometry_msgs/msg/PoseStamped",
            "sensor_msgs/msg/PointCloud2",
            "sensor_msgs/msg/NavSatFix",
        )
    }
    kind = {"zstd": CompressionType.ZSTD, "lz4": CompressionType.LZ4, "": CompressionType.NONE}
    sent = []
    with open(path, "wb") as fh:
        w = Writer(fh, chunk_size=1500, compression=kind[compression])
        schema = {mt: w.register_msgdef(mt, text) for mt, text in defs.items()}
        t0 = 1_700_000_000_000_000_000
        for i in rng.permutation(120):  # distinct times, written out of order
            t = t0 + int(i) * 10_000_000 + int(rng.integers(0, 1000))
            stamp = {"sec": int(t // 10**9), "nanosec": int(t % 10**9)}
            frame = "f" * int(rng.integers(1, 9))
            q = rng.normal(size=4)
            k = int(i) % 4
            if k == 0:
                topic, mt = "/tf", "tf2_msgs/msg/TFMessage"
                msg: dict = {"transforms": [{
                    "header": {"stamp": stamp, "frame_id": frame},
                    "child_frame_id": "base" + frame,
                    "transform": {
                        "translation": dict(zip("xyz", rng.normal(size=3).tolist(), strict=True)),
                        "rotation": dict(zip("xyzw", q.tolist(), strict=True)),
                    },
                }]}  # fmt: skip
            elif k == 1:
                topic, mt = "/pose", "geometry_msgs/msg/PoseStamped"
                msg = {"header": {"stamp": stamp, "frame_id": frame}, "pose": {
                    "position": dict(zip("xyz", rng.normal(size=3).tolist(), strict=True)),
                    "orientation": dict(zip("xyzw", q.tolist(), strict=True)),
                }}  # fmt: skip
            elif k == 2:
                topic, mt = "/points", "sensor_msgs/msg/PointCloud2"
                n = int(rng.integers(1, 40))
                fields = [
                    {"name": a, "offset": 4 * j, "datatype": 7, "count": 1}
                    for j, a in enumerate("xyz")
                ]
                msg = {
                    "header": {"stamp": stamp, "frame_id": frame}, "height": 1, "width": n,
                    "fields": fields, "is_bigendian": False, "point_step": 12,
                    "row_step": 12 * n, "data": rng.normal(size=3 * n).astype("<f4").tobytes(),
                    "is_dense": True,
                }  # fmt: skip
            else:
                topic, mt = "/fix", "sensor_msgs/msg/NavSatFix"
                msg = {
                    "header": {"stamp": stamp, "frame_id": frame},
                    "status": {"status": int(rng.integers(-1, 3)), "service": 1},
                    "latitude": 40.0 + rng.normal(), "longitude": -80.0 + rng.normal(),
                    "altitude": 300.0 * rng.random(),
                    "position_covariance": rng.normal(size=9).tolist(),
                    "position_covariance_type": 2,
                }  # fmt: skip
            w.write_message(topic, schema[mt], msg, log_time=t, publish_time=t)
            sent.append((topic, t))
        w.finish()
    return sent


@pytest.mark.parametrize(("compression", "seed"), [("zstd", 0), ("lz4", 1), ("", 2)])
def test_a_log_from_another_writer_with_overlapping_chunks(
    tmp_path: Path, compression: str, seed: int
) -> None:
    """Written by ``mcap_ros2`` in overlapping chunks: every message comes back once, in log-time
    order, with the values rosbags decodes from the same file."""
    from gatsbi_cli.logs.formats import RosbagsBackend, _open_mcap
    from gatsbi_cli.logs.mcap_chunks import McapCdrBackend

    path = tmp_path / "other.mcap"
    sent = _write_with_mcap_ros2(path, compression, seed)
    fast = _open_mcap(path)
    assert isinstance(fast, McapCdrBackend)
    starts = sorted((c.message_start_time, c.message_end_time) for c in fast.chunked.chunks)
    assert len(starts) > 5
    assert any(b[0] <= a[1] for a, b in zip(starts, starts[1:], strict=False))  # overlapping
    slow = RosbagsBackend([path], "mcap (ros2 profile)", ros1=False)
    try:
        topics = ["/tf", "/pose", "/points", "/fix"]
        got = list(fast.messages(topics))
        assert [(t, n) for t, n, _ in got] == sorted(sent, key=lambda x: x[1])
        ref = {n: m for _, n, m in slow.messages(topics)}
        assert len(ref) == len(sent)
        for _, n, m in got:
            assert _flat(m) == _flat(ref[n])
        assert fast._rosbags is None  # every type decoded directly
    finally:
        fast.close()
        slow.close()


@pytest.mark.parametrize(("compression", "seed"), [("zstd", 3), ("lz4", 5), ("", 6)])
def test_payloads_outlive_the_reused_read_buffer(
    tmp_path: Path, compression: str, seed: int
) -> None:
    """Every chunk's compressed bytes are read into one reused buffer: payloads held while
    later chunks were read into it, with no chunk kept between passes, are still the bytes the
    mcap library reads (an uncompressed chunk must be copied out of the buffer)."""
    from mcap.reader import make_reader

    from gatsbi_cli.logs import mcap_chunks
    from gatsbi_cli.logs.formats import _open_mcap

    path = tmp_path / "other.mcap"
    _write_with_mcap_ros2(path, compression, seed)
    with open(path, "rb") as fh:
        ref = sorted((m.log_time, bytes(m.data)) for _, _, m in make_reader(fh).iter_messages())
    back = _open_mcap(path)
    cm = back.chunked
    try:
        assert len(cm.chunks) > 5
        cm._cached = mcap_chunks.CACHE_BYTES  # nothing kept: only the payloads hold the chunks
        held = list(cm.messages(set(cm.channels)))
    finally:
        back.close()
    assert sorted((t, bytes(p)) for _, t, p in held) == ref


def test_a_chunk_whose_size_is_wrong_is_one_clear_error(tmp_path: Path) -> None:
    """A chunk header's uncompressed size one byte short or one byte long of what its zstd
    records hold: a LogError that says the log is corrupt, for either."""
    from gatsbi_cli.logs.formats import _open_mcap

    path = tmp_path / "other.mcap"
    _write_with_mcap_ros2(path, "zstd", 4)
    back = _open_mcap(path)
    first = back.chunked.chunks[0]
    back.close()
    for delta in (-1, 1):
        bad = tmp_path / f"bad{delta}.mcap"
        shutil.copy(path, bad)
        with open(bad, "r+b") as fh:  # opcode, length, start, end, then the uncompressed size
            fh.seek(first.chunk_start_offset + 1 + 8 + 8 + 8)
            fh.write(struct.pack("<Q", first.uncompressed_size + delta))
        back = _open_mcap(bad)
        with pytest.raises(LogError, match="corrupt or truncated"):
            list(back.messages(["/tf", "/pose", "/points", "/fix"]))
        back.close()

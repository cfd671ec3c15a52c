"""The fast paths of reading a map's log against the reference computations, bit for bit.

- ``logs._clogs`` (C, built at install) against the NumPy code it replaces: per-point deskew
  bins and placement (``np.einsum``), valid returns, slerp rotations and ``Track.at_many``,
  per-point times, MCAP chunk records;
- the batch decoding of TF / PoseStamped messages (``cdr_fast.decode_rows``,
  ``TfBuffer.add_rows``, ``PoseTopic.take_rows``) against the message by message loop;
- the array merge of ``ChunkedMcap.messages`` against the heap it replaced;
- the direct MCAP summary reader against the ``mcap`` library's.
"""

from __future__ import annotations

import heapq
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from gatsbi_cli.ckernels import c_extension
from gatsbi_cli.logs import cdr_fast, open_log
from gatsbi_cli.logs.messages import PoseSample, transforms_from_tf
from gatsbi_cli.logs.placement import PoseTopic, deskewed, time_bins
from gatsbi_cli.logs.pointcloud import Cloud, point_times, valid_points
from gatsbi_cli.logs.poses import TfBuffer, Track, quat_multiply, quats_to_matrices
from tests.conftest import SAMPLE_DATA
from tests.logs.logbuilder import (
    LogSpec,
    cloud_msg,
    pose_msg,
    quat_yaw,
    tf_msg,
    transform_msg,
    write_log,
)

GIRDER = SAMPLE_DATA / "box_girder.mcap"
CK = c_extension("logs._clogs")
needs_c = pytest.mark.skipif(CK is None, reason="logs._clogs not built (NumPy path only)")


def same(a: np.ndarray, b: np.ndarray) -> bool:
    """Equal arrays, bit for bit (signed zeros and NaN payloads included)."""
    a, b = np.asarray(a), np.asarray(b)
    if a.shape != b.shape or a.dtype != b.dtype:
        return False
    return bool((a.view(np.uint8) == b.view(np.uint8)).all()) if a.size else True


def numpy_only(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv("GATSBI_KERNELS", "numba")  # c_extension() -> None everywhere


# -- placement -------------------------------------------------------------------------------
@needs_c
def test_time_bins_and_placement_match_numpy() -> None:
    rng = np.random.default_rng(11)
    for n in [1, 2, 3, 7, 64, 1000, 6901, 100_000]:
        stamp = 1.7e9 + rng.random()
        times = stamp + rng.random(n) * rng.choice([1e-4, 0.1, 0.9])
        if n > 5:
            times[:3] = times[3]  # repeated times
        tmin = times.min()
        u_c, i_c = time_bins(times, tmin, CK)
        u_n, i_n = time_bins(times, tmin, None)
        assert same(u_c, u_n) and same(i_c, i_n.astype(np.int64))
        k = u_c.size
        T = rng.normal(size=(k + 1, 4, 4)) * rng.choice([1e-3, 1.0, 1e3], size=(k + 1, 1, 1))
        T[rng.random(k + 1) < 0.2, :3, 3] = -0.0
        xyz = rng.normal(size=(n, 3)) * rng.choice([1e-2, 1.0, 1e2], size=(n, 1))
        xyz[rng.random(n) < 0.05] = 0.0
        xyz[rng.random(n) < 0.05, 1] = -0.0
        assert same(deskewed(xyz, i_c, T[1:], CK), deskewed(xyz, i_c, T[1:], None))


@needs_c
def test_placement_kernels_check_their_arguments() -> None:
    xyz = np.zeros((4, 3))
    with pytest.raises(ValueError, match="outside T"):
        CK.place_points(xyz, np.array([0, 1, 2, 5]), np.zeros((3, 4, 4)), np.empty((4, 3)))
    with pytest.raises(TypeError, match="element type"):
        CK.place_points(xyz.astype(np.float32), np.zeros(4, np.int64), np.zeros((1, 4, 4)), xyz)
    with pytest.raises(ValueError, match="shape"):
        CK.valid_xyz(np.zeros((4, 2)), np.empty((4, 2)), np.empty(4, np.bool_))
    with pytest.raises(TypeError, match="writable"):
        ro = np.empty(4, np.int64)
        ro.flags.writeable = False
        CK.time_bins(np.zeros(4), 0.0, 1e-3, ro, np.empty(4, np.int64))
    # bins that do not fit: -1, the caller falls back to NumPy
    assert CK.time_bins(np.array([0.0, 1e9]), 0.0, 1e-3, *np.empty((2, 2), np.int64)) == -1


@needs_c
def test_cloud_kernels_refuse_layouts_that_overflow() -> None:
    """A point step or field offset whose products overflowed passed the layout check and read
    outside the buffer (an AddressSanitizer run found it): now a ValueError."""
    raw = np.zeros(64, np.uint8)
    xyz, mask = np.empty((4, 3)), np.empty(4, np.bool_)
    for step, offs in ((2**62, (0, 4, 8)), (16, (2**63 - 1, 4, 8)), (16, (2**63 - 4, 4, 8))):
        with pytest.raises(ValueError, match="does not fit"):
            CK.cloud_points(raw, step, offs, (4, 4, 4), xyz, mask)
    assert CK.cloud_points(raw, 16, (0, 4, 8), (4, 4, 4), xyz, mask) == 0  # all at the origin
    mask[:] = True
    for step, off in ((2**62, 0), (16, 2**63 - 1), (16, 2**63 - 4)):
        with pytest.raises(ValueError, match="does not fit"):
            CK.cloud_field(raw, step, off, 4, mask, np.empty(16, np.uint8))


@needs_c
def test_valid_points_match_numpy() -> None:
    rng = np.random.default_rng(3)
    xyz = rng.normal(size=(5000, 3))
    xyz[rng.random(5000) < 0.1] = 0.0
    xyz[rng.random(5000) < 0.05, 0] = np.nan
    xyz[rng.random(5000) < 0.05, 2] = -np.inf
    xyz[:10] = [0.0, -0.0, 0.0]
    ref, mask = valid_points(xyz, None)
    if CK is not None:
        got, m = valid_points(xyz, CK)
        assert same(got, ref) and same(m, mask)
    assert ref.shape[0] == int(mask.sum()) < 5000


@needs_c
def test_float_times_match_numpy(monkeypatch: pytest.MonkeyPatch) -> None:
    rng = np.random.default_rng(5)
    stamp = 1.7e9 + 0.25
    cases = [
        rng.random(700).astype(np.float32) * 0.1,  # relative seconds
        (stamp + rng.random(700) * 0.1).astype(np.float64),  # absolute
        rng.random(700) * 3.0,  # relative, too far
        np.array([0.01, np.nan, 0.02], dtype=np.float32),
        np.array([0.01, np.inf], dtype=np.float64),
    ]
    got = []
    for col in cases:
        cloud = Cloud(stamp, "lidar", np.ones((col.size, 3)), {"time": col})
        got.append(point_times(cloud, stamp))
    numpy_only(monkeypatch)
    for col, (t, name, problem) in zip(cases, got, strict=True):
        cloud = Cloud(stamp, "lidar", np.ones((col.size, 3)), {"time": col})
        t0, name0, problem0 = point_times(cloud, stamp)
        assert (name, problem) == (name0, problem0)
        assert (t is None) == (t0 is None)
        if t is not None and t0 is not None:
            assert same(t, t0)
    assert got[0][0] is not None and got[1][0] is not None and got[2][0] is None


# -- pose tracks -----------------------------------------------------------------------------
def random_track(rng: np.random.Generator, m: int) -> Track:
    t = np.cumsum(rng.random(m) * 0.05 + 0.001) + 1.7e9
    if m > 20:
        t[m // 2 :] += 5.0  # a hole that is not bridged
    p = rng.normal(size=(m, 3)) * 10.0
    q = rng.normal(size=(m, 4))
    q[: m // 3] = [0.0, 0.0, 0.0, 1.0]  # still: zero steps (the small-angle series)
    q[m // 3 : m // 3 + 3] *= 1e-4  # tiny steps near the series' edge
    return Track(t, p, q)


@needs_c
def test_rotations_match_numpy() -> None:
    rng = np.random.default_rng(9)
    a, b = rng.normal(size=(1000, 4)), rng.normal(size=(1000, 4))
    out = np.empty((1000, 3, 3))
    CK.rotations(a, b, out)
    assert same(out, quats_to_matrices(quat_multiply(a, b)))


@needs_c
def test_track_at_many_matches_numpy(monkeypatch: pytest.MonkeyPatch) -> None:
    rng = np.random.default_rng(21)
    tracks = [random_track(rng, m) for m in (2, 3, 50, 400)]
    queries = []
    for tr in tracks:
        span = tr.end - tr.start
        t = tr.start - 0.2 + rng.random(3000) * (span + 0.4)
        t[:5] = [tr.start, tr.end, tr.start - 0.1, tr.end + 0.1, tr.t[len(tr) // 2]]
        queries.append(t)
    got = [tr.at_many(t, 0.1) for tr, t in zip(tracks, queries, strict=True)]
    got1 = [tr.at_many(t[:1], 0.1) for tr, t in zip(tracks, queries, strict=True)]
    numpy_only(monkeypatch)
    for tr, t, (ok, T), (ok1, T1) in zip(tracks, queries, got, got1, strict=True):
        ok0, T0 = tr.at_many(t, 0.1)
        assert same(ok, ok0) and same(T, T0)
        assert same(ok1, ok0[:1]) and same(T1, T0[:1])  # one query alone: the same pose
        assert ok.any() and not ok.all()


def test_from_chunks_is_from_samples() -> None:
    rng = np.random.default_rng(2)
    samples = [
        PoseSample(float(s), "map", "", rng.normal(size=3), rng.normal(size=4))
        for s in rng.random(50)
    ]
    a = Track.from_samples(samples)
    chunks = [
        (
            np.array([s.stamp for s in part]),
            np.array([s.p for s in part]),
            np.array([s.q for s in part]),
        )
        for part in (samples[:7], samples[7:8], samples[8:])
    ]
    b = Track.from_chunks(chunks)
    assert same(a.t, b.t) and same(a.p, b.p) and same(a.q, b.q) and a.max_gap == b.max_gap


# -- batch decoding of TF and poses ----------------------------------------------------------
def tf_state(tf: TfBuffer) -> Any:
    return (
        list(tf.parent.items()),
        list(tf.counts.items()),
        [(k, v.tolist()) for k, v in tf.static.items()],
        [(k, v.t.tolist(), v.p.tolist(), v.q.tolist()) for k, v in tf.tracks.items()],
        tf.warnings,
        tf._bad_quats,
    )


def pose_state(pt: PoseTopic) -> Any:
    track = Track.from_chunks(pt.samples) if pt.samples else None
    arrays = None if track is None else (track.t.tolist(), track.p.tolist(), track.q.tolist())
    return arrays, pt.offsets, pt.frames, pt.child, pt.from_header, pt.bad


def reference_pass(src: Any, pose_topic: str | None) -> tuple[Any, Any]:
    """The TF and pose pass as it was: message by message, TfBuffer.add and PoseTopic.take."""
    tf = TfBuffer(src.tol)
    topics = [t.name for t in src._tf_topics()]
    static = {t for t in topics if t.endswith("tf_static")}
    pt = PoseTopic(pose_topic, src.topics[pose_topic].msgtype) if pose_topic else None
    for topic, log_ns, msg in src.backend.messages(
        [*topics, *([pose_topic] if pose_topic else [])]
    ):
        if pt is not None and topic == pose_topic:
            pt.take(log_ns, msg)
            continue
        for s, _ in transforms_from_tf(msg, log_ns):
            tf.add(s, topic in static)
    tf.finalize()
    return tf_state(tf), None if pt is None else pose_state(pt)


def batched_pass(path: Path, pose_topic: str | None) -> tuple[Any, Any]:
    with open_log(path) as src:
        pt = PoseTopic(pose_topic, src.topics[pose_topic].msgtype) if pose_topic else None
        tf = src._tf_buffer(pt)
        return tf_state(tf), None if pt is None else pose_state(pt)


def check_pass(path: Path, pose_topic: str | None) -> None:
    from gatsbi_cli.logs.mcap_chunks import McapCdrBackend

    with open_log(path) as src:
        assert isinstance(src.backend, McapCdrBackend)
        ref = reference_pass(src, pose_topic)
    assert batched_pass(path, pose_topic) == ref


def test_sample_log_tf_and_poses_batched_as_one_by_one() -> None:
    if not GIRDER.is_file():
        pytest.skip("sample_data/box_girder.mcap is missing")
    check_pass(GIRDER, "/pose")
    check_pass(GIRDER, None)


def odd_log(tmp_path: Path, conflict: bool) -> Path:
    """A ros2 MCAP with interleaved TF children, a zero quaternion, a zero header stamp, a
    message of two transforms, two frames of one length and (``conflict``) a second parent."""
    spec = LogSpec()
    T0 = 1_700_000_000.0
    for k in range(40):
        t = T0 + 0.05 * k
        ns = int(round(t * 1e9)) + 1000
        q = [0.0, 0.0, 0.0, 0.0] if k == 7 else quat_yaw(0.01 * k)
        stamp = 0.0 if k == 9 else t
        spec.add(
            "/tf",
            "tf2_msgs/msg/TFMessage",
            ns,
            lambda ts, s=stamp, q=q, k=k: tf_msg(
                ts, [transform_msg(ts, s, "map", "odom", [k, 0, 0], q)]
            ),
        )
        parent = "mapx" if conflict and k == 20 else "odom"
        spec.add(
            "/tf",
            "tf2_msgs/msg/TFMessage",
            ns + 1,
            lambda ts, t=t, k=k, pa=parent: tf_msg(
                ts, [transform_msg(ts, t, pa, "base", [0, k, 0], quat_yaw(-0.02 * k))]
            ),
        )
        spec.add(
            "/tf",
            "tf2_msgs/msg/TFMessage",
            ns + 2,
            lambda ts, t=t, k=k: tf_msg(
                ts, [transform_msg(ts, t, "base", "gimb", [0, 0, k], quat_yaw(0.03 * k))]
            ),
        )
        if k % 10 == 3:
            spec.add(
                "/tf",
                "tf2_msgs/msg/TFMessage",
                ns + 3,
                lambda ts, t=t: tf_msg(
                    ts,
                    [
                        transform_msg(ts, t, "gimb", "cam", [1, 0, 0], quat_yaw(0.1)),
                        transform_msg(ts, t, "gimb", "cam2", [2, 0, 0], quat_yaw(0.2)),
                    ],
                ),
            )
        spec.add(
            "/pose",
            "geometry_msgs/msg/PoseStamped",
            ns + 4,
            lambda ts, s=stamp, k=k, q=q: pose_msg(
                ts, s, "map" if k != 30 else "mapy", [k, 1, 2], q
            ),
        )
    spec.add(
        "/tf_static",
        "tf2_msgs/msg/TFMessage",
        int(T0 * 1e9),
        lambda ts: tf_msg(ts, [transform_msg(ts, T0, "base", "lidar", [0.1, 0, 0], quat_yaw(0.5))]),
    )
    pts = np.array([[1.0, 2.0, 3.0]], dtype=np.float32)
    spec.add(
        "/lidar/points",
        "sensor_msgs/msg/PointCloud2",
        int(T0 * 1e9) + 5,
        lambda ts: cloud_msg(ts, T0, "lidar", pts),
    )
    return write_log(spec, "ros2-mcap", tmp_path / ("c" if conflict else "a"))


@pytest.mark.parametrize("conflict", [False, True])
def test_odd_tf_logs_batched_as_one_by_one(tmp_path: Path, conflict: bool) -> None:
    path = odd_log(tmp_path, conflict)
    mcap = next(path.rglob("*.mcap")) if path.is_dir() else path
    check_pass(mcap, "/pose")
    check_pass(mcap, None)


def test_decode_rows_matches_the_decoders() -> None:
    if not GIRDER.is_file():
        pytest.skip("sample_data/box_girder.mcap is missing")
    with open_log(GIRDER) as src:
        raw = {"/tf": [], "/pose": []}
        for topic, _t, payload, _mt in src.backend.raw_messages(["/tf", "/pose"]):
            raw[topic].append(payload)
    for topic, mt, one in (
        ("/tf", "tf2_msgs/msg/TFMessage", cdr_fast.tf_message),
        ("/pose", cdr_fast.POSE_STAMPED, cdr_fast.pose_stamped),
    ):
        # a padded copy and a big-endian one too: those are decoded one by one
        extra = [bytes(raw[topic][0]) + b"\0\0", b"\0\0" + bytes(raw[topic][0])[2:]]
        payloads = [*raw[topic], *[memoryview(e) for e in extra]]
        rows = cdr_fast.decode_rows(mt, payloads)
        assert (rows.layout[: len(raw[topic])] >= 0).all() and rows.layout[-1] == -1
        for i, p in enumerate(payloads):
            msg = one(p)
            lay = int(rows.layout[i])
            if lay < 0:
                continue
            h = msg.transforms[0].header if topic == "/tf" else msg.header
            v = msg.transforms[0].transform if topic == "/tf" else msg.pose
            a, b = (v.translation, v.rotation) if topic == "/tf" else (v.position, v.orientation)
            assert (int(rows.sec[i]), int(rows.nanosec[i])) == (h.stamp.sec, h.stamp.nanosec)
            assert rows.names[lay][0] == h.frame_id
            assert rows.values[i].tolist() == [a.x, a.y, a.z, b.x, b.y, b.z, b.w]


# -- MCAP reading ----------------------------------------------------------------------------
def heap_messages(
    cm: Any, channel_ids: set[int], lo: int, hi: int
) -> Iterator[tuple[int, int, bytes]]:
    """ChunkedMcap.messages as it was (a heap of Python tuples)."""
    todo = [
        c
        for c in cm.chunks
        if c.message_end_time >= lo
        and c.message_start_time < hi
        and (not c.message_index_offsets or channel_ids & set(c.message_index_offsets))
    ]
    heap: list[Any] = []
    order = i = 0
    with open(cm.path, "rb") as fh:
        while i < len(todo) or heap:
            while i < len(todo) and (not heap or todo[i].message_start_time <= heap[0][0]):
                buf, (recs, times) = cm._chunk(fh, todo[i])
                i += 1
                for (cid, a, b), t in zip(recs.tolist(), times.tolist(), strict=True):
                    if cid in channel_ids and lo <= t < hi:
                        heapq.heappush(heap, (t, order, cid, bytes(buf[a:b])))
                        order += 1
            if not heap:
                break
            t, _o, cid, data = heapq.heappop(heap)
            yield cid, t, data


def test_chunk_merge_is_the_heap_order() -> None:
    if not GIRDER.is_file():
        pytest.skip("sample_data/box_girder.mcap is missing")
    with open_log(GIRDER) as src:
        cm = src.backend.chunked
        t0 = src.backend.start_ns
        for topics in (["/tf"], ["/pose", "/lidar/points"], list(src.topics)):
            ids = cm.channel_ids(topics)
            for lo, hi in ((-1, 1 << 64), (t0 + 2_000_000_000, t0 + 6_500_000_000)):
                got = [(c, t, bytes(d)) for c, t, d in cm.messages(ids, lo, hi)]
                assert got == list(heap_messages(cm, ids, lo, hi)) and got


def test_chunk_records_c_and_python(monkeypatch: pytest.MonkeyPatch) -> None:
    from gatsbi_cli.logs import mcap_chunks

    if not GIRDER.is_file():
        pytest.skip("sample_data/box_girder.mcap is missing")
    with open_log(GIRDER) as src:
        cm = src.backend.chunked
        with open(cm.path, "rb") as fh:
            bufs = [memoryview(cm._records(fh, c)) for c in cm.chunks]
    got = [mcap_chunks._walk(b) for b in bufs]
    cut = bufs[0][: len(bufs[0]) - 5]
    if CK is not None:
        with pytest.raises(mcap_chunks.McapChunkError, match="cut short"):
            mcap_chunks._walk(cut)
    numpy_only(monkeypatch)
    for b, (r, t) in zip(bufs, got, strict=True):
        r0, t0 = mcap_chunks._walk(b)
        assert same(r, r0) and same(t, t0) and r.shape[0] > 0
    with pytest.raises(mcap_chunks.McapChunkError, match="cut short"):
        mcap_chunks._walk(cut)


def test_summary_reader_is_the_librarys(tmp_path: Path) -> None:
    from mcap.reader import make_reader

    from gatsbi_cli.logs.mcap_chunks import read_summary

    if not GIRDER.is_file():
        pytest.skip("sample_data/box_girder.mcap is missing")
    got = read_summary(GIRDER)
    assert got is not None
    with open(GIRDER, "rb") as fh:
        reader = make_reader(fh)
        ref, profile = reader.get_summary(), reader.get_header().profile

    def d(x: Any) -> dict[str, Any]:
        return {k: getattr(x, k) for k in x.__dataclass_fields__}

    assert got[0] == profile
    s = got[1]
    assert {k: d(v) for k, v in ref.schemas.items()} == {k: vars(v) for k, v in s.schemas.items()}
    assert {k: d(v) for k, v in ref.channels.items()} == {k: vars(v) for k, v in s.channels.items()}
    assert [d(v) for v in ref.chunk_indexes] == [vars(v) for v in s.chunk_indexes]
    assert d(ref.statistics) == vars(s.statistics)
    # a damaged tail: not read here (the library, then the caller, say what is wrong)
    bad = tmp_path / "cut.mcap"
    bad.write_bytes(GIRDER.read_bytes()[:-30])
    assert read_summary(bad) is None


# -- the whole reading, C against NumPy ------------------------------------------------------
@needs_c
def test_scans_of_the_sample_log_c_and_numpy(monkeypatch: pytest.MonkeyPatch) -> None:
    if not GIRDER.is_file():
        pytest.skip("sample_data/box_girder.mcap is missing")

    def scans() -> list[Any]:
        with open_log(GIRDER) as src:
            out = [(s.stamp, s.points, s.origin, s.fields) for s in src.iter_scans()]
            return [out, src.last_stats.to_json() if src.last_stats else None]

    got = scans()
    numpy_only(monkeypatch)
    ref = scans()
    assert got[1] == ref[1] and got[1]["deskewed_scans"] > 0
    assert len(got[0]) == len(ref[0]) > 10
    for (s, p, o, f), (s0, p0, o0, f0) in zip(got[0], ref[0], strict=True):
        assert s == s0 and same(p, p0) and same(o, o0)
        assert f.keys() == f0.keys() and all(same(f[k], f0[k]) for k in f)


def test_npy_members_written_as_numpy_writes_them() -> None:
    import io

    from gatsbi_cli.sitemap import _write_npy

    rng = np.random.default_rng(4)
    arrays = [
        rng.integers(-(2**31), 2**31, size=(1000, 3), dtype=np.int32),
        rng.random(777).astype(np.float32),
        rng.random((5, 4)).astype(">f8"),
        np.zeros((0, 3), dtype=np.int32),
        np.array("{}"),
        np.arange(12, dtype=np.uint8).reshape(3, 4)[:, ::2],  # not contiguous
        np.asfortranarray(rng.random((3, 4))),
        np.array([True, False, True]),
    ]
    for arr in arrays:
        a, b = io.BytesIO(), io.BytesIO()
        _write_npy(a, arr)
        np.lib.format.write_array(b, arr, allow_pickle=False)
        assert a.getvalue() == b.getvalue()


@needs_c
def test_cloud_decoding_c_and_numpy(monkeypatch: pytest.MonkeyPatch) -> None:
    """Clouds of two layouts (float32 and float64 coordinates, fields of 1, 2, 4, 8 bytes, a
    3-count field, padding), little- and big-endian: the C decoding gives NumPy's arrays."""
    from gatsbi_cli.logs.pointcloud import PointField, decode_pointcloud2

    rng = np.random.default_rng(8)
    n = 500
    layouts = [
        (
            [
                ("x", 0, 7),
                ("y", 4, 7),
                ("z", 8, 7),
                ("i", 12, 7),
                ("ring", 16, 4),
                ("rgb", 18, 2, 3),
            ],
            24,
        ),
        ([("z", 0, 8), ("x", 8, 8), ("y", 16, 8), ("time", 24, 8), ("f", 32, 1)], 40),
    ]
    cases = []
    for fl, step in layouts:
        fields = [PointField(f[0], f[1], f[2], f[3] if len(f) > 3 else 1) for f in fl]
        data = rng.integers(0, 256, size=n * step, dtype=np.uint8)
        for f in fl:  # finite coordinates, some zero, some NaN
            if f[0] in "xyz":
                dt = np.float32 if f[2] == 7 else np.float64
                vals = rng.normal(size=n).astype(dt)
                vals[::17] = 0.0
                vals[5::29] = np.nan
                np.ndarray((n,), dtype=dt, buffer=data, offset=f[1], strides=(step,))[:] = vals
        data[3 * step : 4 * step] = 0  # one point exactly at the origin
        for big in (False, True):
            cases.append((fields, big, step, data.tobytes()))

    def decode_all() -> list[Cloud]:
        with np.errstate(all="ignore"):
            return [decode_pointcloud2(1, n, f, big, st, n * st, b) for f, big, st, b in cases]

    got = decode_all()
    numpy_only(monkeypatch)
    ref = decode_all()
    for c, r, (_, big, _, _) in zip(got, ref, cases, strict=True):
        assert same(c.xyz, r.xyz) and c.raw_points == r.raw_points == n
        assert c.fields.keys() == r.fields.keys()
        assert all(same(c.fields[k], r.fields[k]) for k in c.fields)
        if not big:
            assert 0 < c.xyz.shape[0] < n

"""PointCloud2 layouts built by hand: every datatype, byte orders, padding, organized clouds."""

from __future__ import annotations

import struct

import numpy as np
import pytest

from gatsbi_cli.errors import LogError
from gatsbi_cli.logs import PointField, decode_pointcloud2
from gatsbi_cli.logs.pointcloud import DATATYPES

RNG = np.random.default_rng(7)


def pack(
    rows: list[tuple[float, ...]], layout: list[tuple[str, int, int]], step: int, big: bool
) -> bytes:
    """Pack points one by one with ``struct`` (the independent reference encoder)."""
    codes = {1: "b", 2: "B", 3: "h", 4: "H", 5: "i", 6: "I", 7: "f", 8: "d"}
    order = ">" if big else "<"
    out = bytearray()
    for row in rows:
        buf = bytearray(b"\xab" * step)  # junk in the gaps
        for value, (_name, off, dt) in zip(row, layout, strict=True):
            struct.pack_into(order + codes[dt], buf, off, value)
        out += buf
    return bytes(out)


@pytest.mark.parametrize("big", [False, True])
def test_every_datatype_both_byte_orders(big: bool) -> None:
    layout = [("x", 0, 8), ("y", 8, 7), ("z", 12, 5)]  # float64, float32, int32 coordinates
    extra = [
        ("i8", 16, 1),
        ("u8", 17, 2),
        ("i16", 18, 3),
        ("u16", 20, 4),
        ("i32", 24, 5),
        ("u32", 28, 6),
    ]
    layout += extra
    rows = [
        (1.5, -2.25, 7, -5, 250, -30000, 65000, -2_000_000_000, 4_000_000_000),
        (1e10, 3.0, -9, 127, 0, 32767, 1, 5, 7),
        (-0.125, 0.5, 0, -128, 255, -32768, 0, 2_147_483_647, 0),
    ]
    data = pack(rows, layout, 36, big)
    fields = [PointField(n, o, d) for n, o, d in layout]
    cloud = decode_pointcloud2(1, 3, fields, big, 36, 36 * 3, data)
    np.testing.assert_array_equal(cloud.xyz, np.array([r[:3] for r in rows], dtype=np.float64))
    assert cloud.xyz.dtype == np.float64
    for k, (name, _o, dt) in enumerate(extra):
        col = cloud.fields[name]
        assert col.dtype == np.dtype(DATATYPES[dt])  # native order, the declared kind
        np.testing.assert_array_equal(col, [r[3 + k] for r in rows])


def test_organized_with_nan_rows_and_row_padding() -> None:
    h, w, step, pad = 4, 5, 16, 12
    xyz = RNG.uniform(-50, 50, size=(h, w, 3)).astype(np.float32)
    xyz[1, :, :] = np.nan  # a whole row without returns
    xyz[2, 3, 2] = np.inf
    xyz[3, 0, :] = 0.0  # "no return" written as the origin
    inten = np.arange(h * w, dtype=np.float32).reshape(h, w)
    data = bytearray()
    for r in range(h):
        for c in range(w):
            data += struct.pack("<fff f", *xyz[r, c], inten[r, c])
        data += b"\x00" * pad
    fields = [
        PointField("x", 0, 7),
        PointField("y", 4, 7),
        PointField("z", 8, 7),
        PointField("intensity", 12, 7),
    ]
    cloud = decode_pointcloud2(h, w, fields, False, step, w * step + pad, bytes(data))
    keep = np.isfinite(xyz).all(axis=2) & (xyz != 0).any(axis=2)
    assert cloud.raw_points == h * w
    assert cloud.xyz.shape == (int(keep.sum()), 3) == (h * w - w - 2, 3)
    np.testing.assert_array_equal(cloud.xyz, xyz[keep].astype(np.float64))
    np.testing.assert_array_equal(cloud.fields["intensity"], inten[keep])


def test_last_row_without_padding_and_count_gt_one() -> None:
    # some drivers omit the padding after the final row; count > 1 fields become (N, count)
    h, w, step, pad = 2, 2, 20, 4
    rows = [
        (1.0, 2.0, 3.0, 7, 8),
        (4.0, 5.0, 6.0, 9, 10),
        (7.0, 8.0, 9.0, 11, 12),
        (1.0, 1.0, 1.0, 13, 14),
    ]
    data = bytearray()
    for r in range(h):
        for c in range(w):
            data += struct.pack("<fffII", *rows[r * w + c])
        if r < h - 1:
            data += b"\xff" * pad
    fields = [
        PointField("x", 0, 7),
        PointField("y", 4, 7),
        PointField("z", 8, 7),
        PointField("rgb2", 12, 6, 2),
    ]
    cloud = decode_pointcloud2(h, w, fields, False, step, w * step + pad, bytes(data))
    np.testing.assert_array_equal(cloud.fields["rgb2"], [[r[3], r[4]] for r in rows])
    np.testing.assert_array_equal(cloud.xyz, [r[:3] for r in rows])


def test_zero_points() -> None:
    fields = [
        PointField("x", 0, 7),
        PointField("y", 4, 7),
        PointField("z", 8, 7),
        PointField("ring", 12, 4),
    ]
    cloud = decode_pointcloud2(1, 0, fields, False, 16, 0, b"")
    assert cloud.xyz.shape == (0, 3) and cloud.fields["ring"].shape == (0,)
    assert cloud.fields["ring"].dtype == np.uint16


def test_errors() -> None:
    xyz = [PointField("x", 0, 7), PointField("y", 4, 7), PointField("z", 8, 7)]
    with pytest.raises(
        LogError, match=r"has 24 bytes; 1x3 points .* need 36 \(truncated message\?\)"
    ):
        decode_pointcloud2(1, 3, xyz, False, 12, 36, b"\0" * 24)
    with pytest.raises(LogError, match=r"field 'z' at offset 8 .* does not fit in point_step 10"):
        decode_pointcloud2(1, 1, xyz, False, 10, 10, b"\0" * 10)
    with pytest.raises(
        LogError, match=r"field 'y' has datatype 9; expected 1 \(INT8\) \.\. 8 \(FLOAT64\)"
    ):
        decode_pointcloud2(1, 1, [xyz[0], PointField("y", 4, 9), xyz[2]], False, 12, 12, b"\0" * 12)
    with pytest.raises(LogError, match=r"has no z field; fields: \['x', 'y'\]"):
        decode_pointcloud2(1, 1, xyz[:2], False, 12, 12, b"\0" * 12, frame_id="lidar")
    with pytest.raises(LogError, match=r"row_step 20 is smaller than width 2 x point_step 12"):
        decode_pointcloud2(2, 2, xyz, False, 12, 20, b"\0" * 48)
    with pytest.raises(LogError, match=r"field 'x' appears twice"):
        decode_pointcloud2(1, 1, [*xyz, PointField("x", 0, 7)], False, 12, 12, b"\0" * 12)


def test_decoding_is_vectorized_on_a_large_cloud() -> None:
    # 1.3 M points decode in under 0.5 s of CPU (about 0.1 s here): no Python loop per point
    import time

    n = 1_300_000
    arr = np.zeros(
        n, dtype=[("x", "<f4"), ("y", "<f4"), ("z", "<f4"), ("pad", "<f4"), ("t", "<f8")]
    )
    arr["x"] = RNG.uniform(1, 100, n)
    fields = [
        PointField("x", 0, 7),
        PointField("y", 4, 7),
        PointField("z", 8, 7),
        PointField("t", 16, 8),
    ]
    data = arr.tobytes()
    t0 = time.process_time()  # CPU time: insensitive to other processes on a busy machine
    cloud = decode_pointcloud2(1, n, fields, False, 24, 24 * n, data)
    assert time.process_time() - t0 < 0.5
    assert cloud.xyz.shape == (n, 3)

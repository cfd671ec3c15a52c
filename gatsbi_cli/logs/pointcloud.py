"""Vectorized ``sensor_msgs/PointCloud2`` decoding (no Python loop per point).

The raw buffer is viewed through one numpy structured dtype built from the message's fields
(offsets with gaps, ``itemsize = point_step``, any byte order), with row strides of
``row_step`` so padded and organized (``height > 1``) clouds need no copy until the final
mask. Invalid returns (any non-finite coordinate, or exactly ``(0, 0, 0)``) are removed with
one boolean mask applied to xyz and to every other field.
"""

from __future__ import annotations

import sys
from collections.abc import Sequence
from dataclasses import dataclass, field
from types import ModuleType
from typing import Any, Protocol

import numpy as np
from numpy.typing import NDArray

from gatsbi_cli.ckernels import c_extension
from gatsbi_cli.errors import LogError

# sensor_msgs/PointField datatype constants -> numpy type characters (byte order added later).
DATATYPES: dict[int, str] = {1: "i1", 2: "u1", 3: "i2", 4: "u2", 5: "i4", 6: "u4", 7: "f4", 8: "f8"}
DATATYPE_NAMES: dict[int, str] = {
    1: "INT8",
    2: "UINT8",
    3: "INT16",
    4: "UINT16",
    5: "INT32",
    6: "UINT32",
    7: "FLOAT32",
    8: "FLOAT64",
}


@dataclass(frozen=True)
class PointField:
    """One ``sensor_msgs/PointField``: ``datatype`` is the ROS constant 1 (INT8) .. 8 (FLOAT64)."""

    name: str
    offset: int
    datatype: int
    count: int = 1


class FieldLike(Protocol):
    """A ``sensor_msgs/PointField`` as any reader gives it (rosbags, mcap decoders, PointField)."""

    @property
    def name(self) -> str:
        """Field name."""
        ...

    @property
    def offset(self) -> int:
        """Byte offset in the point."""
        ...

    @property
    def datatype(self) -> int:
        """ROS datatype constant 1 (INT8) .. 8 (FLOAT64)."""
        ...

    @property
    def count(self) -> int:
        """Values per point."""
        ...


#: A PointCloud2 ``data`` payload: bytes, or the uint8 array rosbags decodes it to.
Payload = bytes | bytearray | memoryview | NDArray[np.uint8]

#: One per-point column of a cloud (numeric, native byte order).
Column = NDArray[np.generic]


@dataclass
class Cloud:
    """A decoded cloud in its sensor frame.

    ``xyz``: (N, 3) float64 valid points; ``fields``: name -> (N,) or (N, count) array in native
    byte order, same mask as ``xyz``; ``raw_points``: height * width before removing invalid ones.
    """

    stamp: float
    frame_id: str
    xyz: NDArray[np.float64]
    fields: dict[str, Column] = field(default_factory=dict)
    raw_points: int = 0


def describe_fields(fields: Sequence[FieldLike]) -> list[dict[str, str | int]]:
    """PointField-like objects -> ``[{name, offset, datatype: 'FLOAT32', count}]`` for ``gatsbi info``."""
    return [
        {
            "name": str(f.name),
            "offset": int(f.offset),
            "datatype": DATATYPE_NAMES.get(int(f.datatype), f"unknown({int(f.datatype)})"),
            "count": int(f.count),
        }
        for f in fields
    ]


def cloud_dtype(
    fields: Sequence[FieldLike], point_step: int, is_bigendian: bool
) -> np.dtype[np.void]:
    """Structured dtype of one point: each field at its offset, ``itemsize == point_step``.

    ``count == 0`` fields are ignored (they carry no data); ``count > 1`` become sub-arrays.
    """
    try:
        key = (
            tuple((str(f.name), int(f.offset), int(f.datatype), int(f.count)) for f in fields),
            int(point_step),
            bool(is_bigendian),
        )
    except (TypeError, ValueError):  # let the field by field checks say what is wrong
        return _cloud_dtype(fields, point_step, is_bigendian)
    hit = _DTYPES.get(key)
    if hit is not None:
        return hit
    dt = _cloud_dtype(fields, point_step, is_bigendian)
    if len(_DTYPES) < 64:  # a log has one layout per cloud topic, or a few
        _DTYPES[key] = dt
    return dt


#: cloud_dtype's answers, by layout (a recording repeats one layout in every message).
_DTYPES: dict[tuple[Any, ...], np.dtype[np.void]] = {}


def _cloud_dtype(
    fields: Sequence[FieldLike], point_step: int, is_bigendian: bool
) -> np.dtype[np.void]:
    order = ">" if is_bigendian else "<"
    names: list[str] = []
    formats: list[Any] = []
    offsets: list[int] = []
    for f in fields:
        name, offset, datatype, count = str(f.name), int(f.offset), int(f.datatype), int(f.count)
        if count == 0 or not name:
            continue
        if datatype not in DATATYPES:
            raise LogError(
                f"PointCloud2 field {name!r} has datatype {datatype!r}; expected 1 (INT8) .. 8 (FLOAT64)"
            )
        if name in names:
            raise LogError(f"PointCloud2 field {name!r} appears twice in the field list")
        base = np.dtype(order + DATATYPES[datatype])
        size = base.itemsize * count
        if offset < 0 or offset + size > point_step:
            raise LogError(
                f"PointCloud2 field {name!r} at offset {offset} ({count} x {base.itemsize} bytes) "
                f"does not fit in point_step {point_step}"
            )
        names.append(name)
        formats.append(base if count == 1 else (base, (count,)))
        offsets.append(offset)
    return np.dtype(
        {"names": names, "formats": formats, "offsets": offsets, "itemsize": int(point_step)}
    )


def structured_points(
    height: int,
    width: int,
    fields: Sequence[FieldLike],
    is_bigendian: bool,
    point_step: int,
    row_step: int,
    data: Payload,
) -> NDArray[np.void]:
    """All ``height * width`` points as a flat structured array (a view where possible)."""
    height, width, point_step, row_step = int(height), int(width), int(point_step), int(row_step)
    dtype = cloud_dtype(fields, point_step, bool(is_bigendian))
    buf = data if isinstance(data, np.ndarray) else np.frombuffer(data, dtype=np.uint8)
    buf = buf.reshape(-1).view(np.uint8)
    if height * width == 0:
        return np.zeros(0, dtype=dtype)
    if point_step <= 0:
        raise LogError(f"PointCloud2 point_step {point_step!r} must be positive")
    if height > 1 and row_step < width * point_step:
        raise LogError(
            f"PointCloud2 row_step {row_step} is smaller than width {width} x point_step {point_step}"
        )
    stride = row_step if height > 1 else width * point_step
    need = stride * (height - 1) + width * point_step
    if buf.size < need:
        raise LogError(
            f"PointCloud2 data has {buf.size} bytes; {height}x{width} points with point_step "
            f"{point_step} and row_step {row_step} need {need} (truncated message?)"
        )
    if not buf.flags.c_contiguous:
        buf = np.ascontiguousarray(buf)
    grid: NDArray[np.void] = np.ndarray(
        shape=(height, width), dtype=dtype, buffer=buf, offset=0, strides=(stride, point_step)
    )
    return grid.reshape(-1)


def decode_pointcloud2(
    height: int,
    width: int,
    fields: Sequence[FieldLike],
    is_bigendian: bool,
    point_step: int,
    row_step: int,
    data: Payload,
    stamp: float = 0.0,
    frame_id: str = "",
) -> Cloud:
    """Decode a PointCloud2 payload into a :class:`Cloud` with invalid returns removed.

    Needs float or integer ``x``, ``y``, ``z`` fields with count 1; every other field is kept
    under its own name. One mask (finite xyz and not exactly the origin) filters all arrays.
    """
    pts = structured_points(height, width, fields, is_bigendian, point_step, row_step, data)
    names = pts.dtype.names or ()
    missing = [a for a in ("x", "y", "z") if a not in names]
    if missing:
        raise LogError(
            f"PointCloud2 in frame {frame_id!r} has no {'/'.join(missing)} field; fields: {list(names)}"
        )
    for a in ("x", "y", "z"):
        if pts.dtype.fields is not None and pts.dtype.fields[a][0].shape != ():
            raise LogError(f"PointCloud2 field {a!r} has count > 1; expected one value per point")
    ck = c_extension("logs._clogs")
    got = _decode_c(pts, ck) if ck is not None else None
    if got is not None:
        xyz, out = got
    else:
        xyz = np.empty((pts.shape[0], 3), dtype=np.float64)
        xyz[:, 0] = pts["x"]
        xyz[:, 1] = pts["y"]
        xyz[:, 2] = pts["z"]
        xyz, valid = valid_points(xyz, ck)
        out = {}
        for name in names:
            if name in ("x", "y", "z"):
                continue
            col = pts[name][valid]
            out[name] = col.astype(col.dtype.newbyteorder("="), copy=False)
    return Cloud(
        stamp=stamp,
        frame_id=frame_id,
        xyz=xyz,
        fields=out,
        raw_points=int(pts.shape[0]),
    )


_LITTLE_FLOATS = (np.dtype("<f4"), np.dtype("<f8"))


def _decode_c(
    pts: NDArray[np.void], ck: ModuleType
) -> tuple[NDArray[np.float64], dict[str, Column]] | None:
    """decode_pointcloud2's xyz and fields in C (little-endian float coordinates on a
    little-endian machine, the points one block); None: the NumPy code decodes them."""
    fields = pts.dtype.fields
    if fields is None or sys.byteorder != "little" or not pts.flags.c_contiguous:
        return None
    if any(fields[a][0] not in _LITTLE_FLOATS for a in ("x", "y", "z")):
        return None
    n, step = pts.shape[0], pts.dtype.itemsize
    raw = pts.view(np.uint8).reshape(-1) if n else np.zeros(0, dtype=np.uint8)
    xyz = np.empty((n, 3), dtype=np.float64)
    mask = np.empty(n, dtype=np.bool_)
    offs = (fields["x"][1], fields["y"][1], fields["z"][1])
    sizes = (fields["x"][0].itemsize, fields["y"][0].itemsize, fields["z"][0].itemsize)
    k = ck.cloud_points(raw, step, offs, sizes, xyz, mask)
    out: dict[str, Column] = {}
    for name in pts.dtype.names or ():
        if name in ("x", "y", "z"):
            continue
        dt, off = fields[name][0], fields[name][1]
        buf = np.empty(k * dt.itemsize, dtype=np.uint8)
        ck.cloud_field(raw, step, off, dt.itemsize, mask, buf)
        col = buf.view(dt.base).reshape(k, *dt.shape)
        out[name] = col.astype(col.dtype.newbyteorder("="), copy=False)
    return xyz[:k], out


def valid_points(
    xyz: NDArray[np.float64], ck: ModuleType | None = None
) -> tuple[NDArray[np.float64], NDArray[np.bool_]]:
    """(the valid rows of ``xyz (N, 3)``, the mask (N,)): finite and not exactly the origin;
    in C when ``ck`` (the ``logs._clogs`` extension) is given."""
    if ck is not None:
        out = np.empty_like(xyz)
        mask = np.empty(xyz.shape[0], dtype=np.bool_)
        k = ck.valid_xyz(xyz, out, mask)
        return out[:k], mask
    valid = np.isfinite(xyz).all(axis=1) & (xyz != 0.0).any(axis=1)
    return xyz[valid], valid


POINT_TIME_FIELDS = ("time", "t", "timestamp", "time_stamp", "offset_time", "time_offset")
POINT_TIME_SPAN_S = 1.0  # per-point times farther than this from the scan stamp are not trusted


def point_times(cloud: Cloud, stamp: float) -> tuple[NDArray[np.float64] | None, str | None, str]:
    """Absolute per-point times (N,) seconds from a time field, with the field name, or a problem.

    Recognised: ``time_sec`` + ``time_nsec`` (absolute); ``time``/``t``/``timestamp``/
    ``time_stamp``/``offset_time``/``time_offset``: floats are seconds, integers nanoseconds,
    taken as absolute when above 1e6 s (1e15 ns), else relative to the scan stamp. Times that
    land farther than 1 s from the stamp are not used (the problem text says so).
    """
    f = cloud.fields
    name: str | None = None
    if "time_sec" in f and "time_nsec" in f:
        name = "time_sec+time_nsec"
        t = f["time_sec"].astype(np.float64) + f["time_nsec"].astype(np.float64) * 1e-9
    else:
        name = next((n for n in POINT_TIME_FIELDS if n in f and f[n].ndim == 1), None)
        if name is None:
            return None, None, ""
        col = f[name]
        ck = c_extension("logs._clogs")
        if ck is not None and col.dtype in (np.float32, np.float64) and col.size:
            t = np.empty(col.shape[0], dtype=np.float64)
            if ck.float_times(np.ascontiguousarray(col), float(stamp), POINT_TIME_SPAN_S, t):
                return t, name, ""
            return None, None, _far_times(name)
        if col.dtype.kind == "f":
            t = col.astype(np.float64)
            # nanmax(|t|) > 1e6, without nanmax's copies (NaN compares False either way)
            absolute = bool((np.abs(t) > 1e6).any())
        else:
            t = col.astype(np.float64) * 1e-9
            absolute = bool(np.abs(col.astype(np.float64)).max() > 1e15) if t.size else False
        if not absolute:
            t = stamp + t
    # not finite, or farther than the span from the stamp (a NaN distance is not within it)
    if not (np.abs(t - stamp) <= POINT_TIME_SPAN_S).all():
        return None, None, _far_times(name)
    return t, name, ""


def _far_times(name: str) -> str:
    return (
        f"per-point time field {name!r} ignored: its times are not within "
        f"{POINT_TIME_SPAN_S} s of the scan stamps (unknown unit?); scans placed per scan"
    )

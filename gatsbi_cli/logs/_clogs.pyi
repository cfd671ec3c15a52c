# Types of the C extension built from _clogs.c (the log-reading kernels; see placement.py,
# pointcloud.py, poses.py and mcap_chunks.py, whose NumPy code is the reference).
from typing import Any

def time_bins(times: Any, tmin: float, step: float, inv: Any, uniq: Any) -> int: ...
def place_points(xyz: Any, inv: Any, T: Any, out: Any) -> None: ...
def valid_xyz(xyz: Any, out: Any, mask: Any) -> int: ...
def float_times(col: Any, stamp: float, span: float, out: Any) -> int: ...
def mcap_records(buf: Any, recs: Any, times: Any) -> int: ...
def track_prep(
    tq: Any,
    t: Any,
    p: Any,
    rv: Any,
    lo: float,
    hi: float,
    start: float,
    end: float,
    max_gap: float,
    ok: Any,
    rows: Any,
    i: Any,
    a: Any,
    pos: Any,
    v: Any,
    angle: Any,
) -> int: ...
def track_finish(
    rows: Any,
    i: Any,
    pos: Any,
    v: Any,
    angle: Any,
    sin: Any,
    cos: Any,
    angle4: Any,
    q: Any,
    T: Any,
) -> None: ...
def rotations(a: Any, b: Any, out: Any) -> None: ...
def cloud_points(
    raw: Any,
    step: int,
    offsets: tuple[int, int, int],
    sizes: tuple[int, int, int],
    xyz: Any,
    mask: Any,
) -> int: ...
def cloud_field(raw: Any, step: int, offset: int, size: int, mask: Any, out: Any) -> None: ...

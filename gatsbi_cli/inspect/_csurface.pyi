# Types of the C extension built from _csurface.c (the surface model's lines of sight and
# viewpoint search; the Python wrappers with the numba twins' signatures are in _surface_c.py).
from typing import Any

GRACE: int
MAX_THREADS: int

def segment_clear(
    passable: Any, a0: float, a1: float, a2: float, b0: float, b1: float, b2: float
) -> bool: ...
def visible_from(
    passable: Any,
    fc: Any,
    fdir: Any,
    nrm: Any,
    cell_ptr: Any,
    cell_faces: Any,
    cell_shape: Any,
    cell_size: float,
    p: Any,
    near: float,
    far: float,
    cos_max: float,
) -> tuple[bytearray, bytearray]: ...
def visibility_lists(
    passable: Any,
    fc: Any,
    fdir: Any,
    nrm: Any,
    cell_ptr: Any,
    cell_faces: Any,
    cell_shape: Any,
    cell_size: float,
    pos: Any,
    near: float,
    far: float,
    cos_max: float,
    ptr: Any,
    threads: int,
) -> tuple[bytearray, bytearray]: ...
def find_spots(
    passable: Any,
    spot_ok: Any,
    fc: Any,
    fdir: Any,
    nrm: Any,
    todo: Any,
    offs: Any,
    near: float,
    far: float,
    cos_max: float,
    sin_lo: float,
    sin_hi: float,
    max_sight: int,
    found: Any,
    spot: Any,
    threads: int,
) -> None: ...
def free_candidates(
    free: Any,
    origin_key: Any,
    res: float,
    pts: Any,
    nrm: Any,
    offs: Any,
    cursor: Any,
    near: float,
    far: float,
    cos_max: float,
    kmax: int,
    cnt: Any,
    cur: Any,
) -> bytearray: ...

# Types of the C extension built from _cgrid.c (the occupancy grid's kernels).
from typing import Any

DONE: int
NEED_SPACE: int
BITS_ROW: int

def integrate_scan(
    points: Any,
    origin: Any,
    res: float,
    maxrange: float,
    minrange: float,
    hit: float,
    miss: float,
    cmin: float,
    cmax: float,
    scan: int,
    part: int,
    resume: Any,
    htab: Any,
    bkeys: Any,
    lo: Any,
    bits: Any,
    tags: Any,
    nb: Any,
    counts: Any,
) -> int: ...
def rehash(htab: Any, bkeys: Any, nb: int) -> None: ...
def lookup(keys: Any, htab: Any, bkeys: Any, lo: Any, out: Any) -> None: ...
def count_known(lo: Any, nb: int, out: Any) -> None: ...
def export_known(
    lo: Any, bkeys: Any, order: Any, starts: Any, keys_out: Any, vals_out: Any
) -> None: ...
def parse_bt(data: Any, keys: Any, depth: Any, code: Any) -> tuple[int, int, int]: ...
def parse_ot(data: Any, extra: int, keys: Any, depth: Any, value: Any) -> tuple[int, int, int]: ...

# Types of the C extension built from _ccover.c (the set cover; see inspect/cover_kernels.py).
from typing import Any

def photo_lists(
    ptr: Any, face: Any, dirs: Any, axes: Any, tan_h: float, tan_v: float, pptr: Any
) -> bytes: ...
def greedy_sets(
    pptr: Any, pface: Any, weight: Any, covered: Any, min_gain: float, max_photos: int, out: Any
) -> int: ...
def alternatives(
    pptr: Any,
    pface: Any,
    weight: Any,
    cnt: Any,
    chosen: Any,
    nb_ptr: Any,
    nb_idx: Any,
    pos: Any,
    n_o: int,
    share: float,
    out: Any,
) -> None: ...

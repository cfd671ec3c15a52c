# Types of the C extension built from _cmotion.c (the safe grid's kernels; see motion/kernels.py).
from typing import Any

def sq_edt_inplace(out: Any, threads: int = 1) -> None: ...
def mark_sites(obst: Any, out: Any) -> None: ...
def node_codes(d2: Any, thr2: float, sure2: float, out: Any) -> None: ...
def label_graph(
    code: Any,
    d2a: Any,
    d2b: Any,
    twice_req: Any,
    nx: int,
    ny: int,
    nz: int,
    offsets: Any,
    lengths: Any,
    labels: Any,
) -> None: ...
def flood_meet(
    code: Any,
    d2a: Any,
    d2b: Any,
    twice_req: Any,
    nx: int,
    ny: int,
    nz: int,
    seeds_a: Any,
    seeds_b: Any,
    offsets: Any,
    lengths: Any,
    limit: int,
) -> int: ...
def astar(
    code: Any,
    d2a: Any,
    d2b: Any,
    twice_req: Any,
    nx: int,
    ny: int,
    nz: int,
    src: Any,
    src_g: Any,
    goal: Any,
    goal_cost: Any,
    target: Any,
    g: Any,
    parent: Any,
    stamp: Any,
    sid: int,
    max_expand: int,
    offsets: Any,
    lengths: Any,
    weight: float,
    goal_reach: float,
) -> tuple[int, int, float]: ...

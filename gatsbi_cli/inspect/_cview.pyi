# Types of the C extension built from _cview.c (the viewpoint search; see inspect/view_kernels.py).
from typing import Any

def dilate(obstacle: Any, free: Any, struct: Any, out: Any) -> None: ...
def search_clusters(
    shape: tuple[int, int, int],
    passable: Any,
    vp_stage: Any,
    face_vox: Any,
    face_ptr: Any,
    tab_off: Any,
    tab_dir: Any,
    row_order: Any,
    reach: Any,
    n_vis: Any,
    n_los: Any,
) -> tuple[bytes, bytes, bytes, bytes]: ...
def farthest_points(pos: Any, starts: Any, k: int, out: Any) -> int: ...

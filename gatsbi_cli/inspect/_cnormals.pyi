# Types of the C extension built from _cnormals.c (face normals; see inspect/normal_kernels.py).
from typing import Any

def set_dsyevd(capsule: Any) -> None: ...
def smooth_normals(
    has_face: Any, fvox: Any, fdir: Any, w: int, planar_ratio: float, out: Any
) -> None: ...

"""The covering model's set-cover kernels in use: the C extension (``inspect._ccover``) where the
install built it, else their numba twins (``inspect._cover_kernels``), chosen by
:func:`gatsbi_cli.ckernels.c_extension`. Same arguments, same results, bit for bit
(``tests/inspect/test_ccover.py``).

Photos are (position, orientation) pairs: photo ``i * O + o`` is position ``i`` of a visibility
list with orientation ``o``.
"""

from __future__ import annotations

from types import ModuleType

import numpy as np
from numpy.typing import NDArray

from gatsbi_cli.ckernels import c_extension


def _c() -> ModuleType | None:
    return c_extension("inspect._ccover")


def photo_lists(
    ptr: NDArray[np.int64],
    face: NDArray[np.int64],
    dirs: NDArray[np.float32],
    axes: NDArray[np.float64],
    tan_h: float,
    tan_v: float,
) -> tuple[NDArray[np.int64], NDArray[np.int64]]:
    """Faces in the frustum of every photo: CSR ``pptr (P*O+1,)``, ``pface (K,)`` (see
    ``_cover_kernels.photo_lists``)."""
    c = _c()
    if c is None:
        from gatsbi_cli.inspect import _cover_kernels

        return _cover_kernels.photo_lists(ptr, face, dirs, axes, tan_h, tan_v)
    q = np.ascontiguousarray
    pptr = np.empty((len(ptr) - 1) * len(axes) + 1, dtype=np.int64)
    raw = c.photo_lists(
        q(ptr, dtype=np.int64), q(face, dtype=np.int64), q(dirs, dtype=np.float32).reshape(-1, 3),
        q(axes, dtype=np.float64).reshape(-1, 3, 3), float(tan_h), float(tan_v), pptr,
    )  # fmt: skip
    return pptr, np.frombuffer(raw, dtype=np.int64).copy()


def greedy_sets(
    pptr: NDArray[np.int64],
    pface: NDArray[np.int64],
    weight: NDArray[np.float64],
    covered: NDArray[np.bool_],
    min_gain: float,
    max_photos: int,
) -> NDArray[np.int64]:
    """Greedy weighted set cover over the photo lists; ``covered (F,)`` bool updated in place;
    the photo indices (see ``_cover_kernels.greedy_sets``)."""
    c = _c()
    if c is None:
        from gatsbi_cli.inspect import _cover_kernels

        return _cover_kernels.greedy_sets(pptr, pface, weight, covered, min_gain, max_photos)
    if covered.dtype != np.bool_ or not covered.flags.c_contiguous:
        raise TypeError("covered must be a C-contiguous bool array (it is updated in place)")
    out = np.empty(int(max_photos), dtype=np.int64)
    n = c.greedy_sets(
        np.ascontiguousarray(pptr, dtype=np.int64), np.ascontiguousarray(pface, dtype=np.int64),
        np.ascontiguousarray(weight, dtype=np.float64), covered, float(min_gain),
        int(max_photos), out,
    )  # fmt: skip
    return out[:n].copy()


def alternatives(
    pptr: NDArray[np.int64],
    pface: NDArray[np.int64],
    weight: NDArray[np.float64],
    cnt: NDArray[np.int64],
    chosen: NDArray[np.int64],
    nb_ptr: NDArray[np.int64],
    nb_idx: NDArray[np.int64],
    pos: NDArray[np.float64],
    n_o: int,
    share: float,
    kmax: int,
) -> NDArray[np.int64]:
    """Per chosen photo, up to ``kmax`` photos of nearby positions that see ``share`` of what
    only it covers: ``(C, kmax)``, -1 where none (see ``_cover_kernels.alternatives``)."""
    c = _c()
    if c is None:
        from gatsbi_cli.inspect import _cover_kernels

        return _cover_kernels.alternatives(
            pptr, pface, weight, cnt, chosen, nb_ptr, nb_idx, pos, n_o, share, kmax
        )
    q = np.ascontiguousarray
    out = np.empty((len(chosen), int(kmax)), dtype=np.int64)
    c.alternatives(
        q(pptr, dtype=np.int64), q(pface, dtype=np.int64), q(weight, dtype=np.float64),
        q(cnt, dtype=np.int64), q(chosen, dtype=np.int64), q(nb_ptr, dtype=np.int64),
        q(nb_idx, dtype=np.int64), q(pos, dtype=np.float64).reshape(-1, 3), int(n_o),
        float(share), out,
    )  # fmt: skip
    return out

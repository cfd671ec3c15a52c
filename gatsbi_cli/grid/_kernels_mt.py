"""Two-thread variant of the occupancy kernels (imported only for ``OccupancyGrid(threads=2)``).

The grid is split into two stores that own alternate blocks (block parity ``(bx + by + bz) & 1``,
a 3-D checkerboard of 16^3 blocks, so a ray alternates owners every block or so). Each thread
runs ``_kernels.integrate_scan`` over every ray of the scan with the exact single-thread
arithmetic but updates (and creates) only the blocks of its part, so the threads share nothing
mutable and every voxel sees exactly the updates the single-thread kernel gives it: the result
is bit-identical, the traversal is done twice and the updates are split.
"""

from __future__ import annotations

import numpy as np
from numba import njit, prange

from gatsbi_cli.grid._kernels import integrate_scan
from gatsbi_cli.numba_layer import prefer_quiet_layer

prefer_quiet_layer()  # before the first parallel call: no TBB warning on stderr


@njit(cache=True, parallel=True)
def integrate_two(
    points, origin, res, maxrange, minrange, hit, miss, cmin, cmax, scan, store0, store1
):  # type: ignore[no-untyped-def]
    """Both parts of one scan at once, one per thread; ``store0``/``store1`` are the
    ``(resume, htab, bkeys, lo, bits, tags, nb, counts)`` of each part. Returns the two
    statuses ``(2,) int64``."""
    status = np.zeros(2, dtype=np.int64)
    for t in prange(2):
        st = store0 if t == 0 else store1
        status[t] = integrate_scan(
            points, origin, res, maxrange, minrange, hit, miss, cmin, cmax, scan, np.int64(t),
            st[0], st[1], st[2], st[3], st[4], st[5], st[6], st[7],
        )  # fmt: skip
    return status

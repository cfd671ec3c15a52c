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


@njit(cache=True, parallel=True)
def integrate_two(
    points,
    origin,
    res,
    maxrange,
    minrange,
    hit,
    miss,
    cmin,
    cmax,
    scan,
    r0,
    h0,
    k0,
    l0,
    b0,
    t0,
    n0,
    c0,
    r1,
    h1,
    k1,
    l1,
    b1,
    t1,
    n1,
    c1,
):  # type: ignore[no-untyped-def]
    """Both parts of one scan at once, one per thread; returns the two statuses ``(2,) int64``."""
    status = np.zeros(2, dtype=np.int64)
    for t in prange(2):
        if t == 0:
            status[0] = integrate_scan(
                points,
                origin,
                res,
                maxrange,
                minrange,
                hit,
                miss,
                cmin,
                cmax,
                scan,
                0,
                r0,
                h0,
                k0,
                l0,
                b0,
                t0,
                n0,
                c0,
            )
        else:
            status[1] = integrate_scan(
                points,
                origin,
                res,
                maxrange,
                minrange,
                hit,
                miss,
                cmin,
                cmax,
                scan,
                1,
                r1,
                h1,
                k1,
                l1,
                b1,
                t1,
                n1,
                c1,
            )
    return status

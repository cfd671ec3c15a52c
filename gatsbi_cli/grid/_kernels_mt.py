"""Two-thread variant of the occupancy kernels (imported only for ``OccupancyGrid(threads=2)``).

The grid is split into two stores that own alternate blocks (block parity ``(bx + by + bz) & 1``,
a 3-D checkerboard of 16^3 blocks, so a ray alternates owners every block or so). Each thread
traces every ray of the scan with the exact single-thread arithmetic but updates (and creates)
only the blocks it owns, so the threads share nothing mutable and every voxel sees exactly the
updates the single-thread kernel gives it: the result is bit-identical, the traversal is done
twice and the updates are split.
"""

from __future__ import annotations

import numpy as np
from numba import njit, prange

from gatsbi_cli.grid._kernels import (
    DBL_MAX,
    DONE,
    NEED_SPACE,
    TREE_MAX,
    _block,
    _in_range,
    _key,
    _update,
)


@njit(cache=True, inline="always")
def _owned(bx, by, bz, part):  # type: ignore[no-untyped-def]
    return ((bx + by + bz) & 1) == part


@njit(cache=True)
def _ray_part(
    ox,
    oy,
    oz,
    ex,
    ey,
    ez,
    res,
    inv_res,
    miss,
    cmin,
    cmax,
    scan,
    part,
    htab,
    bkeys,
    lo,
    bits,
    tags,
    nb,
):  # type: ignore[no-untyped-def]
    """``_kernels._ray`` restricted to the blocks of ``part``."""
    kx = _key(ox, inv_res)
    ky = _key(oy, inv_res)
    kz = _key(oz, inv_res)
    ekx = _key(ex, inv_res)
    eky = _key(ey, inv_res)
    ekz = _key(ez, inv_res)
    if not (_in_range(kx) and _in_range(ky) and _in_range(kz)):
        return
    if not (_in_range(ekx) and _in_range(eky) and _in_range(ekz)):
        return
    if kx == ekx and ky == eky and kz == ekz:
        return
    cbx = kx >> 4
    cby = ky >> 4
    cbz = kz >> 4
    owned = _owned(cbx, cby, cbz, part)
    b = 0
    if owned:
        b = _block(cbx, cby, cbz, scan, htab, bkeys, lo, bits, tags, nb)
        _update(b, kx, ky, kz, miss, cmin, cmax, lo, bits)

    dx = np.float32(ex - ox)
    dy = np.float32(ey - oy)
    dz = np.float32(ez - oz)
    nsq = np.float32(np.float32(np.float32(dx * dx) + np.float32(dy * dy)) + np.float32(dz * dz))
    length = np.float32(np.sqrt(np.float64(nsq)))
    dx = np.float32(dx / length)
    dy = np.float32(dy / length)
    dz = np.float32(dz / length)
    half = res * 0.5
    sx = 1 if dx > 0 else (-1 if dx < 0 else 0)
    sy = 1 if dy > 0 else (-1 if dy < 0 else 0)
    sz = 1 if dz > 0 else (-1 if dz < 0 else 0)
    tmx = DBL_MAX
    tdx = DBL_MAX
    tmy = DBL_MAX
    tdy = DBL_MAX
    tmz = DBL_MAX
    tdz = DBL_MAX
    if sx != 0:
        vb = (np.float64(kx - TREE_MAX) + 0.5) * res + np.float64(np.float32(sx * half))
        tmx = (vb - np.float64(ox)) / np.float64(dx)
        tdx = res / abs(np.float64(dx))
    if sy != 0:
        vb = (np.float64(ky - TREE_MAX) + 0.5) * res + np.float64(np.float32(sy * half))
        tmy = (vb - np.float64(oy)) / np.float64(dy)
        tdy = res / abs(np.float64(dy))
    if sz != 0:
        vb = (np.float64(kz - TREE_MAX) + 0.5) * res + np.float64(np.float32(sz * half))
        tmz = (vb - np.float64(oz)) / np.float64(dz)
        tdz = res / abs(np.float64(dz))
    flen = np.float64(length)
    while True:
        newblock = False
        if tmx < tmy:
            if tmx < tmz:
                kx += sx
                tmx += tdx
                newblock = (kx >> 4) != cbx
            else:
                kz += sz
                tmz += tdz
                newblock = (kz >> 4) != cbz
        else:
            if tmy < tmz:
                ky += sy
                tmy += tdy
                newblock = (ky >> 4) != cby
            else:
                kz += sz
                tmz += tdz
                newblock = (kz >> 4) != cbz
        if kx == ekx and ky == eky and kz == ekz:
            break
        dist = min(tmx, min(tmy, tmz))
        if dist > flen:
            break
        if newblock:
            if not (_in_range(kx) and _in_range(ky) and _in_range(kz)):
                break
            cbx = kx >> 4
            cby = ky >> 4
            cbz = kz >> 4
            owned = _owned(cbx, cby, cbz, part)
            if owned:
                b = _block(cbx, cby, cbz, scan, htab, bkeys, lo, bits, tags, nb)
        if owned:
            _update(b, kx, ky, kz, miss, cmin, cmax, lo, bits)


@njit(cache=True)
def integrate_part(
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
    part,
    resume,
    htab,
    bkeys,
    lo,
    bits,
    tags,
    nb,
    counts,
):  # type: ignore[no-untyped-def]
    """``_kernels.integrate_scan`` for the blocks of ``part`` (0 or 1); ``resume[0] == 2`` = done."""
    if resume[0] == 2:
        return DONE
    cap = lo.shape[0]
    hcap = len(htab)
    inv_res = 1.0 / res
    ox = origin[0]
    oy = origin[1]
    oz = origin[2]
    n = points.shape[0]
    if resume[0] == 0:
        for i in range(resume[1], n):
            px = points[i, 0]
            py = points[i, 1]
            pz = points[i, 2]
            dx = np.float32(px - ox)
            dy = np.float32(py - oy)
            dz = np.float32(pz - oz)
            nsq = np.float32(
                np.float32(np.float32(dx * dx) + np.float32(dy * dy)) + np.float32(dz * dz)
            )
            norm = np.sqrt(np.float64(nsq))
            if norm < minrange:
                continue
            if maxrange >= 0.0 and norm > maxrange:
                continue
            kx = _key(px, inv_res)
            ky = _key(py, inv_res)
            kz = _key(pz, inv_res)
            if not (_in_range(kx) and _in_range(ky) and _in_range(kz)):
                continue
            if not _owned(kx >> 4, ky >> 4, kz >> 4, part):
                continue
            if nb[0] + 1 > cap or 2 * (nb[0] + 1) > hcap:
                resume[1] = i
                resume[2] = 1
                return NEED_SPACE
            b = _block(kx >> 4, ky >> 4, kz >> 4, scan, htab, bkeys, lo, bits, tags, nb)
            _update(b, kx, ky, kz, hit, cmin, cmax, lo, bits)
            counts[0] += 1
        resume[0] = 1
        resume[1] = 0
    fmax = np.float32(maxrange)
    for i in range(resume[1], n):
        px = points[i, 0]
        py = points[i, 1]
        pz = points[i, 2]
        dx = np.float32(px - ox)
        dy = np.float32(py - oy)
        dz = np.float32(pz - oz)
        nsq = np.float32(
            np.float32(np.float32(dx * dx) + np.float32(dy * dy)) + np.float32(dz * dz)
        )
        norm = np.sqrt(np.float64(nsq))
        if norm < minrange:
            counts[3] += 1
            continue
        clipped = 0
        if maxrange >= 0.0 and norm > maxrange:
            fl = np.float32(norm)
            px = np.float32(ox + np.float32(np.float32(dx / fl) * fmax))
            py = np.float32(oy + np.float32(np.float32(dy / fl) * fmax))
            pz = np.float32(oz + np.float32(np.float32(dz / fl) * fmax))
            clipped = 1
        need = (
            abs((_key(px, inv_res) >> 4) - (_key(ox, inv_res) >> 4))
            + abs((_key(py, inv_res) >> 4) - (_key(oy, inv_res) >> 4))
            + abs((_key(pz, inv_res) >> 4) - (_key(oz, inv_res) >> 4))
            + 2
        )
        if nb[0] + need > cap or 2 * (nb[0] + need) > hcap:
            resume[1] = i
            resume[2] = need
            return NEED_SPACE
        _ray_part(
            ox,
            oy,
            oz,
            px,
            py,
            pz,
            res,
            inv_res,
            miss,
            cmin,
            cmax,
            scan,
            part,
            htab,
            bkeys,
            lo,
            bits,
            tags,
            nb,
        )
        counts[1] += 1
        counts[2] += clipped  # counted once the ray is traced (a resumed ray is not counted twice)
    resume[0] = 2
    resume[1] = 0
    return DONE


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
            status[0] = integrate_part(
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
            status[1] = integrate_part(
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

"""Numba kernels of the occupancy grid (imported lazily by :mod:`gatsbi_cli.grid.occupancy`).

Storage is sparse: 16^3-voxel blocks found through an open-addressing hash table, looked up
only when a ray crosses into a new block. Keys inside the kernels are OctoMap's unsigned keys
(``floor(x * (1 / res)) + 32768``, 0..65535); a block is ``key >> 4`` per axis (0..4095) and is
packed as ``bx | by << 12 | bz << 24``. All map memory is allocated by NumPy outside the
kernels; a kernel that runs out of blocks or hash slots stops before the point it cannot
finish and reports where, so the caller grows the arrays and resumes.

The arithmetic copies OctoMap's ``computeUpdate``/``computeRayKeys`` (float32 points,
directions and norms; double ``tMax``/``tDelta``; ``floor(x * (1 / res))`` keys) so that the
same points give the same voxels and bit-identical log-odds.
"""

from __future__ import annotations

import numpy as np
from numba import njit

TREE_MAX = 32768
KEY_LIMIT = 65536
BLOCK_VOXELS = 4096
DBL_MAX = 1.7976931348623157e308

# status codes of integrate_scan
DONE = 0
NEED_SPACE = 1


@njit(cache=True, inline="always")
def _hash(packed, mask):  # type: ignore[no-untyped-def]
    bx = packed & 0xFFF
    by = (packed >> 12) & 0xFFF
    bz = packed >> 24
    return ((bx * 73856093) ^ (by * 19349663) ^ (bz * 83492791)) & mask


@njit(cache=True, inline="always")
def _block(bx, by, bz, scan, htab, bkeys, lo, bits, tags, nb):  # type: ignore[no-untyped-def]
    """Index of block (bx, by, bz), created (all NaN) if absent; its scan bitmask is fresh."""
    packed = np.int64(bx) | (np.int64(by) << 12) | (np.int64(bz) << 24)
    mask = np.int64(len(htab) - 1)
    h = _hash(packed, mask)
    while True:
        idx = htab[h]
        if idx < 0:
            idx = nb[0]
            nb[0] = idx + 1
            htab[h] = idx
            bkeys[idx] = packed
            row = lo[idx]
            for j in range(BLOCK_VOXELS):
                row[j] = np.nan
            brow = bits[idx]
            for j in range(64):
                brow[j] = 0
            tags[idx] = scan
            return idx
        if bkeys[idx] == packed:
            if tags[idx] != scan:
                tags[idx] = scan
                brow = bits[idx]
                for j in range(64):
                    brow[j] = 0
            return idx
        h = (h + 1) & mask


@njit(cache=True, inline="always")
def _update(b, kx, ky, kz, delta, cmin, cmax, lo, bits):  # type: ignore[no-untyped-def]
    """Apply ``delta`` to voxel (kx, ky, kz) of block ``b`` unless it was updated this scan."""
    local = (kx & 15) | ((ky & 15) << 4) | ((kz & 15) << 8)
    w = local >> 6
    m = np.int64(1) << np.int64(local & 63)
    x = bits[b, w]
    bits[b, w] = x | m
    v = lo[b, local]
    v0 = np.float32(0.0) if v != v else v
    nv = np.float32(v0 + delta)
    nv = cmin if nv < cmin else nv
    nv = cmax if nv > cmax else nv
    lo[b, local] = v if (x & m) != 0 else nv  # branch-free: 2x faster than an early return


@njit(cache=True, inline="always")
def _key(c, inv_res):  # type: ignore[no-untyped-def]
    v = np.floor(inv_res * np.float64(c))
    if not (v > -4.0e18 and v < 4.0e18):  # no int64 holds it: outside the keys, like -1
        return np.int64(-1)
    return np.int64(v) + TREE_MAX


@njit(cache=True, inline="always")
def _in_range(k):  # type: ignore[no-untyped-def]
    return k >= 0 and k < KEY_LIMIT


@njit(cache=True, inline="always")
def _owned(bx, by, bz, part):  # type: ignore[no-untyped-def]
    """Whether block (bx, by, bz) is updated by this call: every block for ``part < 0`` (one
    thread), else the blocks of parity ``part`` (the two-thread variant, ``_kernels_mt``)."""
    return part < 0 or ((bx + by + bz) & 1) == part


@njit(cache=True)
def _ray(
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
    """OctoMap's ``computeRayKeys(origin, end)``: mark the origin voxel and the voxels up to
    (not including) the end voxel free, each once per scan (only in the blocks of ``part``)."""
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
def integrate_scan(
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
    """Insert one scan the way OctoMap's ``insertPointCloud`` does.

    points ``(N, 3) float32`` (world frame, finite), origin ``(3,) float32``; ``maxrange < 0``
    means unlimited. Phase 0 marks the end voxels of in-range points occupied (so occupied wins
    over free), phase 1 traces the rays. ``resume (3,) int64`` holds (phase, next point, blocks
    needed) in and out; ``counts (4,) int64`` accumulates (endpoints marked, rays traced, rays clipped at
    ``maxrange``, points dropped below ``minrange``). Returns ``DONE`` or ``NEED_SPACE``
    (grow ``lo/bits/tags/bkeys`` or ``htab`` and call again with the same ``resume``).
    ``part`` -1 updates every block; 0 or 1 only the blocks of that parity (two threads, one
    part each, give the one-thread result bit for bit). ``resume[0] == 2`` means done.
    """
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
    okx, oky, okz = _key(ox, inv_res), _key(oy, inv_res), _key(oz, inv_res)  # the origin's keys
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
            # OctoMap: clear up to origin + direction * maxrange, mark nothing occupied
            fl = np.float32(norm)
            px = np.float32(ox + np.float32(np.float32(dx / fl) * fmax))
            py = np.float32(oy + np.float32(np.float32(dy / fl) * fmax))
            pz = np.float32(oz + np.float32(np.float32(dz / fl) * fmax))
            clipped = 1
        # blocks this ray can enter: at most one per block boundary crossed, plus the first;
        # none when an end is outside the keys (_ray marks nothing then: a point a million
        # metres away must not grow the store by its distance)
        ekx, eky, ekz = _key(px, inv_res), _key(py, inv_res), _key(pz, inv_res)
        need = 0
        if (
            _in_range(okx)
            and _in_range(oky)
            and _in_range(okz)
            and _in_range(ekx)
            and _in_range(eky)
            and _in_range(ekz)
        ):
            need = (
                abs((ekx >> 4) - (okx >> 4))
                + abs((eky >> 4) - (oky >> 4))
                + abs((ekz >> 4) - (okz >> 4))
                + 2
            )
        if nb[0] + need > cap or 2 * (nb[0] + need) > hcap:
            resume[1] = i
            resume[2] = need
            return NEED_SPACE
        _ray(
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


@njit(cache=True)
def rehash(htab, bkeys, nb):  # type: ignore[no-untyped-def]
    """Fill the empty table ``htab`` (all -1) with blocks ``0..nb-1``."""
    mask = np.int64(len(htab) - 1)
    for idx in range(nb):
        h = _hash(bkeys[idx], mask)
        while htab[h] >= 0:
            h = (h + 1) & mask
        htab[h] = idx


@njit(cache=True)
def lookup(keys, htab, bkeys, lo, out):  # type: ignore[no-untyped-def]
    """Log-odds ``out (N,) float32`` of unsigned keys ``(N, 3) int64`` (NaN when unknown)."""
    mask = np.int64(len(htab) - 1)
    for i in range(keys.shape[0]):
        kx = keys[i, 0]
        ky = keys[i, 1]
        kz = keys[i, 2]
        out[i] = np.nan
        if not (_in_range(kx) and _in_range(ky) and _in_range(kz)):
            continue
        packed = np.int64(kx >> 4) | (np.int64(ky >> 4) << 12) | (np.int64(kz >> 4) << 24)
        h = _hash(packed, mask)
        while True:
            idx = htab[h]
            if idx < 0:
                break
            if bkeys[idx] == packed:
                out[i] = lo[idx, (kx & 15) | ((ky & 15) << 4) | ((kz & 15) << 8)]
                break
            h = (h + 1) & mask


@njit(cache=True)
def count_known(lo, nb, out):  # type: ignore[no-untyped-def]
    """Known (non-NaN) voxels of blocks ``0..nb-1`` into ``out (nb,) int64``."""
    for b in range(nb):
        c = 0
        for j in range(BLOCK_VOXELS):
            v = lo[b, j]
            if v == v:
                c += 1
        out[b] = c


@njit(cache=True)
def export_known(lo, bkeys, order, starts, keys_out, vals_out):  # type: ignore[no-untyped-def]
    """Write the known voxels of blocks ``order`` (block ``order[i]`` from row ``starts[i]``):
    signed keys ``(K, 3) int32`` and log-odds ``(K,) float32``, voxels in local (z, y, x) order."""
    for i in range(len(order)):
        b = order[i]
        pk = bkeys[b]
        x0 = (pk & 0xFFF) * 16 - TREE_MAX
        y0 = ((pk >> 12) & 0xFFF) * 16 - TREE_MAX
        z0 = (pk >> 24) * 16 - TREE_MAX
        r = starts[i]
        for j in range(BLOCK_VOXELS):
            v = lo[b, j]
            if v == v:
                keys_out[r, 0] = x0 + (j & 15)
                keys_out[r, 1] = y0 + ((j >> 4) & 15)
                keys_out[r, 2] = z0 + (j >> 8)
                vals_out[r] = v
                r += 1

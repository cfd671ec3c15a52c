"""Numba parsers of OctoMap ``.bt``/``.ot`` bodies (used by ``octomap_io`` for large files).

Same walk as the pure-Python parsers there: pre-order depth-first with an explicit stack; child
``i`` of a node at depth ``d`` sits at key offset ``bit (15 - d)`` of ``(i & 1, i >> 1 & 1,
i >> 2 & 1)``. Output arrays are allocated by the caller (``size`` from the header bounds the
leaf count); a status < 0 reports truncation (-1), a voxel-level node with children (-2) or
more nodes than the header's size (-3).
"""

from __future__ import annotations

import numpy as np
from numba import njit

DEPTH = 16


@njit(cache=True)
def parse_bt(data, keys, depth, code):  # type: ignore[no-untyped-def]
    """Leaves of a ``.bt`` body ``data (n,) uint8`` into ``keys (L, 3) int64``, ``depth (L,)
    int8``, ``code (L,) int8`` (1 free, 2 occupied); returns (status, leaves, inner nodes)."""
    n = len(data)
    cap = len(depth)
    stack = np.zeros((DEPTH * 8 + 8, 4), dtype=np.int64)
    sp = 1
    pos = 0
    nl = 0
    inner = 0
    while sp > 0:
        sp -= 1
        kx = stack[sp, 0]
        ky = stack[sp, 1]
        kz = stack[sp, 2]
        d = stack[sp, 3]
        if pos + 2 > n:
            return -1, nl, inner
        word = np.int64(data[pos]) | (np.int64(data[pos + 1]) << 8)
        pos += 2
        inner += 1
        bit = np.int64(1) << (DEPTH - 1 - d)
        # push inner children in reverse so child 0 is read first
        for i in range(7, -1, -1):
            c = (word >> (2 * i)) & 3
            if c == 3:
                if d + 1 >= DEPTH:
                    return -2, nl, inner
                stack[sp, 0] = kx + (i & 1) * bit
                stack[sp, 1] = ky + ((i >> 1) & 1) * bit
                stack[sp, 2] = kz + ((i >> 2) & 1) * bit
                stack[sp, 3] = d + 1
                sp += 1
        for i in range(8):
            c = (word >> (2 * i)) & 3
            if c == 1 or c == 2:
                if nl >= cap:
                    return -3, nl, inner
                keys[nl, 0] = kx + (i & 1) * bit
                keys[nl, 1] = ky + ((i >> 1) & 1) * bit
                keys[nl, 2] = kz + ((i >> 2) & 1) * bit
                depth[nl] = d + 1
                code[nl] = c
                nl += 1
    return 0, nl, inner


@njit(cache=True)
def parse_ot(data, extra, keys, depth, value):  # type: ignore[no-untyped-def]
    """Leaves of a ``.ot`` body (float32 log-odds, ``extra`` bytes, child mask per node) into
    ``keys``, ``depth``, ``value (L,) float32``; returns (status, leaves, inner nodes)."""
    n = len(data)
    cap = len(depth)
    rec = 4 + extra + 1
    stack = np.zeros((DEPTH * 8 + 8, 4), dtype=np.int64)
    sp = 1
    pos = 0
    nl = 0
    inner = 0
    while sp > 0:
        sp -= 1
        kx = stack[sp, 0]
        ky = stack[sp, 1]
        kz = stack[sp, 2]
        d = stack[sp, 3]
        if pos + rec > n:
            return -1, nl, inner
        v = data[pos : pos + 4].view(np.float32)[0]
        mask = data[pos + 4 + extra]
        pos += rec
        if mask == 0:
            if d == 0:
                continue
            if nl >= cap:
                return -3, nl, inner
            keys[nl, 0] = kx
            keys[nl, 1] = ky
            keys[nl, 2] = kz
            depth[nl] = d
            value[nl] = v
            nl += 1
            continue
        if d >= DEPTH:
            return -2, nl, inner
        inner += 1
        bit = np.int64(1) << (DEPTH - 1 - d)
        for i in range(7, -1, -1):
            if mask & (1 << i):
                stack[sp, 0] = kx + (i & 1) * bit
                stack[sp, 1] = ky + ((i >> 1) & 1) * bit
                stack[sp, 2] = kz + ((i >> 2) & 1) * bit
                stack[sp, 3] = d + 1
                sp += 1
    return 0, nl, inner

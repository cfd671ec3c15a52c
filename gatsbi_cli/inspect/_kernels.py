"""Compiled kernels of the viewpoint search (numba, cached on disk; imported lazily).

Grids are the dense ``state`` arrays of :class:`gatsbi_cli.sitemap.DenseVoxels`
(-1 unknown, 0 free, 1 occupied); indices are local to that box.
"""

from __future__ import annotations

import numpy as np
from numba import njit

#: Viewpoint stages (what a candidate voxel passed), see candidates.py for their meaning.
VP_NOT_FREE = 0
VP_ALTITUDE = 1
VP_KEEP_OUT = 2
VP_CLEARANCE = 3
VP_OK = 4
VP_VISIBLE = 5

_NORMALS = np.array(
    [[1, 0, 0], [-1, 0, 0], [0, 1, 0], [0, -1, 0], [0, 0, 1], [0, 0, -1]], dtype=np.int64
)


@njit(cache=True)
def dilate(occ: np.ndarray, struct: np.ndarray) -> np.ndarray:
    """Boolean grid: True where some ``occ`` voxel lies at an offset in ``struct (S, 3)``."""
    nx, ny, nz = occ.shape
    out = np.zeros(occ.shape, dtype=np.bool_)
    for i in range(nx):
        for j in range(ny):
            for k in range(nz):
                if not occ[i, j, k]:
                    continue
                for s in range(struct.shape[0]):
                    a = i + struct[s, 0]
                    b = j + struct[s, 1]
                    c = k + struct[s, 2]
                    if 0 <= a < nx and 0 <= b < ny and 0 <= c < nz:
                        out[a, b, c] = True
    return out


@njit(cache=True)
def _passable(state: np.ndarray, a: int, b: int, c: int, unknown_ok: bool) -> bool:
    nx, ny, nz = state.shape
    if a < 0 or b < 0 or c < 0 or a >= nx or b >= ny or c >= nz:
        return unknown_ok
    s = state[a, b, c]
    if s == 0:
        return True
    return s == -1 and unknown_ok


@njit(cache=True)
def line_of_sight(
    state: np.ndarray, vp: np.ndarray, tgt: np.ndarray, face: int, unknown_ok: bool
) -> bool:
    """Whether the segment from the centre of voxel ``vp`` to the centre of face ``face`` of voxel
    ``tgt`` crosses only passable voxels until it enters the exposed neighbour ``tgt + normal``.

    Exact voxel traversal (Amanatides-Woo); where the segment passes exactly through a voxel edge
    or corner, every voxel touching that edge or corner must be passable (no grazing views).
    """
    n0 = _NORMALS[face, 0]
    n1 = _NORMALS[face, 1]
    n2 = _NORMALS[face, 2]
    ex = tgt[0] + n0
    ey = tgt[1] + n1
    ez = tgt[2] + n2
    p = np.empty(3)
    d = np.empty(3)
    for a in range(3):
        p[a] = vp[a] + 0.5
    d[0] = tgt[0] + 0.5 + 0.5 * n0 - p[0]
    d[1] = tgt[1] + 0.5 + 0.5 * n1 - p[1]
    d[2] = tgt[2] + 0.5 + 0.5 * n2 - p[2]
    cur = np.empty(3, dtype=np.int64)
    step = np.zeros(3, dtype=np.int64)
    tmax = np.empty(3)
    tdelta = np.empty(3)
    for a in range(3):
        cur[a] = vp[a]
        if d[a] > 0:
            step[a] = 1
            tmax[a] = 0.5 / d[a]
            tdelta[a] = 1.0 / d[a]
        elif d[a] < 0:
            step[a] = -1
            tmax[a] = 0.5 / -d[a]
            tdelta[a] = 1.0 / -d[a]
        else:
            tmax[a] = np.inf
            tdelta[a] = np.inf
    tied = np.zeros(3, dtype=np.bool_)
    for _ in range(100000):
        if cur[0] == ex and cur[1] == ey and cur[2] == ez:
            return True
        t = min(tmax[0], min(tmax[1], tmax[2]))
        if t > 1.0 + 1e-9:
            return False
        nt = 0
        for a in range(3):
            tied[a] = tmax[a] <= t + 1e-9
            if tied[a]:
                nt += 1
        if nt > 1:
            # voxels touching the crossed edge/corner: every proper non-empty subset of the steps
            for mask in range(1, 7):
                ok_subset = True
                cnt = 0
                for a in range(3):
                    if (mask >> a) & 1:
                        if not tied[a]:
                            ok_subset = False
                        cnt += 1
                if not ok_subset or cnt == nt:
                    continue
                a0 = cur[0] + (step[0] if (mask & 1) else 0)
                a1 = cur[1] + (step[1] if (mask & 2) else 0)
                a2 = cur[2] + (step[2] if (mask & 4) else 0)
                if not _passable(state, a0, a1, a2, unknown_ok):
                    return False
        for a in range(3):
            if tied[a]:
                cur[a] += step[a]
                tmax[a] += tdelta[a]
        if not _passable(state, cur[0], cur[1], cur[2], unknown_ok):
            return False
    return False


@njit(cache=True)
def evaluate_faces(
    state: np.ndarray,
    vp_stage: np.ndarray,
    face_vox: np.ndarray,
    face_dir: np.ndarray,
    face_start: np.ndarray,
    tab_off: np.ndarray,
    tab_start: np.ndarray,
    unknown_ok: bool,
    out: np.ndarray,
) -> None:
    """Stage reached by every (face, table offset) pair, written to ``out[face_start[f] + t]``.

    Stages: ``vp_stage`` of the candidate voxel (0..4, 0 also outside the box) and
    :data:`VP_VISIBLE` when it passes every viewpoint test and has line of sight.
    """
    nx, ny, nz = state.shape
    vp = np.empty(3, dtype=np.int64)
    tgt = np.empty(3, dtype=np.int64)
    for f in range(face_vox.shape[0]):
        d = face_dir[f]
        base = face_start[f]
        for a in range(3):
            tgt[a] = face_vox[f, a]
        for t in range(tab_start[d], tab_start[d + 1]):
            vp[0] = tgt[0] + tab_off[t, 0]
            vp[1] = tgt[1] + tab_off[t, 1]
            vp[2] = tgt[2] + tab_off[t, 2]
            o = base + t - tab_start[d]
            if vp[0] < 0 or vp[1] < 0 or vp[2] < 0 or vp[0] >= nx or vp[1] >= ny or vp[2] >= nz:
                out[o] = VP_NOT_FREE
                continue
            s = vp_stage[vp[0], vp[1], vp[2]]
            if s < VP_OK:
                out[o] = s
            elif line_of_sight(state, vp, tgt, d, unknown_ok):
                out[o] = VP_VISIBLE
            else:
                out[o] = VP_OK


@njit(cache=True)
def farthest_points(pos: np.ndarray, starts: np.ndarray, k: int) -> np.ndarray:
    """Per group ``starts[g]:starts[g+1]`` of ``pos (M, 3)``, pick up to ``k`` rows by farthest-point
    sampling from the group's first row (ties: lowest index). Returns (M,) int64 pick rank, -1 if not kept.
    """
    m = pos.shape[0]
    rank = np.full(m, -1, dtype=np.int64)
    for g in range(starts.shape[0] - 1):
        a = starts[g]
        b = starts[g + 1]
        cnt = b - a
        if cnt <= 0:
            continue
        if cnt <= k:
            for i in range(cnt):
                rank[a + i] = i
            continue
        dmin = np.full(cnt, np.inf)
        cur = 0
        for r in range(k):
            rank[a + cur] = r
            best = -1.0
            nxt = -1
            for i in range(cnt):
                dx = pos[a + i, 0] - pos[a + cur, 0]
                dy = pos[a + i, 1] - pos[a + cur, 1]
                dz = pos[a + i, 2] - pos[a + cur, 2]
                dd = dx * dx + dy * dy + dz * dz
                if dd < dmin[i]:
                    dmin[i] = dd
                if rank[a + i] < 0 and dmin[i] > best:
                    best = dmin[i]
                    nxt = i
            if nxt < 0:
                break
            cur = nxt
    return rank

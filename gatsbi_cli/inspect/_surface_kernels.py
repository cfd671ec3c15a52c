"""Compiled kernels of the surface model: face normals, lines of sight, visibility, set cover.

Coordinates are *voxel units local to a dense box*: voxel ``(i, j, k)`` spans ``[i, i+1) x
[j, j+1) x [k, k+1)``; a map point ``p`` is ``p / res - origin_key``. ``passable`` grids are
boolean ``(nx, ny, nz)``; outside the box nothing is passable.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np
from numba import njit, prange

from gatsbi_cli.inspect.kernel_constants import PLANAR_RATIO  # shared with the C twin
from gatsbi_cli.numba_layer import prefer_quiet_layer

prefer_quiet_layer()  # before the first parallel call: no TBB warning on stderr

NORMALS = np.array(
    [[1, 0, 0], [-1, 0, 0], [0, 1, 0], [0, -1, 0], [0, 0, 1], [0, 0, -1]], dtype=np.int64
)
#: the start of a line of sight is moved this far (voxel units) off the face, into free space
START_EPS = 1e-6
#: voxels from the start of a line of sight that may be unknown (the surface can lie inside a
#: voxel the LiDAR never resolved; further out, only known free space is clear)
GRACE = 2


@njit(cache=True)
def smooth_normals(has_face: np.ndarray, fvox: np.ndarray, fdir: np.ndarray, w: int) -> np.ndarray:
    """Surface normal ``(F, 3)`` per face, from the centres of the exposed faces within ``w``
    voxels that point into the same half-space (dot >= 0) and lie at most one voxel behind the
    face's plane: when they lie near one plane
    (smallest principal variance under :data:`PLANAR_RATIO` of the middle one), that plane's
    normal turned towards the face's side; else (an edge, a corner, too few faces) the face's
    own axis. On a staircase of voxels that approximates a slanted plane the estimate follows
    the plane, not the voxel axes; at a rim it stays on the axis.

    ``has_face (nx, ny, nz) uint8``: bit ``d`` set when face ``d`` of the voxel is exposed.
    """
    nx, ny, nz = has_face.shape
    f_n = fvox.shape[0]
    out = np.zeros((f_n, 3), dtype=np.float64)
    cov = np.zeros((3, 3), dtype=np.float64)
    for f in range(f_n):
        d0 = fdir[f]
        f0 = fvox[f, 0] + 0.5 + 0.5 * NORMALS[d0, 0]
        f1 = fvox[f, 1] + 0.5 + 0.5 * NORMALS[d0, 1]
        f2 = fvox[f, 2] + 0.5 + 0.5 * NORMALS[d0, 2]
        out[f, 0] = NORMALS[d0, 0]
        out[f, 1] = NORMALS[d0, 1]
        out[f, 2] = NORMALS[d0, 2]
        n = 0
        sx = 0.0
        sy = 0.0
        sz = 0.0
        cov[:, :] = 0.0
        for a in range(fvox[f, 0] - w, fvox[f, 0] + w + 1):
            if a < 0 or a >= nx:
                continue
            for b in range(fvox[f, 1] - w, fvox[f, 1] + w + 1):
                if b < 0 or b >= ny:
                    continue
                for c in range(fvox[f, 2] - w, fvox[f, 2] + w + 1):
                    if c < 0 or c >= nz:
                        continue
                    bits = has_face[a, b, c]
                    if bits == 0:
                        continue
                    for d in range(6):
                        if (bits >> d) & 1 == 0:
                            continue
                        dot = (
                            NORMALS[d, 0] * NORMALS[d0, 0]
                            + NORMALS[d, 1] * NORMALS[d0, 1]
                            + NORMALS[d, 2] * NORMALS[d0, 2]
                        )
                        if dot < 0:
                            continue
                        x = a + 0.5 + 0.5 * NORMALS[d, 0]
                        y = b + 0.5 + 0.5 * NORMALS[d, 1]
                        z = c + 0.5 + 0.5 * NORMALS[d, 2]
                        behind = (
                            (x - f0) * NORMALS[d0, 0]
                            + (y - f1) * NORMALS[d0, 1]
                            + (z - f2) * NORMALS[d0, 2]
                        )
                        if behind < -1.0:  # the far side of a wall, not this surface
                            continue
                        n += 1
                        sx += x
                        sy += y
                        sz += z
                        cov[0, 0] += x * x
                        cov[0, 1] += x * y
                        cov[0, 2] += x * z
                        cov[1, 1] += y * y
                        cov[1, 2] += y * z
                        cov[2, 2] += z * z
        if n < 6:
            continue
        mx = sx / n
        my = sy / n
        mz = sz / n
        cov[0, 0] = cov[0, 0] / n - mx * mx
        cov[0, 1] = cov[0, 1] / n - mx * my
        cov[0, 2] = cov[0, 2] / n - mx * mz
        cov[1, 1] = cov[1, 1] / n - my * my
        cov[1, 2] = cov[1, 2] / n - my * mz
        cov[2, 2] = cov[2, 2] / n - mz * mz
        cov[1, 0] = cov[0, 1]
        cov[2, 0] = cov[0, 2]
        cov[2, 1] = cov[1, 2]
        lam, vec = np.linalg.eigh(cov)
        if lam[0] > PLANAR_RATIO * lam[1]:
            continue
        ex = vec[0, 0]
        ey = vec[1, 0]
        ez = vec[2, 0]
        cosf = ex * NORMALS[d0, 0] + ey * NORMALS[d0, 1] + ez * NORMALS[d0, 2]
        if cosf < 0:
            ex, ey, ez, cosf = -ex, -ey, -ez, -cosf
        if cosf < 0.5:  # more than 60 degrees off the face: not this face's plane
            continue
        out[f, 0] = ex
        out[f, 1] = ey
        out[f, 2] = ez
    return out


@njit(cache=True)
def _first(a: float, d: float) -> tuple[int, float, float]:
    """Step, parameter of the first voxel boundary and the interval between boundaries."""
    if d > 0:
        return 1, (math.floor(a) + 1.0 - a) / d, 1.0 / d
    if d < 0:
        return -1, (a - math.floor(a)) / -d, 1.0 / -d
    return 0, np.inf, np.inf


@njit(cache=True)
def segment_clear(
    passable: np.ndarray, a0: float, a1: float, a2: float, b0: float, b1: float, b2: float
) -> bool:
    """Whether the segment from point ``a`` to point ``b`` (voxel units) crosses only passable
    voxels (Amanatides-Woo). Where it passes exactly through a voxel edge or corner, the voxels
    touching that edge or corner must be passable too (no grazing views).

    ``passable`` is int8: 2 passable, 1 passable only within :data:`GRACE` voxels of ``a`` (an
    unknown voxel next to the surface the line starts from), 0 blocking."""
    nx, ny, nz = passable.shape
    i = int(math.floor(a0))
    j = int(math.floor(a1))
    k = int(math.floor(a2))
    ei = int(math.floor(b0))
    ej = int(math.floor(b1))
    ek = int(math.floor(b2))
    sx, tx, dx = _first(a0, b0 - a0)
    sy, ty, dy = _first(a1, b1 - a1)
    sz, tz, dz = _first(a2, b2 - a2)
    eps = 1e-9
    for step in range(1 << 16):
        need = 1 if step < GRACE else 2
        if i < 0 or j < 0 or k < 0 or i >= nx or j >= ny or k >= nz:
            return False
        if passable[i, j, k] < need:
            return False
        if i == ei and j == ej and k == ek:
            return True
        t = min(tx, min(ty, tz))
        if t > 1.0:
            return True
        bx = tx <= t + eps
        by = ty <= t + eps
        bz = tz <= t + eps
        if int(bx) + int(by) + int(bz) > 1:
            for ci in range(2):
                if ci == 1 and not bx:
                    continue
                for cj in range(2):
                    if cj == 1 and not by:
                        continue
                    for ck in range(2):
                        if ck == 1 and not bz:
                            continue
                        a = i + ci * sx
                        b = j + cj * sy
                        c = k + ck * sz
                        if a < 0 or b < 0 or c < 0 or a >= nx or b >= ny or c >= nz:
                            return False
                        if passable[a, b, c] < need:
                            return False
        if bx:
            i += sx
            tx += dx
        if by:
            j += sy
            ty += dy
        if bz:
            k += sz
            tz += dz
    return False


class SightFaces(NamedTuple):
    """What a visibility test looks through and at, in the voxel units of the box.

    ``passable (nx, ny, nz) int8`` (as :func:`segment_clear` reads it); per face ``fc (F, 3)`` centres, ``fdir (F,)`` axis index into
    :data:`NORMALS`, ``nrm (F, 3)`` surface normals; the faces bucketed in cubic cells of
    ``cell_size`` voxels: ``cell_ptr`` CSR over the cells of ``cell_shape (3,)`` (C order) into
    ``cell_faces``.
    """

    passable: np.ndarray
    fc: np.ndarray
    fdir: np.ndarray
    nrm: np.ndarray
    cell_ptr: np.ndarray
    cell_faces: np.ndarray
    cell_shape: np.ndarray
    cell_size: float


@njit(cache=True)
def visible_from(
    sf: SightFaces,
    p: np.ndarray,
    near: float,
    far: float,
    cos_max: float,
) -> tuple[np.ndarray, np.ndarray]:
    """Faces seen from point ``p (3,)`` (voxel units) in any direction: distance from the face
    centre in ``[near, far]`` (voxel units), in front of the face, angle between the sight line
    and the surface normal ``nrm`` at most ``acos(cos_max)``, and a clear line of sight.

    ``sf``: the passable grid and the faces, bucketed in cubic cells (see :class:`SightFaces`).
    Returns face indices ``(K,)`` and unit directions camera->face ``(K, 3)``.
    """
    passable, fc, fdir, nrm, cell_ptr, cell_faces, cell_shape, cell_size = sf
    cx0 = int(math.floor((p[0] - far) / cell_size))
    cx1 = int(math.floor((p[0] + far) / cell_size))
    cy0 = int(math.floor((p[1] - far) / cell_size))
    cy1 = int(math.floor((p[1] + far) / cell_size))
    cz0 = int(math.floor((p[2] - far) / cell_size))
    cz1 = int(math.floor((p[2] + far) / cell_size))
    n_cap = 1024
    idx = np.empty(n_cap, dtype=np.int64)
    dirs = np.empty((n_cap, 3), dtype=np.float64)
    n = 0
    for a in range(max(cx0, 0), min(cx1, cell_shape[0] - 1) + 1):
        for b in range(max(cy0, 0), min(cy1, cell_shape[1] - 1) + 1):
            for c in range(max(cz0, 0), min(cz1, cell_shape[2] - 1) + 1):
                cell = (a * cell_shape[1] + b) * cell_shape[2] + c
                for q in range(cell_ptr[cell], cell_ptr[cell + 1]):
                    f = cell_faces[q]
                    vx = p[0] - fc[f, 0]
                    vy = p[1] - fc[f, 1]
                    vz = p[2] - fc[f, 2]
                    d = math.sqrt(vx * vx + vy * vy + vz * vz)
                    if d < near or d > far or d <= 0:
                        continue
                    e = fdir[f]
                    if vx * NORMALS[e, 0] + vy * NORMALS[e, 1] + vz * NORMALS[e, 2] <= 0:
                        continue
                    if (vx * nrm[f, 0] + vy * nrm[f, 1] + vz * nrm[f, 2]) < cos_max * d:
                        continue
                    s0 = fc[f, 0] + START_EPS * NORMALS[e, 0]
                    s1 = fc[f, 1] + START_EPS * NORMALS[e, 1]
                    s2 = fc[f, 2] + START_EPS * NORMALS[e, 2]
                    if not segment_clear(passable, s0, s1, s2, p[0], p[1], p[2]):
                        continue
                    if n >= n_cap:
                        n_cap *= 2
                        i2 = np.empty(n_cap, dtype=np.int64)
                        d2 = np.empty((n_cap, 3), dtype=np.float64)
                        for q in range(n):  # no slice copy: it compiles string code
                            i2[q] = idx[q]
                            for c in range(3):
                                d2[q, c] = dirs[q, c]
                        idx = i2
                        dirs = d2
                    idx[n] = f
                    dirs[n, 0] = -vx / d
                    dirs[n, 1] = -vy / d
                    dirs[n, 2] = -vz / d
                    n += 1
    return idx[:n].copy(), dirs[:n].copy()


@njit(cache=True)
def visibility_lists(
    sf: SightFaces,
    pos: np.ndarray,
    near: float,
    far: float,
    cos_max: float,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """:func:`visible_from` for every row of ``pos (P, 3)``: CSR ``ptr (P+1,)``, ``face (K,)``,
    ``dirs (K, 3) float32``."""
    n_p = pos.shape[0]
    ptr = np.zeros(n_p + 1, dtype=np.int64)
    parts_i = []
    parts_d = []
    for i in range(n_p):
        fi, di = visible_from(sf, pos[i], near, far, cos_max)
        parts_i.append(fi)
        parts_d.append(di)
        ptr[i + 1] = ptr[i] + fi.shape[0]
    face = np.empty(ptr[n_p], dtype=np.int64)
    dirs = np.empty((ptr[n_p], 3), dtype=np.float32)
    for i in range(n_p):
        fi = parts_i[i]
        di = parts_d[i]
        for q in range(fi.shape[0]):  # no slice copy: it compiles string code
            face[ptr[i] + q] = fi[q]
            for c in range(3):
                dirs[ptr[i] + q, c] = di[q, c]
    return ptr, face, dirs


@njit(cache=True, parallel=True)
def find_spots(
    passable: np.ndarray,
    spot_ok: np.ndarray,
    fc: np.ndarray,
    fdir: np.ndarray,
    nrm: np.ndarray,
    todo: np.ndarray,
    offs: np.ndarray,
    near: float,
    far: float,
    cos_max: float,
    sin_lo: float,
    sin_hi: float,
    max_sight: int,
) -> tuple[np.ndarray, np.ndarray]:
    """For each face in ``todo``, the first voxel (offsets ``offs (M, 3)`` from the face's exposed
    neighbour, in that order) where ``spot_ok`` holds and the face is seen: band, in front,
    incidence, the sine of the elevation camera->face in ``[sin_lo, sin_hi]`` and a clear line of
    sight (at most ``max_sight`` traced per face). Returns ``found (T,) bool`` and the voxel
    ``(T, 3) int64`` (-1 when none)."""
    nx, ny, nz = passable.shape
    t_n = todo.shape[0]
    found = np.zeros(t_n, dtype=np.bool_)
    spot = np.full((t_n, 3), -1, dtype=np.int64)
    for t in prange(t_n):  # faces are independent: one thread each
        f = todo[t]
        e = fdir[f]
        g0 = int(math.floor(fc[f, 0] + 0.5 * NORMALS[e, 0]))
        g1 = int(math.floor(fc[f, 1] + 0.5 * NORMALS[e, 1]))
        g2 = int(math.floor(fc[f, 2] + 0.5 * NORMALS[e, 2]))
        if g0 < 0 or g1 < 0 or g2 < 0 or g0 >= nx or g1 >= ny or g2 >= nz:
            continue
        if passable[g0, g1, g2] < 1:
            continue
        traced = 0
        for m in range(offs.shape[0]):
            a = g0 + offs[m, 0]
            b = g1 + offs[m, 1]
            c = g2 + offs[m, 2]
            if a < 0 or b < 0 or c < 0 or a >= nx or b >= ny or c >= nz:
                continue
            if not spot_ok[a, b, c]:
                continue
            vx = a + 0.5 - fc[f, 0]
            vy = b + 0.5 - fc[f, 1]
            vz = c + 0.5 - fc[f, 2]
            d = math.sqrt(vx * vx + vy * vy + vz * vz)
            if d < near or d > far:
                continue
            if vx * NORMALS[e, 0] + vy * NORMALS[e, 1] + vz * NORMALS[e, 2] <= 0:
                continue
            if vx * nrm[f, 0] + vy * nrm[f, 1] + vz * nrm[f, 2] < cos_max * d:
                continue
            s = -vz / d
            if s < sin_lo or s > sin_hi:
                continue
            traced += 1
            if segment_clear(
                passable,
                fc[f, 0] + START_EPS * NORMALS[e, 0],
                fc[f, 1] + START_EPS * NORMALS[e, 1],
                fc[f, 2] + START_EPS * NORMALS[e, 2],
                a + 0.5,
                b + 0.5,
                c + 0.5,
            ):
                found[t] = True
                spot[t, 0] = a
                spot[t, 1] = b
                spot[t, 2] = c
                break
            if traced >= max_sight:
                break
    return found, spot


@njit(cache=True)
def free_candidates(
    free: np.ndarray,
    origin_key: np.ndarray,
    res: float,
    pts: np.ndarray,
    nrm: np.ndarray,
    offs: np.ndarray,
    cursor: np.ndarray,
    near: float,
    far: float,
    cos_max: float,
    kmax: int,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Up to ``kmax`` free voxel centres (map frame) per point ``pts (S, 3)`` (metres) in the
    band ``[near, far]`` and within the incidence limit of its normal, taken from the offsets
    ``offs (M, 3)`` (voxels from the point's voxel) from ``cursor[s]`` on.

    Returns the centres ``(K, 3)`` grouped by point, the count per point ``(S,)`` and the new
    cursors ``(S,)``."""
    nx, ny, nz = free.shape
    s_n = pts.shape[0]
    cap = max(16, s_n * min(kmax, 64))
    out = np.empty((cap, 3), dtype=np.float64)
    cnt = np.zeros(s_n, dtype=np.int64)
    cur = cursor.copy()
    n = 0
    for s in range(s_n):
        g0 = int(math.floor(pts[s, 0] / res - origin_key[0]))
        g1 = int(math.floor(pts[s, 1] / res - origin_key[1]))
        g2 = int(math.floor(pts[s, 2] / res - origin_key[2]))
        m = cur[s]
        while m < offs.shape[0] and cnt[s] < kmax:
            a = g0 + offs[m, 0]
            b = g1 + offs[m, 1]
            c = g2 + offs[m, 2]
            m += 1
            if a < 0 or b < 0 or c < 0 or a >= nx or b >= ny or c >= nz:
                continue
            if not free[a, b, c]:
                continue
            x = (a + origin_key[0] + 0.5) * res
            y = (b + origin_key[1] + 0.5) * res
            z = (c + origin_key[2] + 0.5) * res
            vx = x - pts[s, 0]
            vy = y - pts[s, 1]
            vz = z - pts[s, 2]
            d = math.sqrt(vx * vx + vy * vy + vz * vz)
            if d < near or d > far:
                continue
            if vx * nrm[s, 0] + vy * nrm[s, 1] + vz * nrm[s, 2] < cos_max * d:
                continue
            if n >= out.shape[0]:
                o2 = np.empty((2 * out.shape[0], 3), dtype=np.float64)
                for q in range(n):  # no slice copy: it compiles string code
                    for c in range(3):
                        o2[q, c] = out[q, c]
                out = o2
            out[n, 0] = x
            out[n, 1] = y
            out[n, 2] = z
            n += 1
            cnt[s] += 1
        cur[s] = m
    return out[:n].copy(), cnt, cur

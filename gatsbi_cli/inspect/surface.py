"""The bridge's exposed surface in the map, and which of it photos see (one shared function).

Targets are the exposed faces of the bridge voxels (``CLASS_BRIDGE``, occupied): every face
whose neighbour voxel is not occupied. Each face has

- a surface normal estimated from the exposed faces around it (:func:`smooth_normals` in the
  kernels: the normal of the plane their centres lie on, so that on a staircase of voxels that
  approximates a slanted wall it follows the wall, not the voxel axes; at rims and corners the
  face's own axis);
- an area: the face's projection onto that surface, ``res^2 * (face normal . surface normal)``,
  so that the faces of a staircase add up to the area of the plane it approximates;
- an orientation class by its surface normal: ``top`` (pointing up by more than 45 degrees),
  ``underside`` (down by more than 45 degrees), ``side`` otherwise.

A face is *seen* by a photo (position, yaw, pitch) when its centre lies in the camera frustum,
at a distance in the band, at an incidence (angle between the sight line and the surface normal)
within the limit, in front of the face, with a clear line of sight through passable voxels
(known free; also unknown with ``unknown_is_free``). :func:`faces_seen` is that test, used by the
covering planner and by the report's read-back of the written mission.

A face is *inspectable* when some point of known free space within the band sees it at an
allowed incidence with a clear line of sight, whatever the camera's orientation
(:func:`inspectable_faces`): the denominator of the coverage figures.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import NDArray

from gatsbi_cli.sitemap import (
    CLASS_BRIDGE,
    STATE_FREE,
    STATE_OCCUPIED,
    STATE_UNKNOWN,
    DenseVoxels,
    SiteMap,
)

if TYPE_CHECKING:
    from gatsbi_cli.inspect._surface_kernels import SightFaces

ORIENT_NAMES: tuple[str, ...] = ("top", "side", "underside")
#: |normal z| above this (sin 45 deg) makes a surface top or underside
ORIENT_SIN = math.sqrt(0.5)
#: window (voxels either side) of the normal estimate
NORMAL_WINDOW = 2
FACE_NORMALS_I = np.array(
    [[1, 0, 0], [-1, 0, 0], [0, 1, 0], [0, -1, 0], [0, 0, 1], [0, 0, -1]], dtype=np.int64
)


def orientation_class(normals: NDArray[np.float64]) -> NDArray[np.int8]:
    """0 top, 1 side, 2 underside for unit normals ``(N, 3)``."""
    nz = np.asarray(normals, dtype=np.float64).reshape(-1, 3)[:, 2]
    out = np.ones(len(nz), dtype=np.int8)
    out[nz >= ORIENT_SIN] = 0
    out[nz <= -ORIENT_SIN] = 2
    return out


@dataclass
class Surface:
    """Exposed bridge faces of a dense box (voxel units local to ``grid``, see the kernels).

    fvox: (F, 3) int64 voxel of each face; fdir: (F,) int64 face direction (FACE_NAMES order);
    center_v: (F, 3) face centre, voxel units; normal: (F, 3) estimated surface normal;
    area: (F,) m^2; orient: (F,) int8 class; passable: (nx, ny, nz) int8 (lines of sight: 2 clear,
    1 unknown, clear only within ``GRACE`` voxels of the face, 0 blocking);
    free: (nx, ny, nz) bool known free voxels.
    """

    grid: DenseVoxels
    fvox: NDArray[np.int64]
    fdir: NDArray[np.int64]
    center_v: NDArray[np.float64]
    normal: NDArray[np.float64]
    area: NDArray[np.float64]
    orient: NDArray[np.int8]
    passable: NDArray[np.int8]
    free: NDArray[np.bool_]
    cell_size: float = 8.0
    cell_ptr: NDArray[np.int64] | None = None
    cell_faces: NDArray[np.int64] | None = None
    cell_shape: NDArray[np.int64] | None = None

    @property
    def res(self) -> float:
        return float(self.grid.res)

    @property
    def n(self) -> int:
        return int(len(self.fdir))

    @property
    def center(self) -> NDArray[np.float64]:
        """Face centres ``(F, 3)`` in the map frame."""
        return (self.center_v + self.grid.origin_key) * self.res

    def to_local(self, p_map: NDArray[np.float64]) -> NDArray[np.float64]:
        """Map-frame points ``(N, 3)`` in voxel units of the box."""
        return np.asarray(p_map, dtype=np.float64).reshape(-1, 3) / self.res - self.grid.origin_key

    def class_area(self, mask: NDArray[np.bool_] | None = None) -> dict[str, float]:
        """Area (m^2) per orientation class of the faces in ``mask`` (all when None)."""
        m = np.ones(self.n, dtype=bool) if mask is None else np.asarray(mask, dtype=bool)
        return {
            name: float(self.area[m & (self.orient == k)].sum())
            for k, name in enumerate(ORIENT_NAMES)
        }

    def sight_faces(self) -> SightFaces:
        """The grid and the bucketed faces as the visibility kernels take them (after
        :meth:`bucket`)."""
        from gatsbi_cli.inspect._surface_kernels import SightFaces

        assert self.cell_ptr is not None and self.cell_faces is not None
        assert self.cell_shape is not None
        return SightFaces(
            self.passable, self.center_v, self.fdir, self.normal,
            self.cell_ptr, self.cell_faces, self.cell_shape, float(self.cell_size),
        )  # fmt: skip

    def bucket(self, far_v: float) -> None:
        """Bucket the faces in cubic cells of about ``far_v`` voxels (for :func:`visible_from`)."""
        size = max(4.0, float(far_v))
        cells = np.floor(self.center_v / size).astype(np.int64)
        shape = np.maximum(np.ceil(np.asarray(self.grid.shape) / size).astype(np.int64) + 1, 1)
        cells = np.clip(cells, 0, shape - 1)
        lin = (cells[:, 0] * shape[1] + cells[:, 1]) * shape[2] + cells[:, 2]
        order = np.argsort(lin, kind="stable").astype(np.int64)
        self.cell_ptr = np.searchsorted(lin[order], np.arange(int(np.prod(shape)) + 1)).astype(
            np.int64
        )
        self.cell_faces = order
        self.cell_shape = shape
        self.cell_size = size


def surface_of_grid(dv: DenseVoxels, unknown_is_free: bool = False) -> Surface:
    """The exposed faces of the bridge voxels of ``dv`` (a box with room around the bridge)."""
    from gatsbi_cli.inspect.normal_kernels import smooth_normals

    occ = dv.state == STATE_OCCUPIED
    bridge = occ & (dv.cls == CLASS_BRIDGE)
    free = dv.state == STATE_FREE
    unknown = dv.state == STATE_UNKNOWN
    # 2: clear; 1: clear only next to the surface a line of sight starts from; 0: blocking
    passable = np.where(free | (unknown & unknown_is_free), 2, np.where(unknown, 1, 0)).astype(
        np.int8
    )
    bidx = np.argwhere(bridge).astype(np.int64)
    has = np.zeros(dv.shape, dtype=np.uint8)
    fv: list[NDArray[np.int64]] = []
    fd: list[NDArray[np.int64]] = []
    nx, ny, nz = dv.shape
    for d in range(6):
        nb = bidx + FACE_NORMALS_I[d]
        inside = np.all((nb >= 0) & (nb < np.array([nx, ny, nz])), axis=1)
        exposed = np.ones(len(bidx), dtype=bool)
        exposed[inside] = ~occ[nb[inside, 0], nb[inside, 1], nb[inside, 2]]
        e = bidx[exposed]
        has[e[:, 0], e[:, 1], e[:, 2]] |= np.uint8(1 << d)
        fv.append(e)
        fd.append(np.full(len(e), d, dtype=np.int64))
    fvox = np.concatenate(fv) if fv else np.zeros((0, 3), np.int64)
    fdir = np.concatenate(fd) if fd else np.zeros(0, np.int64)
    order = np.lexsort((fdir, fvox[:, 2], fvox[:, 1], fvox[:, 0]))
    fvox, fdir = np.ascontiguousarray(fvox[order]), np.ascontiguousarray(fdir[order])
    center_v = fvox + 0.5 + 0.5 * FACE_NORMALS_I[fdir]
    normal = smooth_normals(has, fvox, fdir, NORMAL_WINDOW)
    cosf = np.einsum("ij,ij->i", normal, FACE_NORMALS_I[fdir].astype(np.float64))
    area = dv.res * dv.res * np.clip(cosf, 0.0, 1.0)
    return Surface(
        dv,
        fvox,
        fdir,
        np.ascontiguousarray(center_v, dtype=np.float64),
        np.ascontiguousarray(normal),
        area,
        orientation_class(normal),
        np.ascontiguousarray(passable),
        np.ascontiguousarray(free),
    )


def bridge_surface(sm: SiteMap, margin_m: float, unknown_is_free: bool = False) -> Surface:
    """:func:`surface_of_grid` on a dense box of ``sm`` around its bridge voxels grown by ``margin_m``."""
    from gatsbi_cli.inspect.candidates import bridge_clusters, dense_box
    from gatsbi_cli.inspect.view import ViewConfig

    bk, _, _, _ = bridge_clusters(sm, ViewConfig(model="paper"))  # the same checks and messages
    m = int(math.ceil(margin_m / sm.res)) + 2
    dv = dense_box(sm, bk.min(axis=0) - m, bk.max(axis=0) + m)
    return surface_of_grid(dv, unknown_is_free)


def camera_axes_array(
    yaw: NDArray[np.float64], pitch_deg: NDArray[np.float64]
) -> NDArray[np.float64]:
    """Forward, right, up unit vectors ``(N, 3, 3)`` of cameras at ENU yaw (rad) and pitch (deg)."""
    psi = np.asarray(yaw, dtype=np.float64).reshape(-1)
    th = np.radians(np.asarray(pitch_deg, dtype=np.float64).reshape(-1))
    f = np.stack([np.cos(th) * np.cos(psi), np.cos(th) * np.sin(psi), np.sin(th)], axis=1)
    r = np.stack([np.sin(psi), -np.cos(psi), np.zeros_like(psi)], axis=1)
    u = np.cross(r, f)
    return np.ascontiguousarray(np.stack([f, r, u], axis=1))


def faces_seen(
    surf: Surface,
    positions: NDArray[np.float64],
    yaw: NDArray[np.float64],
    pitch_deg: NDArray[np.float64],
    hfov_deg: float,
    vfov_deg: float,
    near: float,
    far: float,
    max_incidence_deg: float,
) -> tuple[NDArray[np.bool_], list[NDArray[np.int64]]]:
    """Which faces the photos see ``(F,) bool`` and, per photo, the faces it sees.

    ``positions (P, 3)`` map frame, ``yaw (P,)`` rad ENU, ``pitch_deg (P,)``.
    """
    from gatsbi_cli.inspect._surface_c import sight_kernels

    K = sight_kernels()
    res = surf.res
    if surf.cell_ptr is None:
        surf.bucket(far / res)
    assert surf.cell_ptr is not None and surf.cell_faces is not None
    assert surf.cell_shape is not None
    pos = surf.to_local(positions)
    ax = camera_axes_array(yaw, pitch_deg)
    th, tv = math.tan(math.radians(hfov_deg / 2)), math.tan(math.radians(vfov_deg / 2))
    cos_max = math.cos(math.radians(max_incidence_deg))
    seen = np.zeros(surf.n, dtype=bool)
    per: list[NDArray[np.int64]] = []
    sight = surf.sight_faces()
    for i in range(len(pos)):
        fi, di = K.visible_from(
            sight,
            np.ascontiguousarray(pos[i]),
            near / res,
            far / res,
            cos_max,
        )
        z = di @ ax[i, 0]
        ok = (z > 0) & (np.abs(di @ ax[i, 1]) <= th * z) & (np.abs(di @ ax[i, 2]) <= tv * z)
        per.append(fi[ok])
        seen[fi[ok]] = True
    return seen, per


def sphere_offsets(radius_v: float, seed: int) -> NDArray[np.int64]:
    """Integer offsets ``(M, 3)`` within ``radius_v`` voxels, in a seeded random order."""
    r = int(math.ceil(radius_v)) + 1
    ax = np.arange(-r, r + 1, dtype=np.int64)
    o = np.stack(np.meshgrid(ax, ax, ax, indexing="ij"), axis=-1).reshape(-1, 3)
    o = o[(o**2).sum(axis=1) <= (radius_v + 1.0) ** 2]
    rng = np.random.default_rng(seed)
    return np.ascontiguousarray(o[rng.permutation(len(o))])


def inspectable_faces(
    surf: Surface,
    near: float,
    far: float,
    max_incidence_deg: float,
    spot_ok: NDArray[np.bool_] | None = None,
    elevation_deg: tuple[float, float] = (-90.0, 90.0),
    seed: int = 0,
    max_sight: int = 20000,
) -> tuple[NDArray[np.bool_], NDArray[np.int64]]:
    """Faces some spot (default: any known free voxel) sees within the band and the incidence
    limit with a clear line of sight, with the elevation of the sight line camera->face in
    ``elevation_deg``; and that spot ``(F, 3)`` (local voxel index, -1 when none)."""
    from gatsbi_cli.inspect._surface_c import sight_kernels

    K = sight_kernels()
    res = surf.res
    offs = sphere_offsets(far / res, seed)
    ok = surf.free if spot_ok is None else spot_ok
    found, spot = K.find_spots(
        surf.passable,
        np.ascontiguousarray(ok),
        surf.center_v,
        surf.fdir,
        surf.normal,
        np.arange(surf.n, dtype=np.int64),
        offs,
        near / res,
        far / res,
        math.cos(math.radians(max_incidence_deg)),
        math.sin(math.radians(elevation_deg[0])) - 1e-12,
        math.sin(math.radians(elevation_deg[1])) + 1e-12,
        int(max_sight),
    )
    return found, spot


__all__ = [
    "ORIENT_NAMES",
    "Surface",
    "bridge_surface",
    "camera_axes_array",
    "faces_seen",
    "inspectable_faces",
    "orientation_class",
    "surface_of_grid",
]

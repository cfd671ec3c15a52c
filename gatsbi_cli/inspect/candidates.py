"""Candidate viewpoints of every bridge inspection cell, and why some cells have none.

Pipeline (all on a dense box cut out of the map around the bridge, see :func:`find_candidates`):

1. clusters: bridge voxels (``CLASS_BRIDGE``, occupied) grouped into cells of ``inspect_res``
   (default: one cluster per voxel); ``CLASS_INSPECTED`` voxels are no clusters but still occlude;
2. faces: the six faces of every member voxel whose neighbour voxel is not occupied (exposed);
3. per face direction, the table of voxel offsets inside band, cone and gimbal range
   (:func:`gatsbi_cli.inspect.view.offset_table`);
4. per candidate voxel, the viewpoint tests in this order: known free -> altitude limits ->
   keep-out boxes -> clearance -> a safe path from the take-off
   (:func:`gatsbi_cli.motion.reach.sealed_voxels`) -> line of sight;
5. per cluster, the distinct candidate voxels (the best face per voxel: smallest angle off the
   normal, then distance), thinned to ``max_candidates`` by farthest-point sampling.

A cluster without candidates is uninspectable. When a camera that can tilt up (down) would see
one of its underside (top) faces, which the gimbal's pitch range rules out, the reason says what
would fix it: ``needs upward gimbal`` (``needs downward gimbal``). Otherwise it is the furthest test any of its
candidates passed (the most specific one): ``no known free space within the band`` (no
candidate voxel is known free), ``outside altitude limits``, ``inside keep-out boxes``, ``too
close to obstacles``, ``no safe path from the take-off``, ``occluded``. Clearance counts from every voxel that is not known free (occupied or unknown),
like the route stage's safety check. Clusters whose faces are all buried say ``no exposed face``; those whose exposed
faces need a pitch the gimbal lacks (an underside with a gimbal that cannot look up) say
``no face within the gimbal pitch limits``.
"""

from __future__ import annotations

import dataclasses
import functools
import math
import time
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray

from gatsbi_cli.errors import PlanError, UsageError
from gatsbi_cli.inspect.view import (
    FACE_NAMES,
    FACE_NORMALS,
    OffsetTable,
    ViewConfig,
    auto_max_candidates,
    offset_table,
)
from gatsbi_cli.sitemap import (
    CLASS_BRIDGE,
    CLASS_INSPECTED,
    STATE_FREE,
    STATE_OCCUPIED,
    STATE_UNKNOWN,
    DenseVoxels,
    SiteMap,
    centers_of,
    keys_of,
)

REASON_NOT_FREE = "no known free space within the band"
REASON_ALTITUDE = "outside altitude limits"
REASON_KEEP_OUT = "inside keep-out boxes"
REASON_CLEARANCE = "too close to obstacles"
REASON_SEALED = "no safe path from the take-off"
REASON_OCCLUDED = "occluded"
REASON_BURIED = "no exposed face"
REASON_GIMBAL = "no face within the gimbal pitch limits"
REASON_UP = "needs upward gimbal"
REASON_DOWN = "needs downward gimbal"
#: Reason per furthest stage reached (index = stage code of the kernels).
STAGE_REASONS = (
    REASON_NOT_FREE,
    REASON_ALTITUDE,
    REASON_KEEP_OUT,
    REASON_CLEARANCE,
    REASON_SEALED,
    REASON_OCCLUDED,
)
REASONS = (*STAGE_REASONS, REASON_BURIED, REASON_UP, REASON_DOWN, REASON_GIMBAL)

#: Refuse searches with more (face, offset) pairs than this (minutes of work, a sign of bad options).
MAX_PAIRS = 300_000_000


@dataclass
class Candidates:
    """Viewpoints found for the bridge clusters (start vertex not included).

    position: (V, 3) viewpoint positions (map frame, voxel centres); cluster: (V,) int64 index into
    ``cluster_center``; voxel: (V, 3) centre of the member voxel whose face is seen; aim: (V, 3) the
    face centre on the optical axis; face: (V,) int64 index into FACE_NAMES; yaw: (V,) rad ENU;
    pitch: (V,) deg; distance: (V,) metres to the face centre; angle: (V,) deg off the face normal.
    cluster_center: (C, 3); cluster_voxels: (C,) member count; reason: (C,) '' or the reason the
    cluster has no candidate.
    """

    position: NDArray[np.float64]
    cluster: NDArray[np.int64]
    voxel: NDArray[np.float64]
    aim: NDArray[np.float64]
    face: NDArray[np.int64]
    yaw: NDArray[np.float64]
    pitch: NDArray[np.float64]
    distance: NDArray[np.float64]
    angle: NDArray[np.float64]
    cluster_center: NDArray[np.float64]
    cluster_voxels: NDArray[np.int64]
    reason: list[str]
    candidates_found: int = 0  # distinct visible (cluster, voxel) pairs before thinning
    sight_lines: int = 0  # lines of sight traced
    max_candidates: int = 0  # effective cap (0: none)
    clearance: float = 0.0
    timings: dict[str, float] = field(default_factory=dict)
    grid: DenseVoxels | None = None  # the dense box the search ran on


def dense_box(sm: SiteMap, lo_key: NDArray[np.int64], hi_key: NDArray[np.int64]) -> DenseVoxels:
    """``sm.dense(lo_key=..., hi_key=...)`` (same result), filtering the sparse keys first with
    cheap int32 comparisons: a box far smaller than the map costs one light pass."""
    assert sm.classes is not None
    lo = np.asarray(lo_key, dtype=np.int64)
    hi = np.asarray(hi_key, dtype=np.int64)
    k = sm.keys
    m = (k[:, 0] >= lo[0]) & (k[:, 0] <= hi[0])
    m &= (k[:, 1] >= lo[1]) & (k[:, 1] <= hi[1])
    m &= (k[:, 2] >= lo[2]) & (k[:, 2] <= hi[2])
    idx = np.flatnonzero(m)
    shape = tuple(int(v) for v in (hi - lo + 1))
    state = np.full(shape, -1, dtype=np.int8)
    cls = np.zeros(shape, dtype=np.int8)
    i = k[idx].astype(np.int64) - lo
    state[i[:, 0], i[:, 1], i[:, 2]] = np.where(sm.logodds[idx] >= sm.threshold, 1, 0).astype(
        np.int8
    )
    cls[i[:, 0], i[:, 1], i[:, 2]] = sm.classes[idx]
    return DenseVoxels(sm.res, lo, state, cls)


def clearance_struct(clearance: float, res: float) -> NDArray[np.int64]:
    """Voxel offsets ``(S, 3)`` whose cube comes closer than ``clearance`` to a voxel's centre.

    A candidate keeps ``clearance`` when every point of every voxel cube that is not known free
    (occupied or unknown) is at least ``clearance`` away from it; the default (one voxel) thus
    needs exactly its 26 neighbours known free, as the reference code did.
    """
    if clearance <= 0:
        return np.zeros((0, 3), dtype=np.int64)
    r = int(math.ceil(clearance / res + 0.5))
    ax = np.arange(-r, r + 1, dtype=np.int64)
    o = np.stack(np.meshgrid(ax, ax, ax, indexing="ij"), axis=-1).reshape(-1, 3)
    gap = np.maximum(np.abs(o) - 0.5, 0.0) * res
    near = np.sqrt((gap**2).sum(axis=1)) < clearance - 1e-9
    return o[near]


def altitude_reference(sm: SiteMap, cfg: ViewConfig) -> tuple[float, str]:
    """Height that ``min_alt``/``max_alt`` count from: home ``p_map`` z, else the take-off z."""
    if sm.home is not None:
        return float(sm.home.p_map[2]), "home"
    takeoff = cfg.start if cfg.start is not None else sm.takeoff
    if takeoff is not None:
        return float(takeoff[2]), "takeoff"
    if cfg.min_alt is not None or cfg.max_alt is not None:
        raise PlanError(
            "the map has neither a geo home nor a take-off position to measure --min-alt/--max-alt "
            "from; pass --start x,y,z"
        )
    return 0.0, "map origin"


def viewpoint_stage(
    dv: DenseVoxels, cfg: ViewConfig, clearance: float, alt_ref: float
) -> NDArray[np.int8]:
    """Stage every voxel of ``dv`` passes as a viewpoint (0 not known free .. 5 all tests; the
    take-off test, 4, is :func:`find_candidates`')."""
    from gatsbi_cli.inspect import view_kernels as K

    res = dv.res
    nx, ny, nz = dv.shape
    stage = np.full(dv.shape, K.VP_NOT_FREE, dtype=np.int8)
    free = dv.state == STATE_FREE
    stage[free] = K.VP_ALTITUDE
    zc = (dv.origin_key[2] + np.arange(nz) + 0.5) * res - alt_ref
    alt_ok = np.ones(nz, dtype=bool)
    if cfg.min_alt is not None:
        alt_ok &= zc >= cfg.min_alt - 1e-9
    if cfg.max_alt is not None:
        alt_ok &= zc <= cfg.max_alt + 1e-9
    stage[free & alt_ok[None, None, :]] = K.VP_KEEP_OUT
    inside = np.zeros(dv.shape, dtype=bool)
    for lo, hi in cfg.keep_out:
        sl = []
        for a in range(3):
            c = (dv.origin_key[a] + np.arange(dv.shape[a]) + 0.5) * res
            ok = np.flatnonzero((c >= lo[a]) & (c <= hi[a]))
            sl.append(slice(int(ok[0]), int(ok[-1]) + 1) if ok.size else slice(0, 0))
        inside[sl[0], sl[1], sl[2]] = True
    stage[(stage == K.VP_KEEP_OUT) & ~inside] = K.VP_CLEARANCE
    struct = clearance_struct(clearance, res)
    # clearance counts from every voxel that is not known free: occupied or unknown (as the
    # route stage's safety check does); outside the box is unknown
    near = K.dilate(~free, free, struct) if len(struct) else np.zeros(dv.shape, bool)
    stage[(stage == K.VP_CLEARANCE) & ~near] = K.VP_OK
    return stage


def bridge_clusters(
    sm: SiteMap, cfg: ViewConfig
) -> tuple[NDArray[np.int64], NDArray[np.int64], NDArray[np.float64], int]:
    """Bridge voxel keys ``(B, 3)``, their cluster ``(B,)``, cluster centres ``(C, 3)``, V_BI count."""
    if not sm.segmented:
        raise PlanError(
            "the map is not segmented (no bridge voxels marked); run "
            "'gatsbi segment MAP --box x0,y0,z0:x1,y1,z1 -o MAP' or map with "
            "--bridge-topic/--bridge-label-field first"
        )
    if len(sm.keys) == 0:
        raise PlanError("the map holds no known voxels; map a log with scans inside pose coverage")
    assert sm.classes is not None
    occ = sm.occupied
    n_inspected = int(((sm.classes == CLASS_INSPECTED) & occ).sum())
    bkeys = sm.keys[(sm.classes == CLASS_BRIDGE) & occ].astype(np.int64)
    if len(bkeys) == 0:
        raise PlanError(
            f"the map has no bridge voxel left to inspect ({n_inspected} already inspected); "
            "check the segmentation ('gatsbi segment --box ...')"
        )
    res = sm.res
    if cfg.inspect_res is None:
        ckeys = bkeys
        cres = res
    else:
        if cfg.inspect_res < res - 1e-9:
            raise UsageError(
                f"--inspect-res {cfg.inspect_res!r} is finer than the map resolution {res!r}; "
                f"use a cell size >= {res!r}"
            )
        ckeys = keys_of(centers_of(bkeys, res), cfg.inspect_res)
        cres = cfg.inspect_res
    uniq, inv = np.unique(ckeys, axis=0, return_inverse=True)
    return bkeys, inv.reshape(-1).astype(np.int64), centers_of(uniq, cres), n_inspected


def find_candidates(sm: SiteMap, cfg: ViewConfig) -> Candidates:
    """Every cluster's viewpoints (after thinning) and the reason for clusters without any."""
    from gatsbi_cli.inspect import view_kernels as K

    timings: dict[str, float] = {}
    t0 = time.perf_counter()
    res = sm.res
    bkeys, bcluster, ccenter, _ = bridge_clusters(sm, cfg)
    n_clusters = len(ccenter)
    clearance = cfg.clearance_for(res)
    alt_ref, _ = altitude_reference(sm, cfg)

    tables = [offset_table(d, res, cfg) for d in range(6)]
    no_gimbal = offset_table(
        0, res, ViewConfig(cfg.view_min, cfg.view_max, cfg.cone_deg, gimbal_pitch=(-90, 90))
    )
    if len(no_gimbal.offsets) == 0:
        raise UsageError(
            f"--view {cfg.view_min!r}:{cfg.view_max!r} with --cone {cfg.cone_deg!r} contains no voxel "
            f"centre at map resolution {res!r}; widen the band or the cone"
        )
    margin = int(math.ceil((cfg.view_max + clearance) / res)) + 2
    dv = dense_box(sm, bkeys.min(axis=0) - margin, bkeys.max(axis=0) + margin)
    timings["grid_s"] = time.perf_counter() - t0

    t1 = time.perf_counter()
    stage = viewpoint_stage(dv, cfg, clearance, alt_ref)
    from gatsbi_cli.motion.reach import sealed_voxels  # viewpoints the take-off cannot reach

    start_of = functools.partial(start_position, sm, cfg, clearance, alt_ref, dv)
    stage[sealed_voxels(sm, dv, stage == K.VP_OK, start_of, clearance, cfg, alt_ref)] = K.VP_SEALED
    timings["viewpoint_tests_s"] = time.perf_counter() - t1

    t2 = time.perf_counter()
    bidx = bkeys - dv.origin_key
    tab_len = np.array([len(t.offsets) for t in tables], dtype=np.int64)
    fv: list[NDArray[np.int64]] = []
    fd: list[NDArray[np.int64]] = []
    exposed_any = np.zeros(n_clusters, dtype=bool)
    for d in range(6):
        nb = bidx + FACE_NORMALS[d]
        exposed = np.flatnonzero(dv.state[nb[:, 0], nb[:, 1], nb[:, 2]] != STATE_OCCUPIED)
        exposed_any[bcluster[exposed]] = True
        if tab_len[d] and exposed.size:
            fv.append(exposed)
            fd.append(np.full(exposed.size, d, dtype=np.int64))
    face_b = np.concatenate(fv) if fv else np.zeros(0, np.int64)
    face_dir = np.concatenate(fd) if fd else np.zeros(0, np.int64)
    # the kernel wants faces sorted by (cluster, direction) with a pointer per pair
    grouped = np.lexsort((face_dir, bcluster[face_b]))
    face_b, face_dir = face_b[grouped], face_dir[grouped]
    slot = bcluster[face_b] * 6 + face_dir
    face_ptr = np.searchsorted(slot, np.arange(6 * n_clusters + 1)).astype(np.int64)
    total = int(tab_len[face_dir].sum())
    if total > MAX_PAIRS:
        raise PlanError(
            f"{total} face/viewpoint pairs to test exceed {MAX_PAIRS}; use a coarser map, a "
            "narrower --view band or --cone"
        )
    tab_off = np.concatenate([t.offsets for t in tables]).astype(np.int64).reshape(-1, 3)
    tab_dir = np.repeat(np.arange(6, dtype=np.int64), tab_len)
    tab_dist = np.concatenate([t.distance for t in tables])
    tab_angle = np.concatenate([t.angle for t in tables])
    tab_yaw = np.concatenate([t.yaw for t in tables])
    tab_pitch = np.concatenate([t.pitch for t in tables])
    # best view first: smallest angle off the normal, then distance, then direction/row
    row_order = np.lexsort((np.arange(len(tab_off)), tab_dist, tab_angle)).astype(np.int64)
    auto = cfg.max_candidates is None
    passable = dv.state == STATE_FREE
    if cfg.unknown_is_free:
        passable |= dv.state == STATE_UNKNOWN
    # every visible voxel per cluster, best view first; thinning follows once the cap is known
    cl, lin, f_of, t_of, reach, n_vis, n_los = K.search_clusters(
        dv.state,
        np.ascontiguousarray(passable).reshape(-1),
        stage,
        np.ascontiguousarray(bidx[face_b]),
        face_ptr,
        np.ascontiguousarray(tab_off),
        tab_dir,
        row_order,
    )
    timings["line_of_sight_s"] = time.perf_counter() - t2

    t3 = time.perf_counter()
    has = n_vis > 0
    cap = auto_max_candidates(int(has.sum())) if auto else int(cfg.max_candidates or 0)
    vp = np.column_stack(np.unravel_index(lin, dv.shape)).astype(np.int64).reshape(-1, 3)
    if cap > 0:
        starts = np.searchsorted(cl, np.arange(n_clusters + 1)).astype(np.int64)
        sel = K.farthest_points(vp.astype(np.float64), starts, int(cap))
    else:
        sel = np.arange(len(cl))
    timings["select_s"] = time.perf_counter() - t3

    args = (dv, bidx, bcluster, cfg, ~has, np.ascontiguousarray(passable).reshape(-1), stage)
    reason = _cluster_reasons(has, exposed_any, reach, tables, args)
    fdir = face_dir[f_of[sel]]
    voxel = dv.centers(bidx[face_b[f_of[sel]]])
    t_sel = t_of[sel]
    return Candidates(
        position=dv.centers(vp[sel]),
        cluster=cl[sel].astype(np.int64),
        voxel=voxel,
        aim=voxel + 0.5 * res * FACE_NORMALS[fdir],
        face=fdir.astype(np.int64),
        yaw=tab_yaw[t_sel],
        pitch=tab_pitch[t_sel],
        distance=tab_dist[t_sel],
        angle=tab_angle[t_sel],
        cluster_center=ccenter,
        cluster_voxels=np.bincount(bcluster, minlength=n_clusters).astype(np.int64),
        reason=reason,
        candidates_found=int(n_vis.sum()),
        sight_lines=int(n_los.sum()),
        max_candidates=int(cap),
        clearance=clearance,
        timings=timings,
        grid=dv,
    )


def _cluster_reasons(
    has: NDArray[np.bool_],
    exposed_any: NDArray[np.bool_],
    reach: NDArray[np.int8],
    tables: list[OffsetTable],
    args: tuple[Any, ...],
) -> list[str]:
    """Per cluster: '' when it has candidates, else the reason (see the module docstring)."""
    needs_up = _seen_with_full_gimbal(5, tables[5], *args)
    needs_down = _seen_with_full_gimbal(4, tables[4], *args)
    reason: list[str] = []
    for c in range(len(has)):
        if has[c]:
            reason.append("")
        elif not exposed_any[c]:
            reason.append(REASON_BURIED)
        elif needs_up[c]:
            reason.append(REASON_UP)
        elif needs_down[c]:
            reason.append(REASON_DOWN)
        elif reach[c] < 0:
            reason.append(REASON_GIMBAL)
        else:
            reason.append(STAGE_REASONS[int(reach[c])])
    return reason


def _seen_with_full_gimbal(
    d: int,
    table: OffsetTable,
    dv: DenseVoxels,
    bidx: NDArray[np.int64],
    bcluster: NDArray[np.int64],
    cfg: ViewConfig,
    lost: NDArray[np.bool_],
    passable: NDArray[np.bool_],
    stage: NDArray[np.int8],
) -> NDArray[np.bool_]:
    """Which ``lost`` clusters a camera free to pitch -90..90 would see through a face of
    direction ``d`` (4 top, 5 underside) that the configured gimbal range rules out entirely."""
    from gatsbi_cli.inspect import view_kernels as K

    n_clusters = len(lost)
    out = np.zeros(n_clusters, dtype=bool)
    if len(table.offsets) or not lost.any():
        return out
    full = offset_table(d, dv.res, dataclasses.replace(cfg, gimbal_pitch=(-90.0, 90.0)))
    if len(full.offsets) == 0:
        return out
    nb = bidx + FACE_NORMALS[d]
    face = np.flatnonzero(
        (dv.state[nb[:, 0], nb[:, 1], nb[:, 2]] != STATE_OCCUPIED) & lost[bcluster]
    )
    if face.size == 0:
        return out
    face = face[np.argsort(bcluster[face], kind="stable")]
    ptr = np.searchsorted(bcluster[face] * 6 + d, np.arange(6 * n_clusters + 1)).astype(np.int64)
    rows = np.lexsort((np.arange(len(full.offsets)), full.distance, full.angle)).astype(np.int64)
    *_, n_vis, _ = K.search_clusters(
        dv.state,
        passable,
        stage,
        np.ascontiguousarray(bidx[face]),
        ptr,
        np.ascontiguousarray(full.offsets.astype(np.int64)),
        np.full(len(full.offsets), d, dtype=np.int64),
        rows,
    )
    return np.asarray(n_vis > 0)


def start_position(
    sm: SiteMap,
    cfg: ViewConfig,
    clearance: float,
    alt_ref: float,
    grid: DenseVoxels | None = None,
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """The start vertex straight above the take-off, and the take-off point, both ``(3,)``.

    The start is the lowest height (the take-off height or ``min_alt``, else a voxel centre
    above it) where the point lies in a known free voxel, keeps ``clearance`` from every voxel cube
    that is not known free, is within the altitude limits and outside the keep-out boxes. ``grid``: a dense
    box of ``sm`` to cut the column from when it contains it (saves a pass over the map).
    """
    takeoff = cfg.start if cfg.start is not None else sm.takeoff
    if takeoff is None:
        raise PlanError("the map has no take-off position (first pose); pass --start x,y,z")
    t = np.asarray(takeoff, dtype=np.float64)
    res = sm.res
    z0 = float(t[2])
    if cfg.min_alt is not None:
        z0 = max(z0, alt_ref + cfg.min_alt)
    m = int(math.ceil(clearance / res)) + 1
    _, hi_all = sm.bounds_keys()
    k0 = keys_of(np.array([[t[0], t[1], z0]]), res)[0]
    top = max(int(hi_all[2]), int(k0[2])) + m
    if cfg.max_alt is not None:
        top = min(top, int(math.floor((alt_ref + cfg.max_alt) / res)))
    lo_key = np.array([k0[0] - m, k0[1] - m, k0[2] - m], dtype=np.int64)
    hi_key = np.array([k0[0] + m, k0[1] + m, max(top, int(k0[2])) + m], dtype=np.int64)
    if (
        grid is not None
        and np.all(lo_key >= grid.origin_key)
        and np.all(hi_key < grid.origin_key + np.asarray(grid.shape))
    ):
        a = lo_key - grid.origin_key
        b = hi_key - grid.origin_key + 1
        sl = (slice(a[0], b[0]), slice(a[1], b[1]), slice(a[2], b[2]))
        col = DenseVoxels(grid.res, lo_key, grid.state[sl], grid.cls[sl])
    else:
        col = dense_box(sm, lo_key, hi_key)
    zs = np.concatenate([[z0], (np.arange(k0[2], top + 1) + 0.5) * res])
    zs = zs[zs >= z0]
    if cfg.max_alt is not None:
        zs = zs[zs <= alt_ref + cfg.max_alt + 1e-9]
    pts = np.column_stack([np.full(len(zs), t[0]), np.full(len(zs), t[1]), zs])
    ok = col.state_at(pts) == STATE_FREE
    for lo, hi in cfg.keep_out:
        ok &= ~np.all((pts >= np.asarray(lo)) & (pts <= np.asarray(hi)), axis=1)
    # as for viewpoints: clearance from every voxel that is not known free (the column box is
    # grown by the clearance, and unknown outside the map)
    occ_idx = np.argwhere(col.state != STATE_FREE)
    if len(occ_idx) and clearance > 0:
        c = col.centers(occ_idx)
        for i in np.flatnonzero(ok):
            gap = np.maximum(np.abs(c - pts[i]) - 0.5 * res, 0.0)
            ok[i] = bool(np.sqrt((gap**2).sum(axis=1)).min() >= clearance - 1e-9)
            if ok[i]:
                break
    good = np.flatnonzero(ok)
    if good.size == 0:
        raise PlanError(
            f"no clear height above the take-off {[round(float(v), 3) for v in t]}: the column "
            f"needs known free space with {clearance:g} m clearance"
            + (" within the altitude limits" if cfg.max_alt is not None else "")
            + "; pass --start x,y,z inside mapped free space"
        )
    return pts[int(good[0])], t


__all__ = [
    "FACE_NAMES",
    "REASONS",
    "Candidates",
    "OffsetTable",
    "find_candidates",
    "start_position",
]

"""The online loop's mapper (LiDAR sweeps into the env and bridge grids, incrementally) and the
photo bookkeeping through the map (which bridge voxels a photo inspects)."""

from __future__ import annotations

import math
import time
from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import NDArray

from gatsbi_cli.geo import GeoHome
from gatsbi_cli.mission.coverage import camera_axes
from gatsbi_cli.sim.online_drone import Drone, acc_of
from gatsbi_cli.sim.online_types import MISS_STRIDE, OnlineConfig, Photo, pack_keys
from gatsbi_cli.sim.world import World
from gatsbi_cli.sitemap import SiteMap

if TYPE_CHECKING:
    from gatsbi_cli.sim.flight import SimScan
    from gatsbi_cli.sitemap import DenseVoxels


class Mapper:
    """Casts the LiDAR along the flown samples and inserts every kept sweep into the env grid (all
    returns) and the bridge grid (returns labelled bridge), as ``gatsbi map --bridge-label-field``."""

    def __init__(self, world: World, cfg: OnlineConfig, start_time: float) -> None:
        from gatsbi_cli.grid.occupancy import OccupancyGrid, SensorModel

        self.world = world
        self.cfg = cfg
        self.sensor = SensorModel()
        self.env = OccupancyGrid(cfg.res, self.sensor, cfg.max_range)
        self.bridge = OccupancyGrid(cfg.res, self.sensor, cfg.max_range)
        self.rng = np.random.default_rng(cfg.seed)
        self.period = 1.0 / cfg.lidar.rate_hz
        self.next_k = 0
        self.scans: list[SimScan] = []
        self.origins: list[tuple[float, float, float, float]] = []
        self.start_time = start_time
        self.bridge_points = 0
        # packed keys of every voxel a LiDAR return (within range) ever fell in
        self.hit_parts: list[NDArray[np.int64]] = []
        self.cast_s = 0.0  # wall seconds spent simulating the LiDAR (ray casting the true mesh)
        self.cast_cpu_s = 0.0  # and CPU seconds

    def scan_until(self, drone: Drone) -> int:
        """Cast every kept sweep that has completed by the drone's current time; returns how many."""
        from gatsbi_cli.sim.flight import SimScan, attitude
        from gatsbi_cli.sim.lidar import sweep

        t, p, yaw, _ = drone.arrays()
        acc = acc_of(t, p)
        lid = self.cfg.lidar
        C = lid.columns
        T_bl = lid.T_base_lidar()
        dirs = lid.directions().reshape(-1, 3)
        n = 0
        while (self.next_k + 1) * self.period <= t[-1] + 1e-9:
            k = self.next_k
            self.next_k += self.cfg.decimate
            times = k * self.period + np.arange(C) * (self.period / C)
            pc = np.column_stack([np.interp(times, t, p[:, i]) for i in range(3)])
            yc = np.interp(times, t, yaw)
            ac = np.column_stack([np.interp(times, t, acc[:, i]) for i in range(3)])
            R = attitude(yc, ac)
            t_cast, c_cast = time.perf_counter(), time.process_time()
            sw = sweep(self.world, lid, pc, R, self.rng)
            col = np.repeat(np.arange(C), lid.beams)
            R_ml = R @ T_bl[:3, :3]
            o = pc + np.einsum("cij,j->ci", R, T_bl[:3, 3])
            B = lid.beams
            pl = sw.points_lidar.reshape(C, B, 3)
            pts = (np.matmul(pl, R_ml.transpose(0, 2, 1)) + o[:, None, :]).reshape(-1, 3)
            ok = np.isfinite(pts[:, 0])
            # a ray without any return (not a drop-out) saw nothing within the sensor's range:
            # clear it up to miss_range (every MISS_STRIDE-th column): the planners need the
            # free space near the bridge, not the whole sky
            miss = ~sw.hit & (col % MISS_STRIDE == 0)
            reach = min(self.cfg.max_range, self.cfg.miss_range)
            far_l = dirs.reshape(C, B, 3) * reach
            far = (np.matmul(far_l, R_ml.transpose(0, 2, 1)) + o[:, None, :]).reshape(-1, 3)
            origin = o[0]
            self.cast_s += time.perf_counter() - t_cast
            self.cast_cpu_s += time.process_time() - c_cast
            self.env.insert_scan(pts[ok], origin)
            if miss.any():
                # cleared, never marked: a ray that returned nothing has no end point
                self.env.clear_rays(far[miss], origin, reach)
            ret = ok & (np.linalg.norm(pts - origin, axis=1) <= self.cfg.max_range)
            self.hit_parts.append(self._codes(pts[ret]))
            b = ok & (sw.label == 1)
            if b.any():
                self.bridge.insert_scan(pts[b], origin)
                self.bridge_points += int((b & ret).sum())
            keep = sw.hit
            self.scans.append(
                SimScan(
                    stamp=self.start_time + k * self.period,
                    points_lidar=sw.points_lidar[keep].astype(np.float32),
                    intensity=sw.intensity[keep],
                    ring=sw.ring[keep],
                    label=sw.label[keep],
                    time=sw.time[keep],
                )
            )
            x, y, z = (float(v) for v in origin)
            self.origins.append((self.start_time + k * self.period, x, y, z))
            n += 1
        return n

    def _codes(self, pts: NDArray[np.float64]) -> NDArray[np.int64]:
        from gatsbi_cli.sitemap import keys_of

        # the grid keys the float32 points it is given (floor(x * (1 / res)))
        return np.unique(
            pack_keys(keys_of(pts.astype(np.float32).astype(np.float64), self.cfg.res))
        )

    @staticmethod
    def _merged(parts: list[NDArray[np.int64]]) -> NDArray[np.int64]:
        """The union of ``parts`` (sorted packed keys), kept as one part."""
        if len(parts) > 1:
            parts[:] = [np.unique(np.concatenate(parts))]
        return parts[0] if parts else np.zeros(0, dtype=np.int64)

    def obstacle_map(self, sm: SiteMap) -> SiteMap:
        """``sm`` for motion planning: every voxel a LiDAR return ever fell in is occupied, even
        where later rays carved its log-odds below the threshold.

        A thin deck flange seen at a grazing angle is the case: rays that pass just above its top
        surface, inside the voxel the surface is in, clear that voxel miss by miss (and rays from
        below clear the one under it), and the map's top drops by a voxel or more: the box
        girder's 60-minute flight passed 0.65 m over the deck's top where the map, so carved,
        held its top 0.6 m lower. The route stage keeps its clearance from these voxels too. The
        photo judge and the planner's sight lines keep the map as mapped (a return scattered
        into the voxel in front of a face must not hide the face).
        """
        import dataclasses

        lo = _sticky(sm.keys, sm.logodds, self._merged(self.hit_parts), sm.threshold)
        return sm if lo is sm.logodds else dataclasses.replace(sm, logodds=lo)

    def snapshot(
        self, home: GeoHome, takeoff: NDArray[np.float64], inspected: NDArray[np.int64]
    ) -> SiteMap:
        """The current map as a segmented SiteMap (bridge grid), with ``inspected`` keys as V_BI."""
        from gatsbi_cli.segment import SegmentConfig, segment_map
        from gatsbi_cli.sitemap import SiteMap

        keys, lo = self.env.to_arrays()
        bkeys, blo = self.bridge.to_arrays()
        s = self.sensor
        sm = SiteMap(
            res=self.cfg.res,
            keys=keys,
            logodds=lo,
            bridge_keys=bkeys,
            bridge_logodds=blo,
            trajectory=np.asarray(self.origins, dtype=np.float64).reshape(-1, 4),
            home=home,
            takeoff=(float(takeoff[0]), float(takeoff[1]), float(takeoff[2])),
            params={
                "res": self.cfg.res,
                "max_range": self.cfg.max_range,
                "sensor_logodds": {
                    "hit": s.hit_log,
                    "miss": s.miss_log,
                    "clamp_min": s.clamp_min_log,
                    "clamp_max": s.clamp_max_log,
                    "threshold": s.threshold_log,
                },
                "bridge_source": "labels",
            },
            source="gatsbi simulate",
            threshold=s.threshold_log,
        )
        return with_inspected(segment_map(sm, SegmentConfig(use_bridge_grid=True)), inspected)


def _sticky(
    keys: NDArray[np.int32], lo: NDArray[np.float32], hits: NDArray[np.int64], threshold: float
) -> NDArray[np.float32]:
    """Log-odds ``lo`` of ``keys`` with every voxel in ``hits`` (sorted packed keys) raised to
    at least ``threshold`` (occupied)."""
    if len(hits) == 0 or len(keys) == 0:
        return lo
    c = pack_keys(keys.astype(np.int64))
    pos = np.minimum(np.searchsorted(hits, c), len(hits) - 1)
    up = (hits[pos] == c) & (lo < threshold)
    if not up.any():
        return lo
    out = lo.copy()
    out[up] = np.float32(threshold)
    return out


def with_inspected(sm: SiteMap, inspected: NDArray[np.int64]) -> SiteMap:
    """``sm`` (segmented) with the bridge voxels of packed keys ``inspected`` classed V_BI."""
    import dataclasses

    from gatsbi_cli.sitemap import CLASS_BRIDGE, CLASS_INSPECTED

    assert sm.classes is not None
    if len(inspected) == 0:
        return sm
    cls = sm.classes.copy()
    hit = np.isin(pack_keys(sm.keys), inspected) & (cls == CLASS_BRIDGE)
    cls[hit] = CLASS_INSPECTED
    seg = dict(sm.segment)
    seg["counts"] = {
        **seg.get("counts", {}),
        "bridge": int((cls == CLASS_BRIDGE).sum()),
        "inspected": int((cls == CLASS_INSPECTED).sum()),
    }
    return dataclasses.replace(sm, classes=cls, segment=seg)


def photo_inspects(
    dense: DenseVoxels,
    bridge_keys: NDArray[np.int64],
    cam: NDArray[np.float64],
    yaw: float,
    pitch: float,
    cfg: OnlineConfig,
) -> NDArray[np.bool_]:
    """Which bridge voxels ``(B, 3)`` keys one photo inspects, in the map ``dense`` (DenseVoxels).

    A voxel is inspected when one of its exposed faces (the neighbour is not occupied) has its
    centre inside the camera's field of view, at a distance in ``[view_min, view_max]``, within
    ``max_incidence`` of the face normal (the covering planner's rule, so a photo planned to see a
    face counts it), and the line of sight from the camera to the face centre
    crosses no occupied voxel and no unknown voxel farther than one voxel from the face.
    """
    from gatsbi_cli.inspect import FACE_NORMALS
    from gatsbi_cli.sitemap import STATE_FREE, STATE_OCCUPIED

    res = dense.res
    bk = np.asarray(bridge_keys, dtype=np.int64).reshape(-1, 3)
    out = np.zeros(len(bk), dtype=np.bool_)
    if len(bk) == 0:
        return out
    c = (bk + 0.5) * res
    near = np.linalg.norm(c - cam, axis=1) <= cfg.view_max + res
    if not near.any():
        return out
    idx = np.flatnonzero(near)
    f_ax, r_ax, u_ax = camera_axes(yaw, pitch)
    th = math.tan(math.radians(cfg.camera.hfov_deg / 2))
    tv = math.tan(math.radians(cfg.camera.vfov_deg / 2))
    cos_cone = math.cos(math.radians(cfg.max_incidence)) - 1e-9
    for n in FACE_NORMALS.astype(np.float64):
        cc = c[idx]
        exposed = dense.state_at(cc + n * res) != STATE_OCCUPIED
        F = cc + 0.5 * res * n
        v = cam - F
        d = np.linalg.norm(v, axis=1)
        ok = exposed & (d >= cfg.view_min - 1e-9) & (d <= cfg.view_max + 1e-9)
        ok &= (v @ n) >= cos_cone * d
        w = -v
        z = w @ f_ax
        ok &= (z > 0) & (np.abs(w @ r_ax) <= th * z) & (np.abs(w @ u_ax) <= tv * z)
        sel = np.flatnonzero(ok & ~out[idx])
        if len(sel) == 0:
            continue
        step = res / 3.0
        k = int(math.ceil(float(d[sel].max()) / step))
        s = np.arange(1, k + 1) * step  # metres from the face centre
        pts = F[sel, None, :] + (v[sel] / d[sel, None])[:, None, :] * s[None, :, None]
        st = dense.state_at(pts.reshape(-1, 3)).reshape(len(sel), k)
        inside = s[None, :] < d[sel, None] - 1e-6
        bad = inside & ((st == STATE_OCCUPIED) | ((st != STATE_FREE) & (s[None, :] > res)))
        clear = ~bad.any(axis=1)
        out[idx[sel[clear]]] = True
    return out


def bridge_voxel_keys(sm: SiteMap) -> NDArray[np.int64]:
    from gatsbi_cli.sitemap import CLASS_BRIDGE

    assert sm.classes is not None
    return np.asarray(sm.keys[(sm.classes == CLASS_BRIDGE) & sm.occupied], dtype=np.int64)


def mark_photos(
    sm: SiteMap, photos: list[Photo], cfg: OnlineConfig, before: SiteMap | None = None
) -> NDArray[np.int64]:
    """Packed keys of the V_BN voxels of ``sm`` the photos inspected (plus each photo's planned
    target).

    ``before``: the map the round was planned on. A photo is taken while the map grows from
    ``before`` to ``sm``; a voxel it inspects in either map (and that is still V_BN in ``sm``)
    counts. Judging on ``sm`` alone loses voxels whose neighbourhood the later sweeps of the
    round changed (a new occupied neighbour that covers the face, a new unknown voxel on the
    line of sight): those were then planned again and again (measured on the box girder: up to
    45 % of a round's planned voxels).
    """
    bk = bridge_voxel_keys(sm)
    if len(bk) == 0 or not photos:
        return np.zeros(0, dtype=np.int64)
    packed = pack_keys(bk)
    order = np.argsort(packed)
    # per map: its dense grid, the V_BN keys of ``sm`` it holds as bridge, their index in ``bk``
    maps: list[tuple[DenseVoxels, NDArray[np.int64], NDArray[np.int64]]] = []
    for m_sm in (sm, before):
        if m_sm is None:
            continue
        k = bridge_voxel_keys(m_sm)
        if m_sm is not sm:
            k = k[np.isin(pack_keys(k), packed)]
        if len(k) == 0:
            continue
        m = int(math.ceil(cfg.view_max / m_sm.res)) + 2
        dense = m_sm.dense(lo_key=k.min(axis=0) - m, hi_key=k.max(axis=0) + m)
        idx = order[np.searchsorted(packed[order], pack_keys(k))]
        maps.append((dense, k, idx))
    seen = np.zeros(len(bk), dtype=np.bool_)
    for ph in photos:
        n0 = int(seen.sum())
        for dense, k, idx in maps:
            seen[idx[photo_inspects(dense, k, ph.position, ph.yaw, ph.pitch, cfg)]] = True
        if ph.target_voxel is not None:
            tk = pack_keys(np.floor(ph.target_voxel[None, :] / sm.res).astype(np.int64))
            seen |= packed == tk[0]
        ph.new_voxels = int(seen.sum()) - n0
    return np.asarray(packed[seen], dtype=np.int64)


def unfree_samples(sm: SiteMap, p: NDArray[np.float64], cfg: OnlineConfig) -> int:
    """Flown samples (this round) whose voxel the map of the round did not hold known free."""
    from gatsbi_cli.sitemap import STATE_FREE

    if len(p) == 0:
        return 0
    from gatsbi_cli.sitemap import keys_of

    k = keys_of(p, sm.res)
    lo, hi = k.min(axis=0), k.max(axis=0)
    dense = sm.dense(lo_key=lo, hi_key=hi)
    return int((dense.state_at(p) != STATE_FREE).sum())

"""``build_map``: a recorded log -> :class:`~gatsbi_cli.sitemap.SiteMap` (env grid + bridge grid).

As in the GATSBI paper two grids are built from the same scans: the environment grid from
every point, and the bridge grid from the bridge points only, either from a second cloud topic
that carries already-segmented bridge points (``bridge_topic``) or from per-point labels
(``bridge_label_field`` + ``bridge_labels``). Both use the same sensor origins, sensor model
and ranges. ``gatsbi segment`` later calls an environment voxel "bridge" when it is occupied in
both grids.
"""

from __future__ import annotations

import dataclasses
import math
import os
import time
from collections.abc import Iterable, Iterator, Sequence
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any, Protocol, TypeVar

import numpy as np
from numpy.typing import ArrayLike, NDArray

from gatsbi_cli.errors import LogError, MapError, UsageError
from gatsbi_cli.fileio import available_memory, gib
from gatsbi_cli.geo import GeoHome
from gatsbi_cli.grid.occupancy import (
    BLOCK,
    BLOCK_VOXELS,
    SCAN_MASK_WORDS,
    TREE_MAX,
    OccupancyGrid,
    SensorModel,
)
from gatsbi_cli.sitemap import SiteMap

if TYPE_CHECKING:
    from gatsbi_cli.logs.source import LogSource

T = TypeVar("T")


class ProgressFn(Protocol):
    """A progress display around a loop: ``progress(items, label, length)`` yields ``items``
    unchanged while it shows ``label`` and how far through ``length`` (None: unknown) it is."""

    def __call__(self, items: Iterable[T], label: str, length: int | None, /) -> Iterable[T]: ...


@dataclass(frozen=True)
class MapConfig:
    """Options of ``gatsbi map`` (OctoMap defaults; ranges in metres, start/end in seconds from log start)."""

    res: float = 0.5
    max_range: float = 40.0
    min_range: float = 0.0
    prob_hit: float = 0.7
    prob_miss: float = 0.4
    clamp_min: float = 0.1192
    clamp_max: float = 0.971
    threshold: float = 0.5
    cloud_topic: str | None = None
    pose_topic: str | None = None
    bridge_topic: str | None = None
    bridge_label_field: str | None = None
    bridge_labels: tuple[int, ...] = ()
    start: float | None = None
    end: float | None = None
    extrinsic: tuple[float, float, float, float, float, float] | None = None

    def __post_init__(self) -> None:
        if not (isinstance(self.res, (int, float)) and math.isfinite(self.res) and self.res > 0):
            raise MapError(
                f"resolution {self.res!r} must be a positive number of metres, e.g. --res 0.5"
            )
        if not (math.isfinite(self.min_range) and self.min_range >= 0):
            raise MapError(f"min range {self.min_range!r} must be >= 0 metres")
        if not (math.isfinite(self.max_range) and self.max_range > self.min_range):
            raise MapError(
                f"max range {self.max_range!r} must be greater than the min range {self.min_range!r}"
            )
        if self.bridge_topic and self.bridge_label_field:
            raise MapError(
                "choose one bridge source: --bridge-topic or --bridge-label-field/--bridge-label, not both"
            )
        if self.bridge_label_field and not self.bridge_labels:
            raise MapError(
                f"--bridge-label-field {self.bridge_label_field!r} needs the bridge label values, e.g. --bridge-label 1"
            )
        if self.bridge_labels and not self.bridge_label_field:
            raise MapError(
                f"--bridge-label {list(self.bridge_labels)!r} needs --bridge-label-field, e.g. label"
            )
        if self.start is not None and self.end is not None and self.end <= self.start:
            raise MapError(f"--end {self.end!r} must be after --start {self.start!r}")
        self.sensor()  # validate the sensor model now

    def sensor(self) -> SensorModel:
        """The OctoMap sensor model of these options.

        Returns
        -------
        SensorModel
            Hit and miss probabilities and the clamping bounds as log-odds.
        """
        return SensorModel(
            self.prob_hit, self.prob_miss, self.clamp_min, self.clamp_max, self.threshold
        )

    def to_json(self) -> dict[str, Any]:
        """The options as written into the map's ``params`` and ``params.json``.

        Returns
        -------
        dict
            One key per field, JSON-ready.
        """
        d = asdict(self)
        d["bridge_labels"] = list(self.bridge_labels)
        d["extrinsic"] = list(self.extrinsic) if self.extrinsic is not None else None
        return d


@dataclass
class MapStats:
    """What ``build_map`` did (filled in as it goes)."""

    scans: int = 0
    placed: int = 0
    skipped: int = 0
    points: int = 0
    bridge_scans: int = 0
    bridge_points: int = 0
    clipped: int = 0
    time_s: float = 0.0
    log: dict[str, Any] = field(default_factory=dict)


def _insert_bridge_topic(
    src: LogSource,
    cfg: MapConfig,
    wrap: ProgressFn,
    grids: tuple[OccupancyGrid, OccupancyGrid],
    dp: NDArray[np.float64],
    budget: float,
    st: MapStats,
) -> None:
    """Every scan of ``cfg.bridge_topic`` into the bridge grid (``grids``: env, bridge)."""
    env, bridge = grids
    for scan in wrap(
        iter(
            src.iter_scans(
                cloud_topic=cfg.bridge_topic,
                pose_topic=cfg.pose_topic,
                extrinsic=cfg.extrinsic,
                start=cfg.start,
                end=cfg.end,
            )
        ),
        "mapping bridge scans",
        _scan_count(src, cfg.bridge_topic),
    ):
        pts = _shifted_points(scan.points, dp)
        origin = np.asarray(scan.origin, dtype=np.float64).reshape(3) + dp
        check_origin(origin, cfg.res)
        bridge.insert_scan(pts, origin)
        _check_memory(env.reserved_bytes + bridge.reserved_bytes, budget, "the bridge scans", cfg)
        st.bridge_points += len(pts)
        st.bridge_scans += 1


def _shifted_points(points: ArrayLike, dp: NDArray[np.float64]) -> NDArray[np.float64]:
    """A scan's ``points (N, 3)`` plus ``dp (3,)``, in a new array (the same sums as
    ``points + dp``; the caller's scan is left as it is)."""
    pts = np.array(points, dtype=np.float64).reshape(-1, 3)
    for a in range(3):  # a column at a time (a broadcast over rows of 3 is a slow loop)
        pts[:, a] += dp[a]
    return pts


def _log_counts(st: MapStats, src: object, n_placed: int) -> None:
    """Copy the log reader's ``last_stats`` counts into ``st``."""
    last = dict(getattr(src, "last_stats", {}) or {})
    st.log = last
    st.scans = int(last.get("scans", n_placed))
    st.placed = int(last.get("placed", n_placed))
    st.skipped = int(last.get("skipped_no_pose", st.scans - st.placed))


def _passthrough(items: Iterable[T], label: str, length: int | None, /) -> Iterable[T]:
    return items


def _scan_count(src: Any, topic: str | None) -> int | None:
    """Best-effort number of messages of the cloud topic, for the progress bar (from the log's
    index: describing the whole log for it would read the TF topics once more)."""
    try:
        info = src.topics.get(topic if topic is not None else src.choose_cloud_topic(None))
    except Exception:  # noqa: BLE001 - a progress bar length is never worth failing for
        return None
    return None if info is None else int(info.count)
    return None


def _other_cloud(src: Any, bridge_topic: str | None) -> str | None:
    """With ``--bridge-topic`` and no ``--cloud-topic``: the one other PointCloud2 topic, if the
    log has exactly two (the bridge cloud and the full cloud); else None (the reader decides)."""
    if not bridge_topic:
        return None
    try:
        clouds = [t["name"] for t in src.describe()["topics"] if "PointCloud2" in str(t["type"])]
    except Exception:  # noqa: BLE001 - fall back to the reader's own topic choice and message
        return None
    others = [t for t in clouds if t != bridge_topic]
    return others[0] if bridge_topic in clouds and len(others) == 1 else None


def _label_mask(
    fields: dict[str, NDArray[Any]], name: str, labels: Sequence[int], n: int
) -> NDArray[np.bool_]:
    if name not in fields:
        have = ", ".join(sorted(fields)) or "none"
        raise MapError(
            f"--bridge-label-field {name!r} is not a field of the clouds (fields: {have})"
        )
    lab = np.asarray(fields[name]).reshape(-1)
    if len(lab) != n:
        raise MapError(f"label field {name!r} has {len(lab)} values for {n} points")
    return np.isin(lab, np.asarray(list(labels)))


#: Bytes one allocated 16^3 block costs: log-odds, scan bits (updated and freed masks), tag,
#: key, hash slots.
BLOCK_BYTES = BLOCK_VOXELS * 4 + SCAN_MASK_WORDS * 8 + 8 + 8 + 4 * 4
#: Share of the available memory a map may take (the rest: the process, the log reader).
MEMORY_SHARE = 0.7


def check_origin(origin: NDArray[np.float64], res: float) -> None:
    """Refuse a sensor origin outside the key range (65,536 voxels per axis around 0).

    Parameters
    ----------
    origin : ndarray, shape (3,)
        Sensor position, map frame, metres.
    res : float
        Voxel size, metres.

    Raises
    ------
    MapError
        The origin lies outside the range the 16-bit keys can hold at ``res``.
    """
    reach = float(np.max(np.abs(origin)))
    half = TREE_MAX * res
    if reach >= half:
        raise UsageError(
            f"a sensor pose lies {reach:.6g} m from the map origin, outside the "
            f"±{half:.6g} m that --res {res:g} covers (65,536 voxels per axis); "
            f"use --res of at least {reach / TREE_MAX * 1.05:.3g} m"
        )


def _distinct(block_keys: NDArray[np.float64]) -> int:
    """Number of distinct rows of float block keys ``(N, 3)`` (packed into one int64 each)."""
    k = np.clip(block_keys, -(2**20), 2**20 - 1).astype(np.int64) + 2**20
    # sorted, not np.unique: that imports numpy.ma (tens of ms) on the map's first scan
    s = np.sort(k[:, 0] << 42 | k[:, 1] << 21 | k[:, 2])
    return int(np.count_nonzero(s[1:] != s[:-1])) + 1 if s.size else 0


def estimate_scan_bytes(
    points: NDArray[np.float64],
    origin: NDArray[np.float64],
    cfg: MapConfig,
    max_rays: int = 8192,
    max_shells: int = 48,
) -> int:
    """Estimated map memory (bytes) one scan needs at ``cfg.res``, computed before building.

    Blocks (16^3 voxels, ``BLOCK_BYTES`` each) within ``2 sqrt(3)`` block edges of each other
    in range cannot be the same block, so the distinct blocks the rays cross on spheres that far
    apart around the origin add up (a lower bound); up to ``max_shells`` spheres are sampled and
    the sum scaled to all of them, with at most ``max_rays`` rays (fewer rays, fewer blocks).
    The end points' distinct blocks bound it from below too.

    Parameters
    ----------
    points : ndarray, shape (N, 3)
        The scan's end points, map frame.
    origin : ndarray, shape (3,)
        The sensor position.
    cfg : MapConfig
        Resolution and ranges.
    max_rays, max_shells : int
        Sampling limits of the estimate.

    Returns
    -------
    int
        Bytes, a lower bound.
    """
    p = np.asarray(points, dtype=np.float64).reshape(-1, 3)
    o = np.asarray(origin, dtype=np.float64).reshape(3)
    if len(p) == 0:
        return 0
    v = p - o
    d = np.linalg.norm(v, axis=1)
    keep = np.isfinite(d) & (d >= cfg.min_range) & (d > 0)
    if not keep.any():
        return 0
    v, d = v[keep], d[keep]
    if len(d) > max_rays:
        idx = np.random.default_rng(0).choice(len(d), max_rays, replace=False)
        v, d = v[idx], d[idx]
    u = v / d[:, None]
    reach = np.minimum(d, cfg.max_range)
    edge = BLOCK * cfg.res
    spacing = 2.0 * math.sqrt(3.0) * edge
    n_shells = int(float(reach.max()) // spacing)
    blocks = 1.0
    if n_shells >= 1:
        shells = np.linspace(1, n_shells, min(n_shells, max_shells)).round().astype(int)
        picked = sorted(set(shells.tolist()))
        total = 0
        for k in picked:
            r = k * spacing
            hit = reach >= r
            total += _distinct(np.floor((o + u[hit] * r) / edge))
        blocks = max(blocks, total * n_shells / len(picked))
    ends = d <= cfg.max_range
    if ends.any():
        blocks = max(blocks, float(_distinct(np.floor((o + v[ends]) / edge))))
    return int(blocks * BLOCK_BYTES)


def _check_memory(need: float, budget: float, what: str, cfg: MapConfig) -> None:
    if need > budget:
        raise UsageError(
            f"the map at --res {cfg.res:g} m would not fit in memory: {what} needs at least "
            f"{gib(need)}, {gib(budget)} available; use a coarser --res (default 0.5 m) or a "
            "shorter --max-range"
        )


def _empty_map_error(source: str, st: MapStats, counts: NDArray[np.int64], cfg: MapConfig) -> str:
    why = []
    if counts[3]:
        why.append(f"{int(counts[3])} closer than --min-range {cfg.min_range:g} m")
    if st.points - int(counts[3]) <= 0 and st.points:
        why.append("none left to map")
    return (
        f"the map of {source!r} is empty: {st.placed} scans, {st.points} points, no voxel known"
        + (f" ({'; '.join(why)})" if why else "")
        + "; check --min-range/--max-range and --start/--end"
    )


def _map_params(
    cfg: MapConfig, cloud_topic: str | None, sensor: SensorModel, st: MapStats
) -> dict[str, Any]:
    """The effective mapping parameters and counts stored in the map's ``params``."""
    return {
        **cfg.to_json(),
        "cloud_topic": cloud_topic,
        "sensor_logodds": {
            "hit": sensor.hit_log,
            "miss": sensor.miss_log,
            "clamp_min": sensor.clamp_min_log,
            "clamp_max": sensor.clamp_max_log,
            "threshold": sensor.threshold_log,
        },
        "bridge_source": (
            "topic" if cfg.bridge_topic else ("labels" if cfg.bridge_label_field else None)
        ),
        "stats": {
            "scans": st.scans,
            "placed": st.placed,
            "skipped": st.skipped,
            "points": st.points,
            "bridge_scans": st.bridge_scans,
            "bridge_points": st.bridge_points,
            "clipped_at_max_range": st.clipped,
        },
    }


def _shifted(
    home: GeoHome | None, takeoff: NDArray[np.float64], dp: NDArray[np.float64]
) -> tuple[GeoHome | None, NDArray[np.float64]]:
    """The geo-reference and take-off of a log whose frame is shifted by ``dp (3,)``."""
    if home is not None and dp.any():
        hp = np.asarray(home.p_map) + dp
        home = dataclasses.replace(home, p_map=(float(hp[0]), float(hp[1]), float(hp[2])))
    return home, takeoff + dp


def build_map(
    log_path: str | os.PathLike[str] | Sequence[str | os.PathLike[str]],
    cfg: MapConfig,
    progress: ProgressFn | None = None,
    stats: MapStats | None = None,
    shift: tuple[float, float, float] | None = None,
) -> SiteMap:
    """Map a log: every scan into the environment grid, bridge points into the bridge grid.

    Parameters
    ----------
    log_path : str, os.PathLike or sequence of them
        A ROS1 bag (or several split bags), a ROS2 bag directory, ``.db3`` or ``.mcap``.
    cfg : MapConfig
        Resolution, sensor model, ranges, topics, time window, bridge source.
    progress, stats : ProgressFn, MapStats, optional
        Wraps the scan iterator (e.g. ``cli.common.progress``); receives the counts.
    shift : (float, float, float), optional
        Added to every point, origin and pose (a later flight: :mod:`gatsbi_cli.flights`).

    Returns
    -------
    SiteMap

    Raises
    ------
    LogError, MapError
        The log cannot be read or no scan placed; bad options or a map too large for memory.
    """
    from gatsbi_cli.logs import open_log

    wrap = progress or _passthrough
    st = stats if stats is not None else MapStats()
    t0 = time.perf_counter()
    sensor = cfg.sensor()
    env = OccupancyGrid(cfg.res, sensor, cfg.max_range, cfg.min_range)
    bridge = OccupancyGrid(cfg.res, sensor, cfg.max_range, cfg.min_range)
    traj: list[tuple[float, float, float, float]] = []
    dp = np.zeros(3) if shift is None else np.asarray(shift, dtype=np.float64).reshape(3)
    frame = "map"
    paths = [log_path] if isinstance(log_path, (str, os.PathLike)) else list(log_path)
    source = ", ".join(Path(p).name for p in paths)
    with open_log(paths[0] if len(paths) == 1 else paths) as src:
        cloud_topic = cfg.cloud_topic or _other_cloud(src, cfg.bridge_topic)
        scans: Iterator[Any] = iter(
            src.iter_scans(
                cloud_topic=cloud_topic,
                pose_topic=cfg.pose_topic,
                extrinsic=cfg.extrinsic,
                start=cfg.start,
                end=cfg.end,
            )
        )
        budget = MEMORY_SHARE * available_memory()
        for scan in wrap(scans, "mapping scans", _scan_count(src, cloud_topic)):
            pts = _shifted_points(scan.points, dp)
            origin = np.asarray(scan.origin, dtype=np.float64).reshape(3) + dp
            check_origin(origin, cfg.res)
            if not traj:  # before the first insertion: can this grid fit at all?
                _check_memory(estimate_scan_bytes(pts, origin, cfg), budget, "one scan", cfg)
            env.insert_scan(pts, origin)
            _check_memory(
                env.reserved_bytes + bridge.reserved_bytes, budget, f"scan {len(traj) + 1}", cfg
            )
            st.points += len(pts)
            traj.append((float(scan.stamp), float(origin[0]), float(origin[1]), float(origin[2])))
            if cfg.bridge_label_field:
                m = _label_mask(scan.fields, cfg.bridge_label_field, cfg.bridge_labels, len(pts))
                if m.any():
                    bridge.insert_scan(pts[m], origin)
                    st.bridge_points += int(m.sum())
                    st.bridge_scans += 1
        _log_counts(st, src, len(traj))
        if not traj:
            raise LogError(
                f"no scan of {source!r} could be placed in the map frame "
                f"({st.scans} scans, {st.skipped} outside pose coverage); check --pose-topic, "
                "--start/--end and that the poses cover the clouds' stamps"
            )
        if cfg.bridge_topic:
            _insert_bridge_topic(src, cfg, wrap, (env, bridge), dp, budget, st)
        home, takeoff = _shifted(
            src.geo_home(cfg.pose_topic), src.first_position(cfg.pose_topic), dp
        )
        frame = str(getattr(src, "map_frame", "map") or "map")
    st.clipped = int(env.counts[2])
    keys, lo = env.to_arrays()
    if len(keys) == 0:
        raise MapError(_empty_map_error(source, st, env.counts, cfg))
    bkeys, blo = bridge.to_arrays()
    st.time_s = time.perf_counter() - t0
    params = _map_params(cfg, cloud_topic, sensor, st)
    return SiteMap(
        res=cfg.res,
        keys=keys,
        logodds=lo,
        bridge_keys=bkeys,
        bridge_logodds=blo,
        trajectory=np.asarray(traj, dtype=np.float64).reshape(-1, 4),
        frame=frame,
        home=home,
        takeoff=(
            None if takeoff is None else (float(takeoff[0]), float(takeoff[1]), float(takeoff[2]))
        ),
        params=params,
        source=source,
        threshold=sensor.threshold_log,
    )


def grid_from_scans(
    scans: Iterable[tuple[ArrayLike, ArrayLike]],
    res: float,
    sensor: SensorModel | None = None,
    max_range: float | None = None,
    min_range: float = 0.0,
) -> OccupancyGrid:
    """Integrate scans given as arrays into a fresh grid.

    Parameters
    ----------
    scans : iterable of (points, origin)
        ``points (N, 3)`` and the sensor ``origin (3,)``, map frame, metres.
    res : float
        Voxel size, metres.
    sensor : SensorModel, optional
        Default: OctoMap's.
    max_range : float, optional
        Rays longer than this clear space only up to it (None: no limit).
    min_range : float
        Returns closer than this are dropped.

    Returns
    -------
    OccupancyGrid
    """
    g = OccupancyGrid(res, sensor, max_range, min_range)
    for pts, origin in scans:
        g.insert_scan(pts, origin)
    return g

"""Inspections over several flights: a later flight's scans and photos added to the site map.

``gatsbi run LOG2 --previous OUTDIR1`` and ``gatsbi map LOG2 --into site.gmap`` call
:func:`map_next_flight`:

1. **One frame.** When the earlier map and the new log are both geo-referenced (NavSatFix), the
   new log's local frame is placed in the map frame by their geo-references (a translation; ENU
   frames a few km apart share their axes to a few arc-seconds); logs more than
   :data:`SITE_MAX_KM` apart are refused. When neither is geo-referenced they are taken to share
   the local frame; one geo-referenced and one not is refused.
2. **The same site.** The new flight is mapped alone (shifted into the map frame), then the share
   of its occupied bridge voxels (of all occupied voxels when a map has no bridge grid) lying
   within one voxel of an occupied voxel of the earlier map must reach :data:`MIN_OVERLAP`;
   otherwise the flight is refused with the share and the distance between the two maps.
3. **Insert.** The two grids are merged as OctoMap merges trees: per voxel the log-odds are
   added and clamped (sequential insertion clamps after every scan; the two differ only for
   voxels driven into the clamp by one flight and back by the other).
4. **Photos.** The new flight's photo events (:func:`gatsbi_cli.logs.photos.read_photos`) are
   appended to the map's ``photos`` with the flight's number; ``meta.flights`` lists every
   flight (log, photos, their source, the frame shift). The faces those photos saw are what
   the covering planner treats as inspected (:mod:`gatsbi_cli.inspect.inspected`): V_BI is
   derived from the photos on the current map, so a later map with new occluders re-judges it.

:func:`flights_coverage` scores every flight's photos, the flights together, and the flights
plus the newly planned mission, with one surface and one camera model (the report's).
"""

from __future__ import annotations

import dataclasses
import math
import os
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import NDArray

from gatsbi_cli.errors import GatsbiError, UsageError
from gatsbi_cli.sitemap import KEY_HALF, PHOTO_COLUMNS, SiteMap

if TYPE_CHECKING:
    from gatsbi_cli.documents import PlanMeta
    from gatsbi_cli.grid.mapping import MapConfig, MapStats, ProgressFn
    from gatsbi_cli.mission.score import Judge, MissionPhotos
    from gatsbi_cli.sim.world import World

#: Logs whose geo-references lie further apart than this are from two sites (km).
SITE_MAX_KM = 2.0
#: Share of the new flight's occupied (bridge) voxels that must lie within one voxel of the map's.
MIN_OVERLAP = 0.3
MAP_FILE = "site.gmap"


@dataclass(frozen=True)
class FlightsConfig:
    """Where the earlier flights are and how the new flight's photos are found.

    ``previous``: a ``gatsbi run`` output folder (its ``site.gmap``), or ``into``: a ``.gmap``;
    ``photo_topic``: a CameraImageCaptured or image topic (default: the only one);
    ``flown_mission``: the mission the flight flew (``.plan``/``.waypoints``).
    """

    previous: str | None = None
    into: str | None = None
    photo_topic: str | None = None
    flown_mission: str | None = None

    def map_path(self) -> Path:
        if (self.previous is None) == (self.into is None):
            raise UsageError("give the earlier flights as one of --previous OUTDIR or --into MAP")
        if self.previous is not None:
            d = Path(self.previous)
            if not d.is_dir():
                raise UsageError(f"--previous {self.previous!r} is not a folder ('gatsbi run -o')")
            if not (d / MAP_FILE).is_file():
                raise UsageError(
                    f"--previous {self.previous!r} holds no {MAP_FILE}; give the -o folder of "
                    "the earlier 'gatsbi run'"
                )
            return d / MAP_FILE
        return Path(str(self.into))

    def inputs(self) -> list[str]:
        """Files the run reads (never to be overwritten by its outputs)."""
        return [p for p in (self.into, self.flown_mission) if p]

    def to_json(self) -> dict[str, str | None]:
        return dataclasses.asdict(self)


def load_previous(cfg: FlightsConfig) -> SiteMap:
    """The earlier flights' map (``gatsbi run`` checks a ``--previous`` folder whole first)."""
    return SiteMap.load(cfg.map_path())


def check_flights(
    cfg: FlightsConfig,
    outdir: str | os.PathLike[str],
    log: str | os.PathLike[str],
    pose_topic: str | None = None,
) -> None:
    """Every check of the earlier flights a run can make before mapping: the ``--previous``
    folder whole (:func:`gatsbi_cli.runfolder.check_run_folder`) and not the output folder,
    its map readable, the flown mission present, ``log`` in the map's frame (:func:`frame_shift`)."""
    path = cfg.map_path()
    if cfg.previous is not None:
        from gatsbi_cli.runfolder import check_run_folder

        if Path(cfg.previous).resolve() == Path(outdir).resolve():
            raise UsageError(
                f"-o {str(outdir)!r} is the --previous folder; write the new run into another "
                "folder (the earlier run stays as it was)"
            )
        check_run_folder(cfg.previous)
    prev = SiteMap.load(path)
    if cfg.flown_mission is not None and not Path(cfg.flown_mission).is_file():
        raise UsageError(f"--flown-mission {cfg.flown_mission!r} does not exist")
    frame_shift(prev, log, pose_topic)


def _flights_of(sm: SiteMap) -> list[dict[str, Any]]:
    if sm.flights:
        return [dict(f) for f in sm.flights]
    return [{"flight": 1, "log": sm.source, "photos": int(len(sm.photos)), "photo_source": None}]


def frame_shift(
    prev: SiteMap, log: str | os.PathLike[str], pose_topic: str | None
) -> NDArray[np.float64]:
    """Map-frame position ``(3,)`` of the new log's local origin (see the module docstring)."""
    from gatsbi_cli.geo import distance_m
    from gatsbi_cli.logs import open_log

    with open_log(log) as src:
        home = src.geo_home(pose_topic)
    ph = prev.home
    if (ph is None) != (home is None):
        which = "the earlier map" if ph is not None else f"log {str(log)!r}"
        other = f"log {str(log)!r}" if ph is not None else "the earlier map"
        raise GatsbiError(
            f"{which} is geo-referenced (NavSatFix) and {other} is not: the two flights cannot be "
            "put in one frame; use logs that both have NavSatFix, or neither (one local frame)"
        )
    if ph is None or home is None:
        return np.zeros(3)
    d = distance_m(ph.lat, ph.lon, home.lat, home.lon)
    if d > SITE_MAX_KM * 1000.0:
        raise GatsbiError(
            f"log {str(log)!r} was flown {d / 1000.0:.1f} km from the earlier map by their "
            f"NavSatFix ({home.lat:.6f},{home.lon:.6f} vs {ph.lat:.6f},{ph.lon:.6f}); logs of two "
            f"sites cannot share a map (at most {SITE_MAX_KM:g} km)"
        )
    lla = np.array([[home.lat, home.lon, home.alt]])
    return np.asarray(ph.geodetic_to_map(lla)[0] - np.asarray(home.p_map), dtype=np.float64)


def _pack(keys: NDArray[np.integer[Any]]) -> NDArray[np.int64]:
    k = np.asarray(keys, dtype=np.int64).reshape(-1, 3) + KEY_HALF
    return (k[:, 0] << 32) | (k[:, 1] << 16) | k[:, 2]


def _unpack(codes: NDArray[np.int64]) -> NDArray[np.int32]:
    k = np.stack([(codes >> 32) & 0xFFFF, (codes >> 16) & 0xFFFF, codes & 0xFFFF], axis=1)
    return (k - KEY_HALF).astype(np.int32)


def _merge_grid(
    k1: NDArray[np.int32],
    v1: NDArray[np.float32],
    k2: NDArray[np.int32],
    v2: NDArray[np.float32],
    clamp: tuple[float, float],
) -> tuple[NDArray[np.int32], NDArray[np.float32]]:
    codes, inv = np.unique(np.concatenate([_pack(k1), _pack(k2)]), return_inverse=True)
    s = np.zeros(len(codes), dtype=np.float64)
    np.add.at(s, inv.reshape(-1), np.concatenate([v1, v2]).astype(np.float64))
    return _unpack(codes), np.clip(s, clamp[0], clamp[1]).astype(np.float32)


def overlap(prev: SiteMap, new: SiteMap) -> tuple[float, str]:
    """Share of ``new``'s occupied bridge voxels (all occupied voxels without bridge grids)
    within one voxel of an occupied voxel of ``prev``, and which voxels were compared."""
    use_bridge = bool(prev.bridge_occupied.any() and new.bridge_occupied.any())
    if use_bridge:
        a, b, what = (
            prev.bridge_keys[prev.bridge_occupied],
            new.bridge_keys[new.bridge_occupied],
            "bridge",
        )
    else:
        a, b, what = prev.keys[prev.occupied], new.keys[new.occupied], "occupied"
    if len(b) == 0:
        return 0.0, what
    have = np.unique(_pack(a))
    near = np.zeros(len(b), dtype=bool)
    for d in np.stack(np.meshgrid([-1, 0, 1], [-1, 0, 1], [-1, 0, 1]), axis=-1).reshape(-1, 3):
        c = _pack(b.astype(np.int64) + d)
        i = np.clip(np.searchsorted(have, c), 0, max(len(have) - 1, 0))
        near |= have[i] == c if len(have) else False
    return float(near.mean()), what


def _centre(sm: SiteMap) -> NDArray[np.float64]:
    k = sm.keys[sm.occupied] if sm.occupied.any() else sm.keys
    return (k.astype(np.float64).mean(axis=0) + 0.5) * sm.res


def check_same_site(prev: SiteMap, new: SiteMap, log: str | os.PathLike[str]) -> float:
    """Refuse a flight that does not overlap the earlier map (see the module docstring)."""
    share, what = overlap(prev, new)
    if share < MIN_OVERLAP:
        gap = float(np.linalg.norm(_centre(new) - _centre(prev)))
        raise GatsbiError(
            f"log {str(log)!r} does not match the earlier map: only {100 * share:.0f} % of its "
            f"{what} voxels lie within one voxel of the map's (at least {100 * MIN_OVERLAP:.0f} % "
            f"needed) and the two maps' centres are {gap:.1f} m apart; is it another bridge?"
        )
    return share


def merge_maps(prev: SiteMap, new: SiteMap) -> SiteMap:
    """``prev`` with ``new``'s grids added (log-odds summed and clamped), unsegmented."""
    if not math.isclose(prev.res, new.res):
        raise UsageError(f"the maps have resolutions {prev.res:g} m and {new.res:g} m")
    sl = prev.params.get("sensor_logodds") or new.params.get("sensor_logodds") or {}
    clamp = (float(sl.get("clamp_min", -2.0)), float(sl.get("clamp_max", 3.5)))
    keys, lo = _merge_grid(prev.keys, prev.logodds, new.keys, new.logodds, clamp)
    bkeys, blo = _merge_grid(
        prev.bridge_keys, prev.bridge_logodds, new.bridge_keys, new.bridge_logodds, clamp
    )
    return dataclasses.replace(
        prev,
        keys=keys,
        logodds=lo,
        bridge_keys=bkeys,
        bridge_logodds=blo,
        classes=None,
        segmented=False,
        segment={},
        trajectory=np.vstack([prev.trajectory, new.trajectory]),
        source=f"{prev.source} + {new.source}" if prev.source else new.source,
    )


def map_next_flight(
    log: str | os.PathLike[str],
    map_cfg: MapConfig,
    cfg: FlightsConfig,
    prev: SiteMap | None = None,
    progress: ProgressFn | None = None,
    stats: MapStats | None = None,
) -> SiteMap:
    """The earlier map with flight ``log``'s scans inserted and its photos recorded
    (``prev``: the earlier map when already loaded; ``stats``: the mapping's MapStats)."""
    from gatsbi_cli.grid.mapping import build_map
    from gatsbi_cli.logs.photos import read_photos

    prev = prev if prev is not None else load_previous(cfg)
    if not math.isclose(map_cfg.res, prev.res):
        raise UsageError(
            f"--res {map_cfg.res:g} m differs from the earlier map's {prev.res:g} m; the flights "
            f"of one site share one map resolution (give --res {prev.res:g})"
        )
    shift = frame_shift(prev, log, map_cfg.pose_topic)
    s3 = (float(shift[0]), float(shift[1]), float(shift[2]))
    new = build_map(log, map_cfg, progress=progress, stats=stats, shift=s3)
    share = check_same_site(prev, new, log)
    ph = read_photos(log, prev.home, map_cfg.pose_topic, cfg.photo_topic, cfg.flown_mission, s3)
    flights = _flights_of(prev)
    n = int(max(f.get("flight", 0) for f in flights)) + 1
    rows = np.zeros((len(ph), PHOTO_COLUMNS))
    rows[:, 0] = n
    rows[:, 1] = np.arange(len(ph))
    rows[:, 2] = ph.stamp
    rows[:, 3:6] = ph.position
    rows[:, 6] = ph.yaw
    rows[:, 7] = ph.pitch
    flights.append(
        {
            "flight": n,
            "log": Path(log).name,
            "photos": len(ph),
            "photo_source": ph.source,
            "photos_skipped": ph.skipped,
            "frame_shift_m": [round(v, 3) for v in s3],
            "overlap": round(share, 3),
            "scans": int(len(new.trajectory)),
        }
    )
    merged = merge_maps(prev, new)
    return dataclasses.replace(merged, photos=np.vstack([prev.photos, rows]), flights=flights)


def _photo_sets(sm: SiteMap) -> list[tuple[dict[str, Any], MissionPhotos]]:
    """Per flight of ``sm``: its ``meta.flights`` entry and its photos as ``MissionPhotos``."""
    from gatsbi_cli.mission.score import MissionPhotos

    out = []
    for f in _flights_of(sm):
        rows = sm.photos[sm.photos[:, 0] == f["flight"]]
        out.append((f, MissionPhotos(rows[:, 3:6], rows[:, 6], rows[:, 7], rows[:, 3:6], f["log"])))
    return out


def _concat(sets: list[MissionPhotos]) -> MissionPhotos:
    from gatsbi_cli.mission.score import MissionPhotos

    if not sets:
        return MissionPhotos(np.zeros((0, 3)), np.zeros(0), np.zeros(0), np.zeros((0, 3)))
    return MissionPhotos(
        np.vstack([s.position for s in sets]),
        np.concatenate([s.yaw for s in sets]),
        np.concatenate([s.pitch for s in sets]),
        np.vstack([s.position for s in sets]),
    )


def _fractions(
    area: NDArray[np.float64], insp: NDArray[np.bool_], seen: NDArray[np.bool_]
) -> dict[str, float]:
    t = float(area[insp].sum())
    return {
        "fraction": round(float(area[insp & seen].sum()) / t, 4) if t > 0 else 0.0,
        "covered_m2": round(float(area[insp & seen].sum()), 3),
    }


def flights_coverage(
    sm: SiteMap,
    plan_meta: PlanMeta,
    plan_photos: MissionPhotos | None = None,
    world: World | None = None,
) -> dict[str, object]:
    """Coverage of each flight's photos, of the flights together (``flown``) and of the flights
    plus ``plan_photos`` (``with_plan``: the next mission as written), on the map's surface and
    (with ``world``) on the true mesh, with the report's camera and limits."""
    from gatsbi_cli.inspect.surface import bridge_surface, faces_seen, inspectable_faces
    from gatsbi_cli.mission.score import judge_of

    judge, _ = judge_of(plan_meta)
    sets = _photo_sets(sm)
    named = [(f"flight {f['flight']}", f, p) for f, p in sets]
    flown = _concat([p for _, p in sets])
    groups = [*((n, p) for n, _, p in named), ("flown", flown)]
    if plan_photos is not None:
        groups.append(("with_plan", _concat([flown, plan_photos])))
    surf = bridge_surface(sm, judge.far + 1.0)
    insp, _ = inspectable_faces(surf, judge.near, judge.far, judge.max_incidence_deg)
    lim = (judge.hfov_deg, judge.vfov_deg, judge.near, judge.far, judge.max_incidence_deg)
    res: dict[str, dict[str, Any]] = {}
    for name, p in groups:
        seen, _ = faces_seen(surf, p.position, p.yaw, p.pitch, *lim)
        res[name] = {"photos": int(len(p.position)), "map": _fractions(surf.area, insp, seen)}
    if world is not None:
        _truth(world, sm, judge, groups, res)
    out: dict[str, Any] = {
        "flights": [{**f, **res[n]} for n, f, _ in named],
        "flown": res["flown"],
    }
    if plan_photos is not None:
        out["with_plan"] = res["with_plan"]
    return out


def flights_coverage_of_mission(
    sm: SiteMap,
    plan_meta: PlanMeta,
    mission: str | os.PathLike[str],
    launch: tuple[float, float, float],
    world: World | None = None,
) -> dict[str, object]:
    """:func:`flights_coverage` with the photos of the written ``mission`` file (placed through
    its planned home at the map-frame ``launch``, as the report reads it back)."""
    from gatsbi_cli.mission.score import mission_photos, readback_geo

    photos = mission_photos(mission, readback_geo(mission, launch))
    return flights_coverage(sm, plan_meta, photos, world)


def repeat_photos(
    sm: SiteMap,
    plan_meta: PlanMeta,
    mission: str | os.PathLike[str],
    launch: tuple[float, float, float],
) -> NDArray[np.int64]:
    """The photos of the written ``mission`` that see no map face the earlier flights' photos
    (``sm.photos``) did not, read back as the report reads them, with the report's camera.

    The planner only picks photos that see something new on the map it plans on; read back
    from the written file (rounded positions and angles), a photo at the edge of a sight line
    can lose it. Such a photo repeats the earlier flights' work.

    Parameters
    ----------
    sm : SiteMap
        The map with the earlier flights' photos.
    plan_meta : PlanMeta
        The plan's sidecar (camera, view limits).
    mission : path
        The written ``.plan``.
    launch : tuple of float
        Map-frame take-off the mission's planned home stands for.

    Returns
    -------
    ndarray of int64
        Indices into the mission's photos, in flight order (empty without earlier photos).
    """
    from gatsbi_cli.inspect.surface import bridge_surface, faces_seen
    from gatsbi_cli.mission.score import judge_of, mission_photos, readback_geo

    if len(sm.photos) == 0:
        return np.zeros(0, dtype=np.int64)
    judge, _ = judge_of(plan_meta)
    lim = (judge.hfov_deg, judge.vfov_deg, judge.near, judge.far, judge.max_incidence_deg)
    surf = bridge_surface(sm, judge.far + 1.0)
    ph = sm.photos
    done, _ = faces_seen(surf, ph[:, 3:6], ph[:, 6], ph[:, 7], *lim)
    mp = mission_photos(mission, readback_geo(mission, launch))
    _, per = faces_seen(surf, mp.position, mp.yaw, mp.pitch, *lim)
    new = np.array([float(surf.area[fs[~done[fs]]].sum()) for fs in per], dtype=np.float64)
    return np.flatnonzero(new <= 0.0).astype(np.int64)


def _truth(
    world: World,
    sm: SiteMap,
    judge: Judge,
    groups: list[tuple[str, MissionPhotos]],
    res: dict[str, Any],
) -> None:
    from gatsbi_cli.mission.score import truth_inspectable, truth_samples, truth_seen

    scene = world.scene()
    pts, nrm, a = truth_samples(world, 0.5, 0)
    insp = truth_inspectable(scene, pts, nrm, sm, judge, 0)
    w = np.full(len(pts), a)
    for name, p in groups:
        res[name]["truth"] = _fractions(w, insp, truth_seen(scene, pts, nrm, p, judge))


def flights_table(report: dict[str, object]) -> str:
    """The coverage per flight and cumulative (:func:`flights_coverage`) as a plain-text table."""
    doc: Any = report
    rows = [("", "photos", "map", "true mesh")]

    def pct(d: dict[str, Any], k: str) -> str:
        return f"{100 * d[k]['fraction']:.1f} %" if k in d else "-"

    for f in doc.get("flights", []):
        rows.append(
            (f"flight {f['flight']} ({f['log']})", str(f["photos"]), pct(f, "map"), pct(f, "truth"))
        )
    rows.append(
        (
            "flights together",
            str(doc["flown"]["photos"]),
            pct(doc["flown"], "map"),
            pct(doc["flown"], "truth"),
        )
    )
    if "with_plan" in doc:
        wp = doc["with_plan"]
        rows.append(("+ the new mission", str(wp["photos"]), pct(wp, "map"), pct(wp, "truth")))
    widths = [max(len(r[i]) for r in rows) for i in range(4)]
    lines = ["coverage of the inspectable surface by flight:"]
    lines += [
        "  " + "  ".join(c.ljust(w) for c, w in zip(r, widths, strict=True)).rstrip() for r in rows
    ]
    return "\n".join(lines)


__all__ = [
    "FlightsConfig",
    "check_flights",
    "flights_coverage_of_mission",
    "flights_coverage",
    "flights_table",
    "frame_shift",
    "load_previous",
    "map_next_flight",
    "merge_maps",
    "overlap",
]

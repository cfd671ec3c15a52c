"""Battery-sized sorties and several drones from one route.

The route's photos, in tour order, are split into sorties that each start and end at the
take-off waypoint and fit the usable flight time ``endurance x (1 - reserve)``:

1. a sortie serving photos ``i..j`` of the order costs (flight-time model, :class:`FlightModel`)
   the climb, the leg from the take-off to photo ``i``, the route's own flown legs from ``i`` to
   ``j``, the leg back from ``j``, the descent and one hover per photo. Legs to and from the
   take-off are first estimated by their straight line (a lower bound), or taken from the route
   where it flew them (to its first photo, back from its last one);
2. the split is a shortest path over the split points (:func:`split_order`, a DP over positions
   bounded by how many photos one sortie can hold); with ``drones`` K the order is first cut into
   K contiguous parts minimising the longest drone's total flight time (:func:`partition`), each
   part then split into sorties the same way;
3. each sortie is re-optimised and made collision-free by a :class:`SortieRouter` (with a map:
   :class:`MapRouter`, the project's GTSP solver for the order and the route stage's
   ``route_tour`` for the legs, which ends with the independent safety check). Its real time
   replaces the estimate; a sortie that no longer fits (a leg home had to detour) makes the
   split run again with that knowledge, until every chosen sortie fits.

No photo is assigned twice: the sorties partition the order, and each routed sortie is checked
to hold exactly its photos.
"""

from __future__ import annotations

import dataclasses
import math
import os
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import NDArray

from gatsbi_cli.errors import MissionError, RouteError, UsageError
from gatsbi_cli.mission.flight_time import RULE, FlightModel
from gatsbi_cli.mission.route_io import RouteData
from gatsbi_cli.mission.sortie_route import MapRouter, RoutedSortie, SortieRouter
from gatsbi_cli.mission.sortie_split import (
    TourOrder,
    leg_estimates,
    partition,
    segment_costs,
    split_order,
    tour_order,
)

if TYPE_CHECKING:
    from gatsbi_cli.geo import GeoHome
    from gatsbi_cli.mission.build import MissionConfig

#: Rounds of split -> route -> re-split before giving up.
MAX_ROUNDS = 12


def parse_reserve(text: str | float) -> float:
    """``25%`` or ``0.25`` -> 0.25; the share of the endurance kept in reserve, in [0, 0.9]."""
    s = str(text).strip()
    try:
        v = float(s[:-1]) / 100.0 if s.endswith("%") else float(s)
    except ValueError:
        raise UsageError(f"--reserve {text!r} must be a percentage like 25% (or 0.25)") from None
    if not (math.isfinite(v) and 0.0 <= v <= 0.9):
        raise UsageError(f"--reserve {text!r} must lie between 0% and 90%")
    return v


@dataclass
class SortieConfig:
    """``--endurance MIN --reserve 25% --drones K`` and the flight-time model."""

    endurance_min: float | None = None  # None: no battery limit (only --drones)
    reserve: float = 0.25
    drones: int = 1
    model: FlightModel = field(default_factory=FlightModel)
    seed: int = 1
    #: map-frame launch point of each drone (``--home`` once per drone); empty: one launch
    launches: tuple[tuple[float, float, float], ...] = ()
    #: the WGS84 ``--home`` of each drone (lat, lon, alt above the ellipsoid), see :func:`with_launches`
    homes: tuple[tuple[float, float, float], ...] = ()

    def check(self) -> None:
        e = self.endurance_min
        if e is not None and not (math.isfinite(e) and 0 < e <= 600):
            raise UsageError(f"--endurance {e!r} must be minutes in (0, 600]")
        if not (math.isfinite(self.reserve) and 0 <= self.reserve <= 0.9):
            raise UsageError(f"--reserve {self.reserve!r} must lie between 0 and 0.9")
        if (
            isinstance(self.drones, bool)
            or not isinstance(self.drones, int)
            or not 1 <= self.drones <= 64
        ):
            raise UsageError(f"--drones {self.drones!r} must be an integer in 1..64")
        self.model.check()
        n = len(self.launches) or len(self.homes)
        if n and n != self.drones:
            raise UsageError(
                f"{n} --home values for --drones {self.drones}: give one --home, or one per drone"
            )

    @property
    def budget_s(self) -> float:
        """Usable seconds per sortie (inf without an endurance)."""
        if self.endurance_min is None:
            return math.inf
        return self.endurance_min * 60.0 * (1.0 - self.reserve)

    def to_json(self) -> dict[str, float | int | str | None | list[list[float]]]:
        return {
            "endurance_min": self.endurance_min,
            "reserve": self.reserve,
            "budget_s": None if self.endurance_min is None else round(self.budget_s, 3),
            "drones": self.drones,
            **self.model.to_json(),
            "time_rule": RULE,
            "seed": self.seed,
            **({"homes": [list(h) for h in self.homes]} if self.homes else {}),
        }


# ------------------------------------------------------------------------------------ the plan


@dataclass
class Sortie:
    """One flight of one drone (1-based numbers)."""

    drone: int
    number: int
    photos: list[int]  # indices into the tour order, flown order
    flown_m: float
    time_s: float
    battery: float | None  # share of the endurance, None without one
    route: dict[str, Any]
    how: str
    launch: tuple[float, float, float] | None = None  # map frame; None: the route's launch

    def to_json(self) -> dict[str, Any]:
        return {
            "drone": self.drone,
            "sortie": self.number,
            "photos": len(self.photos),
            "first_photo": min(self.photos) + 1,
            "last_photo": max(self.photos) + 1,
            "length_m": round(self.flown_m, 2),
            "estimated_time_s": round(self.time_s, 1),
            "battery_used": None if self.battery is None else round(self.battery, 4),
            "order": self.how,
            **({"launch": [round(v, 3) for v in self.launch]} if self.launch else {}),
        }


@dataclass
class SortiePlan:
    """Every drone's sorties plus the comparison with the single tour."""

    sorties: list[Sortie]
    config: SortieConfig
    single_flown_m: float
    single_time_s: float
    split_reference_m: float  # the tour order cut at the split points, returns added
    rounds: int
    notes: list[str] = field(default_factory=list)

    @property
    def drones(self) -> list[list[Sortie]]:
        out: dict[int, list[Sortie]] = {}
        for s in self.sorties:
            out.setdefault(s.drone, []).append(s)
        return [out[k] for k in sorted(out)]

    def file_name(self, s: Sortie, stem: str = "mission") -> str:
        if self.config.drones > 1:
            return f"{stem}_d{s.drone}_s{s.number}.plan"
        return f"{stem}_{s.number}.plan"

    def to_json(self, stem: str = "mission") -> dict[str, Any]:
        total = sum(s.flown_m for s in self.sorties)
        drone_t = [sum(s.time_s for s in d) for d in self.drones]
        return {
            "config": self.config.to_json(),
            "sorties": [dict(s.to_json(), file=self.file_name(s, stem)) for s in self.sorties],
            "count": len(self.sorties),
            "total_length_m": round(total, 2),
            "single_tour_length_m": round(self.single_flown_m, 2),
            "single_tour_time_s": round(self.single_time_s, 1),
            "split_reference_length_m": round(self.split_reference_m, 2),
            "length_ratio": round(total / self.split_reference_m, 4)
            if self.split_reference_m
            else None,
            "longest_sortie_s": round(max(s.time_s for s in self.sorties), 1),
            "drone_time_s": [round(v, 1) for v in drone_t],
            "longest_drone_s": round(max(drone_t), 1),
            "rounds": self.rounds,
            "notes": list(self.notes),
        }


def with_launches(cfg: SortieConfig, geo: GeoHome) -> SortieConfig:
    """``cfg`` with each drone's launch point in the map frame of ``geo`` from its ``homes``
    (unchanged without them); a home more than 5 km from the geo-reference is refused."""
    if not cfg.homes:
        return cfg
    from gatsbi_cli.geo import HOME_MAX_KM, distance_m

    for i, (lat, lon, _alt) in enumerate(cfg.homes, start=1):
        d = distance_m(lat, lon, geo.lat, geo.lon)
        if d > HOME_MAX_KM * 1000.0:
            raise UsageError(
                f"--home of drone {i} ({lat:.6f},{lon:.6f}) is {d / 1000:.1f} km from the "
                f"mission's geo-reference; more than {HOME_MAX_KM:g} km is refused"
            )
    p = geo.geodetic_to_map(np.asarray(cfg.homes, dtype=np.float64))
    launches = tuple((float(r[0]), float(r[1]), float(r[2])) for r in p)
    return dataclasses.replace(cfg, launches=launches)


def drone_tours(
    t: TourOrder, launch: tuple[float, float, float], cfg: SortieConfig
) -> list[TourOrder]:
    """The tour order as each drone flies it: one shared order without ``cfg.launches``; else
    per drone the same photos with its own take-off waypoint (its launch point raised as high
    as the route's take-off waypoint is above ``launch``; legs to and from it are estimated)."""
    if not cfg.launches:
        return [t]
    up = t.home - np.asarray(launch, dtype=np.float64)
    return [
        dataclasses.replace(t, home=np.asarray(lp, dtype=np.float64) + up, out0=0.0, back=0.0)
        for lp in cfg.launches
    ]


def plan_sorties(
    rd: RouteData,
    launch: tuple[float, float, float],
    cfg: SortieConfig,
    router: SortieRouter,
    progress: Callable[[str], None] | None = None,
) -> SortiePlan:
    """Split ``rd`` into sorties (see the module docstring). Raises :class:`UsageError` when the
    endurance cannot hold even one photo and the way back."""
    cfg.check()
    say = progress or (lambda _m: None)
    t = tour_order(rd, launch)
    tours = drone_tours(t, launch, cfg)
    m = cfg.model
    legs = [leg_estimates(tm) for tm in tours]
    real = [segment_costs(tm, m, out, back) for tm, (out, back) in zip(tours, legs, strict=True)]
    budget = cfg.budget_s
    _check_one_photo(np.min([np.diag(c) for c in real], axis=0), budget, cfg)
    known: dict[tuple[int, int, int], RoutedSortie] = {}
    for rnd in range(1, MAX_ROUNDS + 1):
        if cfg.drones == 1:
            parts = [split_order(real[0], budget)]
        else:
            parts = partition(real if len(real) > 1 else real[0], budget, cfg.drones)
        fits = True
        for d, segs in enumerate(parts):
            dt = d if len(tours) > 1 else 0
            for i, j in segs:
                if (dt, i, j) in known:
                    continue
                rs = router.route(tours[dt], rd, list(range(i, j + 1)))
                if sorted(rs.order) != list(range(i, j + 1)):
                    raise RouteError(
                        f"sortie of photos {i + 1}..{j + 1} came back with other photos"
                    )
                known[(dt, i, j)] = rs
                tt = rs.time_s(m, t.climb_m)
                say(
                    f"round {rnd}: sortie of photos {i + 1}..{j + 1}: {rs.flown_m:.1f} m, {tt:.0f} s ({rs.how})"
                )
                real[dt][i, j] = tt
                if tt > budget:
                    fits = False
        if fits:
            break
    else:
        raise MissionError(
            f"no split into sorties of {budget:.0f} s found within {MAX_ROUNDS} rounds: legs to and "
            "from the take-off keep needing detours; raise --endurance"
        )
    sorties = _sorties(parts, known, real, cfg, len(tours) > 1)
    seen = [p for s in sorties for p in s.photos]
    if sorted(seen) != list(range(t.n)):
        raise MissionError("internal: the sorties do not serve every photo exactly once")
    ref = t.flown_m
    for d, segs in enumerate(parts):
        out, back = legs[d if len(tours) > 1 else 0]
        for (_, j), (i2, _) in zip(segs[:-1], segs[1:], strict=True):
            ref += back[j] + out[i2] - t.inner[j]
    for d, (a, b) in enumerate(zip(parts[:-1], parts[1:], strict=True)):
        j, i2 = a[-1][1], b[0][0]
        ref += legs[d if len(tours) > 1 else 0][1][j] + legs[d + 1 if len(tours) > 1 else 0][0][i2]
        ref -= t.inner[j]
    single = m.flight_s(rd.positions, rd.photo_indices, t.climb_m)
    plan = SortiePlan(sorties, cfg, t.flown_m, single, float(ref), rnd)
    total = sum(s.flown_m for s in sorties)
    if total > 1.1 * ref:
        plan.notes.append(
            f"the sorties fly {total:.0f} m, {100 * (total / ref - 1):.0f}% more than the tour "
            f"order with its returns ({ref:.0f} m): legs to and from the take-off detour around "
            "obstacles"
        )
    return plan


def _check_one_photo(alone: NDArray[np.float64], budget: float, cfg: SortieConfig) -> None:
    k = int(np.argmax(alone))
    if alone[k] > budget:
        m = cfg.model
        raise UsageError(
            f"--endurance {cfg.endurance_min:g} min with {100 * cfg.reserve:g}% reserve leaves "
            f"{budget:.0f} s per sortie, but photo {k + 1} alone needs {alone[k]:.0f} s (climb, "
            f"there and back at {m.cruise:g} m/s, hover, descent); raise --endurance"
        )


def _sorties(
    parts: list[list[tuple[int, int]]],
    known: dict[tuple[int, int, int], RoutedSortie],
    real: list[NDArray[np.float64]],
    cfg: SortieConfig,
    own_launch: bool,
) -> list[Sortie]:
    out: list[Sortie] = []
    for d, segs in enumerate(parts, start=1):
        dt = d - 1 if own_launch else 0
        for s, (i, j) in enumerate(segs, start=1):
            rs = known[(dt, i, j)]
            tt = float(real[dt][i, j])
            battery = None if cfg.endurance_min is None else tt / (cfg.endurance_min * 60.0)
            launch = cfg.launches[d - 1] if own_launch else None
            out.append(Sortie(d, s, rs.order, rs.flown_m, tt, battery, rs.route, rs.how, launch))
    return out


def sortie_route_data(plan: SortiePlan, s: Sortie, rd: RouteData) -> RouteData:
    """The sortie as :class:`RouteData` for the mission builder (keeps the take-off ground)."""
    from gatsbi_cli.mission.route_io import route_from_json

    out = route_from_json(s.route, f"{rd.source} sortie {s.drone}.{s.number}")
    out.takeoff_ground = s.launch if s.launch is not None else rd.takeoff_ground
    out.summary = {"flown_length_m": round(s.flown_m, 3), "sortie": s.to_json()}
    out.params = dict(rd.params, sorties=plan.config.to_json())
    return out


def sortie_table(report: dict[str, object]) -> str:
    """The sorties of :meth:`SortiePlan.to_json` as an aligned text table."""
    doc: Any = report
    rows = [("drone", "sortie", "photos", "length m", "time", "battery", "file")]
    for s in doc["sorties"]:
        t = s["estimated_time_s"]
        rows.append(
            (
                str(s["drone"]),
                str(s["sortie"]),
                str(s["photos"]),
                f"{s['length_m']:.1f}",
                "{}:{:02d}".format(*divmod(int(round(t)), 60)),
                "-" if s["battery_used"] is None else f"{100 * s['battery_used']:.0f}%",
                s["file"],
            )
        )
    w = [max(len(r[k]) for r in rows) for k in range(len(rows[0]))]
    lines = [
        "  ".join(c.rjust(w[k]) if 0 < k < 6 else c.ljust(w[k]) for k, c in enumerate(r)).rstrip()
        for r in rows
    ]
    lines.append(
        f"{doc['count']} sorties, {doc['total_length_m']:.1f} m "
        f"(single tour {doc['single_tour_length_m']:.1f} m, with the returns "
        f"{doc['split_reference_length_m']:.1f} m), longest drone {doc['longest_drone_s']:.0f} s "
        f"(single tour {doc['single_tour_time_s']:.0f} s)"
    )
    lines += [f"note: {n}" for n in doc["notes"]]
    return "\n".join(lines)


def write_sorties(
    plan: SortiePlan,
    rd: RouteData,
    mcfg: MissionConfig,
    folder: str | os.PathLike[str],
    stem: str = "mission",
) -> list[Path]:
    """Build every sortie's QGC mission first (any error leaves nothing written), then write
    ``stem_1.plan`` ... (``stem_d1_s1.plan`` ... for several drones) into ``folder``."""
    from gatsbi_cli.mission.build import build_mission
    from gatsbi_cli.mission.writers import write_mission

    missions = [
        (
            Path(folder) / plan.file_name(s, stem),
            build_mission(
                sortie_route_data(plan, s, rd),
                mcfg if s.launch is None else dataclasses.replace(mcfg, launch=s.launch),
            ),
        )
        for s in plan.sorties
    ]
    for p, m in missions:
        write_mission(m, p, "plan")
    return [p for p, _ in missions]


__all__ = [
    "FlightModel",
    "MapRouter",
    "RoutedSortie",
    "Sortie",
    "SortieConfig",
    "SortiePlan",
    "SortieRouter",
    "TourOrder",
    "parse_reserve",
    "partition",
    "plan_sorties",
    "segment_costs",
    "sortie_route_data",
    "sortie_table",
    "split_order",
    "tour_order",
    "with_launches",
    "write_sorties",
]

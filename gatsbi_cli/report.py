"""The inspection report: ``report.json``, a terminal table and the pictures.

:func:`build_report` gathers the figures from the stage results (any may be missing);
:func:`render_outdir` re-reads the artifacts of a ``gatsbi run`` folder and renders everything
again (``gatsbi report OUTDIR``). Flight time estimate: :class:`gatsbi_cli.mission.flight_time.FlightModel`
(a stop at every photo point, the sortie split's and the flight simulator's rule).
"""

from __future__ import annotations

import json
import math
import os
from collections.abc import Mapping
from pathlib import Path
from typing import TYPE_CHECKING, Any, cast

import numpy as np
from numpy.typing import ArrayLike

from gatsbi_cli.errors import GatsbiError
from gatsbi_cli.fileio import read_json_artifact, write_json_artifact
from gatsbi_cli.report_table import report_table as report_table  # re-export
from gatsbi_cli.sitemap import CLASS_BRIDGE, CLASS_INSPECTED, SiteMap
from gatsbi_cli.wording import clusters_removed, dropped_by_reason

if TYPE_CHECKING:
    from gatsbi_cli.documents import PlanMeta
    from gatsbi_cli.mission.flight_time import FlightModel
    from gatsbi_cli.route_file import RouteData

REPORT_KIND = "gatsbi-report"
REPORT_VERSION = 1

#: File names inside a ``gatsbi run`` output folder.
ARTIFACTS = {
    "map": "site.gmap",
    "plan": "site.gtsp",
    "tour": "site.tour",
    "route": "site.route",
    "mission": "mission.plan",
    "report": "report.json",
    "params": "params.json",
}


def polyline_length(points: ArrayLike) -> float:
    """Length of a polyline.

    Parameters
    ----------
    points : array_like, shape (N, 3)
        The vertices in order, metres.

    Returns
    -------
    float
        Metres; 0 for fewer than two points.
    """
    p = np.asarray(points, dtype=np.float64).reshape(-1, 3)
    return float(np.linalg.norm(np.diff(p, axis=0), axis=1).sum()) if len(p) > 1 else 0.0


def flight_time_s(
    flown_m: float, climb_m: float, photos: int, speed: float, hold_s: float
) -> float:
    """The constant-speed rule ``(flown + 2 * climb) / speed + photos * hold``: a lower bound of
    the estimate (no braking or acceleration at the photo points), kept in the report beside it.

    Parameters
    ----------
    flown_m, climb_m : float
        Flown length and take-off climb (the final descent is the same; < 0 counts as 0), metres.
    photos : int
        Photo points.
    speed, hold_s : float
        Speed (m/s) and hold per photo (s).

    Returns
    -------
    float
        Seconds.
    """
    return (flown_m + 2.0 * max(climb_m, 0.0)) / speed + photos * hold_s


def _flight(
    route: RouteData, ph: list[int], flown: float, climb: float, m: FlightModel
) -> dict[str, Any]:
    """The report's ``flight`` section: the estimate by ``m`` and the constant-speed bound."""
    from gatsbi_cli.mission.flight_time import RULE

    est = m.flight_s(route.positions, ph, climb)
    return {
        "speed_m_s": m.cruise,
        "hold_s": m.hold_s,
        "climb_speed_m_s": m.up,
        "descent_speed_m_s": m.down,
        "accel_m_s2": m.accel,
        "photos": len(ph),
        "climb_m": round(climb, 3),
        "estimated_time_s": round(est, 1),
        "constant_speed_time_s": round(flight_time_s(flown, climb, len(ph), m.cruise, m.hold_s), 1),
        "rule": RULE,
    }


def build_report(
    *,
    sm: SiteMap | None = None,
    plan_meta: PlanMeta | None = None,
    route: RouteData | None = None,
    tour: Mapping[str, object] | None = None,
    mission: Mapping[str, object] | None = None,
    stages: dict[str, float] | None = None,
    speed: float = 3.0,
    hold_s: float = 1.0,
    coverage: Mapping[str, object] | None = None,
    source: str = "",
    model: FlightModel | None = None,
) -> dict[str, Any]:
    """The report body (JSON-ready) from whichever stage results are given.

    Parameters
    ----------
    sm, plan_meta, route : SiteMap, PlanMeta, RouteData, optional
        The map (``map`` section), plan sidecar (``plan``) and route (``route``, ``flight``).
    tour, mission, coverage : mapping, optional
        The solve, export and coverage read-back summaries, copied as they are.
    stages : dict of str to float, optional
        Seconds per stage (``stages_s``, ``total_s``).
    speed, hold_s : float
        Cruise speed (m/s) and hold per photo (s) of the flight-time estimate.
    model : FlightModel, optional
        The flight-time model (default: ``speed`` and ``hold_s`` with the default acceleration,
        climb and descent at ``speed``).
    source : str
        The log or map the run started from.

    Returns
    -------
    dict
        The body of ``report.json``.
    """
    doc: dict[str, Any] = {"source": source}
    if sm is not None:
        assert sm.classes is not None
        occ = sm.occupied
        doc["map"] = {
            "res_m": sm.res,
            "known_voxels": int(len(sm.keys)),
            "occupied_voxels": int(occ.sum()),
            "bridge_voxels": int((occ & (sm.classes == CLASS_BRIDGE)).sum()),
            "inspected_voxels": int((occ & (sm.classes == CLASS_INSPECTED)).sum()),
            "source": sm.source,
            "geo_referenced": sm.home is not None,
        }
        doc["source"] = doc["source"] or sm.source
    photographed: set[int] = set()
    if plan_meta is not None:
        doc["plan"] = _plan_section(plan_meta)
    if tour is not None:
        doc["tour"] = dict(tour)
    if route is not None:
        s = route.summary
        ph = route.photo_indices
        flown = s.get("flown_length_m")
        flown = (
            float(flown) if isinstance(flown, (int, float)) else polyline_length(route.positions)
        )
        if plan_meta is not None:
            cl = plan_meta.get("vertices", {}).get("cluster", [])
            for i in ph:
                v = route.vertex[i]
                if v is not None and 0 <= v < len(cl):
                    photographed.add(int(cl[v]))
        climb = float(
            route.positions[0, 2]
            - (route.takeoff_ground[2] if route.takeoff_ground else route.positions[0, 2])
        )
        doc["route"] = {
            "waypoints": len(route.kinds),
            "photos": len(ph),
            "tour_length_m": s.get("tour_length_m"),
            "flown_length_m": round(flown, 3),
            "legs_planned": s.get("legs_planned"),
            "legs_replanned": s.get("legs_replanned"),
            "resolves": s.get("resolves"),
            "resolves_after_drops": s.get("resolves_after_drops"),
            "max_resolves": route.params.get("max_iterations"),
            "iteration_cap_hit": s.get("iteration_cap_hit"),
            "dropped": len(s.get("dropped", []) or []),
            "dropped_by_reason": dropped_by_reason(s.get("dropped", []) or []),
            "clusters_removed": clusters_removed(s.get("dropped", []) or []),
            "min_clearance_m": s.get("min_clearance_m"),
        }
        from gatsbi_cli.mission.flight_time import FlightModel

        fm = model if model is not None else FlightModel(speed, hold_s=hold_s)
        doc["flight"] = _flight(route, ph, flown, climb, fm)
        if (
            plan_meta is not None
            and doc["plan"].get("inspectable")
            and plan_meta.get("model", "paper") == "paper"
        ):
            n_insp = int(doc["plan"]["inspectable"])
            doc["route"]["photographed_inspection_voxels"] = len(photographed)
            doc["route"]["photographed_fraction"] = (
                round(len(photographed) / n_insp, 4) if n_insp else None
            )
    if mission is not None:
        doc["mission"] = dict(mission)
    if coverage is not None:
        doc["coverage"] = dict(coverage)
    if stages:
        doc["stages_s"] = {k: round(float(v), 3) for k, v in stages.items()}
        doc["total_s"] = round(float(sum(stages.values())), 3)
    return doc


def _plan_section(plan_meta: PlanMeta) -> dict[str, Any]:
    """The ``plan`` section of the report from the sidecar body."""
    c = plan_meta.get("counts", {})
    view = plan_meta.get("view", {})
    kinds = plan_meta.get("vertices", {}).get("kind", [])
    return {
        "inspect_res_m": view.get("inspect_res") or plan_meta.get("res"),
        "view_m": [
            view.get("view_min"),
            view.get("view_max_effective") or view.get("view_max"),
        ],
        "cone_deg": view.get("cone_deg"),
        "clearance_m": view.get("clearance"),
        "bridge_voxels": c.get("bridge_voxels"),
        "model": plan_meta.get("model", "paper"),
        "camera": (plan_meta.get("camera") or {}).get("name"),
        "max_incidence_deg": view.get("max_incidence"),
        "inspection_voxels": c.get("clusters_to_inspect"),
        "inspectable": c.get("inspectable"),
        "uninspectable": c.get("uninspectable"),
        "uninspectable_by_reason": c.get("uninspectable_by_reason", {}),
        "inspectable_bridge_voxels": c.get("inspectable_voxels"),
        "viewpoints": sum(1 for k in kinds if k == "view"),
        "photos": c.get("photos"),
        "alternatives": c.get("alternatives", 0),
        "gtsp_vertices": c.get("vertices"),
        "gtsp_sets": c.get("clusters"),
    }


def write_report(doc: Mapping[str, object], outdir: str | os.PathLike[str]) -> Path:
    """Write ``report.json`` (artifact ``gatsbi-report`` version 1) into a folder, atomically.

    Parameters
    ----------
    doc : mapping
        The report body.
    outdir : str or os.PathLike
        The folder.

    Returns
    -------
    Path
        The written file.

    Raises
    ------
    GatsbiError
        The file cannot be written.
    """
    path = Path(outdir) / ARTIFACTS["report"]
    write_json_artifact(path, REPORT_KIND, REPORT_VERSION, doc)
    return path


def render_pictures(
    outdir: str | os.PathLike[str],
    sm: SiteMap | None,
    plan_meta: PlanMeta | None,
    route: RouteData | None,
    title: str = "",
) -> list[Path]:
    """Top and side views (PNG) and the 3D ``view.html`` into a folder (matplotlib and plotly
    are imported here).

    Parameters
    ----------
    outdir : str or os.PathLike
        The folder.
    sm, plan_meta, route : SiteMap, PlanMeta, RouteData, optional
        What to draw: voxels by class, viewpoints and clusters, the route and its photos.
    title : str
        The pictures' title.

    Returns
    -------
    list of Path
        The files written.
    """
    from gatsbi_cli.viz.pictures import render, scene_from
    from gatsbi_cli.viz.view3d import write_view

    sc = scene_from(sm, plan_meta, route, title=title)
    return [*render(sc, outdir), write_view(sc, outdir, getattr(route, "kinds", None))]


#: Sections of ``report.json`` that only ``gatsbi run`` computes (the run's id, the flights of
#: ``--previous`` and the sorties of ``--endurance``/``--drones``): a re-render keeps them.
KEPT_ON_RERENDER = ("run_id", "flights", "sorties")


def render_outdir(
    outdir: str | os.PathLike[str],
    speed: float | None = None,
    hold_s: float | None = None,
    pictures: bool = True,
) -> dict[str, Any]:
    """Re-read the artifacts of a ``gatsbi run`` folder, rewrite ``report.json`` and the pictures.

    Stage times, tour and true-mesh coverage, the run's id, its flights and sorties are kept from
    an existing ``report.json``; the map coverage is counted again from the mission file.

    Parameters
    ----------
    outdir : str or os.PathLike
        The output folder of ``gatsbi run``.
    speed, hold_s : float, optional
        Cruise speed (m/s) and hold per photo (s); default: ``params.json``'s, else the old report's.
    pictures : bool
        Render the pictures too.

    Returns
    -------
    dict
        The new report body.

    Raises
    ------
    GatsbiError
        Not a run folder, ``params.json`` not JSON, or a speed that is not > 0.
    """
    from gatsbi_cli.route_file import load_route

    d = Path(outdir)
    if not d.is_dir():
        raise GatsbiError(f"{str(outdir)!r} is not a folder; give the -o folder of 'gatsbi run'")
    found = {k: d / v for k, v in ARTIFACTS.items() if (d / v).is_file()}
    if not any(k in found for k in ("map", "plan", "route")):
        raise GatsbiError(
            f"{str(outdir)!r} holds none of {', '.join(ARTIFACTS[k] for k in ('map', 'plan', 'route'))}; "
            "is it the output folder of 'gatsbi run'?"
        )
    old: dict[str, Any] = {}
    if "report" in found:
        old = read_json_artifact(found["report"], REPORT_KIND, REPORT_VERSION)
    params: dict[str, Any] = {}
    if "params" in found:
        try:
            params = json.loads(found["params"].read_text())
        except json.JSONDecodeError as exc:
            raise GatsbiError(f"{str(found['params'])!r} is not valid JSON ({exc.msg})") from None
    speed, hold_s, model = _flight_model(params, old, speed, hold_s)
    sm = SiteMap.load(found["map"]) if "map" in found else None
    plan_meta: PlanMeta | None = None
    if "plan" in found or (d / (ARTIFACTS["plan"] + ".json")).is_file():
        plan_meta = cast(
            "PlanMeta", read_json_artifact(d / (ARTIFACTS["plan"] + ".json"), "gatsbi-plan", 1)
        )
    route = load_route(found["route"]) if "route" in found else None
    tg = (plan_meta or {}).get("takeoff_ground")
    if route is not None and route.takeoff_ground is None and tg:
        route.takeoff_ground = (float(tg[0]), float(tg[1]), float(tg[2]))
    mission, coverage = _mission_and_coverage(found, old, sm, plan_meta, tg)
    doc = build_report(
        sm=sm,
        plan_meta=plan_meta,
        route=route,
        tour=old.get("tour"),
        mission=mission,
        stages=old.get("stages_s"),
        speed=speed,
        hold_s=hold_s,
        coverage=coverage,
        source=str(old.get("source", "")),
        model=model,
    )
    for key in KEPT_ON_RERENDER:  # what only the run itself could compute
        if key in old:
            doc[key] = old[key]
    if pictures:
        doc["pictures"] = [
            p.name
            for p in render_pictures(
                d, sm, plan_meta, route, title=Path(doc.get("source") or d.name).name
            )
        ]
    write_report(doc, d)
    return doc


def _flight_model(
    params: dict[str, Any], old: dict[str, Any], speed: float | None, hold_s: float | None
) -> tuple[float, float, FlightModel]:
    """The re-render's speed, hold and flight model: the given speed and hold, else
    ``params.json``'s, else the old report's; the run's own climb / descent speeds are kept."""
    mparams = params.get("mission", {}) if isinstance(params.get("mission"), dict) else {}
    speed = (
        speed
        if speed is not None
        else float(mparams.get("speed") or old.get("flight", {}).get("speed_m_s") or 3.0)
    )
    hold_s = (
        hold_s
        if hold_s is not None
        else float(mparams.get("hold_s", old.get("flight", {}).get("hold_s", 1.0)))
    )
    if not (math.isfinite(speed) and speed > 0):
        raise GatsbiError(f"speed {speed!r} m/s must be > 0")
    from gatsbi_cli.mission.flight_time import FlightModel

    of = old.get("flight", {})

    def kept(key: str) -> float | None:  # the run's own climb / descent speed, if it had one
        v = of.get(key)
        return float(v) if v is not None and v != of.get("speed_m_s") else None

    model = FlightModel(speed, kept("climb_speed_m_s"), kept("descent_speed_m_s"), hold_s)
    return speed, hold_s, model


def _mission_and_coverage(
    found: dict[str, Path],
    old: dict[str, Any],
    sm: SiteMap | None,
    plan_meta: PlanMeta | None,
    tg: list[float] | None,
) -> tuple[Any, Any]:
    """The re-render's ``mission`` and ``coverage`` sections: read again from the mission file
    when the folder has one (the map coverage re-counted, the true-mesh one kept), else the old
    report's."""
    mission = old.get("mission")
    if "mission" in found:
        from gatsbi_cli.mission.reader import read_mission

        mf = read_mission(found["mission"])
        mission = {
            "file": ARTIFACTS["mission"],
            "items": len(mf.items),
            "home": list(mf.home) if mf.home else None,
        }
    coverage = old.get("coverage")
    if "mission" in found and sm is not None and plan_meta is not None and tg:
        from gatsbi_cli.mission.score import score_written_mission

        # the map figure is re-counted from the mission file; the true-mesh one is kept
        fresh, gsd = score_written_mission(found["mission"], sm, plan_meta, tg)
        if isinstance(coverage, dict) and "truth" in coverage:
            fresh["truth"] = coverage["truth"]
        coverage = fresh
        if mission is not None:
            mission["photo_gsd_mm"] = gsd
    return mission, coverage

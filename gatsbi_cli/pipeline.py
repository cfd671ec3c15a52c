"""``gatsbi run``: map -> segment -> plan -> solve -> route -> export -> report, in memory.

Calls the same library functions as the stage commands and writes every artifact into the
output folder, so each stage can be re-run alone on them::

    site.gmap  site.gtsp  site.gtsp.json  site.tour  site.route
    mission.plan  mission.waypoints  mission.kml  mission.geojson  mission.csv
    mission_1.plan ... + sorties.json (with --endurance / --drones)
    report.json  top.png  side.png  params.json (effective parameters of every stage)
    run.json (the run's id and the sha256 of every artifact above but the report's own files)

A run folder is always one run's: the folder is locked while a run writes into it (a second
run into it is refused), every artifact is written into a fresh hidden folder inside it and
moved into place only when every stage succeeded, and ``run.json`` is rewritten last.
``gatsbi report`` checks ``run.json`` first and refuses a folder whose artifacts are a mix.
"""

from __future__ import annotations

import contextlib
import dataclasses
import json
import math
import os
import shutil
import tempfile
import time
import uuid
from collections.abc import Callable
from contextlib import AbstractContextManager
from dataclasses import dataclass, field
from pathlib import Path
from types import ModuleType
from typing import TYPE_CHECKING, Any, Protocol

from gatsbi_cli._version import __version__
from gatsbi_cli.errors import GatsbiError, MissionError, UsageError
from gatsbi_cli.fileio import atomic_write, check_output
from gatsbi_cli.mission.build import DEFAULT_SPEED, MissionConfig
from gatsbi_cli.report import ARTIFACTS
from gatsbi_cli.runfolder import (
    MISSION_SUFFIX,
    RUN_FILE,
    SORTIES_FILE,
)
from gatsbi_cli.runfolder import commit as _commit
from gatsbi_cli.runfolder import locked as _locked
from gatsbi_cli.wording import plural

if TYPE_CHECKING:
    from gatsbi_cli.flights import FlightsConfig
    from gatsbi_cli.grid.mapping import MapConfig, ProgressFn
    from gatsbi_cli.gtsp.result import SolveResult
    from gatsbi_cli.inspect.plan import Plan
    from gatsbi_cli.inspect.view import ViewConfig
    from gatsbi_cli.mission.sorties import SortieConfig
    from gatsbi_cli.motion.config import RouteConfig
    from gatsbi_cli.route_file import JsonDict, Route, RouteData
    from gatsbi_cli.segment import SegmentConfig
    from gatsbi_cli.sim.world import World
    from gatsbi_cli.sitemap import SiteMap


class StageProgress(Protocol):
    """What ``stage(name)`` of :func:`run_pipeline` yields: a note line and a progress step."""

    def say(self, msg: str) -> None:
        """Show one line about the stage."""

    def step(self, done: float, total: float) -> None:
        """Show how far the stage has come (``done`` of ``total``)."""


@dataclass
class RunConfig:
    """Every stage's configuration (the stage dataclasses themselves) and the run's own options.

    ``map``: MapConfig, ``segment``: SegmentConfig, ``view``: ViewConfig, ``route``: RouteConfig.
    ``formats``: mission files to write (``plan`` always first). ``truth``: a simulator world file;
    when given, the written mission is also scored against its true mesh (coverage by surface
    area, leg clearance; :mod:`gatsbi_cli.mission.score`).
    """

    map: MapConfig
    segment: SegmentConfig
    view: ViewConfig
    route: RouteConfig
    mission: MissionConfig = field(default_factory=MissionConfig)
    solve_mode: str = "fast"
    solve_time: float | None = None
    seed: int = 1
    formats: tuple[str, ...] = ("plan", "wpl", "kml", "geojson", "csv")
    pictures: bool = True
    truth: str | None = None
    sorties: SortieConfig | None = None  #: battery-sized sorties / several drones (mission_*.plan)
    flights: FlightsConfig | None = None  #: the earlier flights of the site (--previous / --into)


@dataclass
class RunResult:
    """What a run produced: the report body, the files written and the time per stage (s)."""

    outdir: Path
    report: dict[str, Any]
    files: list[Path]
    stages: dict[str, float]


def _jsonable(obj: Any) -> Any:
    if obj is None or isinstance(obj, (bool, int, float, str)):
        return obj
    to_json = getattr(obj, "to_json", None)
    if callable(to_json):
        return _jsonable(to_json())
    if dataclasses.is_dataclass(obj) and not isinstance(obj, type):
        return {f.name: _jsonable(getattr(obj, f.name)) for f in dataclasses.fields(obj)}
    if isinstance(obj, dict):
        return {str(k): _jsonable(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_jsonable(v) for v in obj]
    return str(obj)


def effective_params(log: str | os.PathLike[str], cfg: RunConfig) -> dict[str, Any]:
    """The ``params.json`` body: every option of every stage as used."""
    return {
        "gatsbi": __version__,
        "log": str(log),
        "map": _jsonable(cfg.map),
        "segment": _jsonable(cfg.segment),
        "view": _jsonable(cfg.view),
        "solve": {"mode": cfg.solve_mode, "time_limit": cfg.solve_time, "seed": cfg.seed},
        "route": _jsonable(cfg.route),
        "mission": cfg.mission.to_json(),
        "formats": list(cfg.formats),
        "truth": cfg.truth,
        "sorties": cfg.sorties.to_json() if cfg.sorties is not None else None,
        "flights": cfg.flights.to_json() if cfg.flights is not None else None,
    }


class _NoProgress:
    """The ``stage(name)`` value when nobody draws progress."""

    def __enter__(self) -> _NoProgress:
        return self

    def __exit__(self, *_exc: object) -> None:
        return None

    def say(self, _msg: str) -> None:
        return None

    def step(self, _done: float, _total: float) -> None:
        return None


class _Clock:
    def __init__(self, say: Callable[[str], None]) -> None:
        self.say = say
        self.stages: dict[str, float] = {}
        self._t = time.perf_counter()

    def done(self, stage: str, what: str) -> None:
        now = time.perf_counter()
        self.stages[stage] = now - self._t
        self._t = now
        self.say(f"{stage}: {what} ({self.stages[stage]:.1f} s)")


def _import_stages() -> dict[str, ModuleType]:
    """The stage functions, with a clear error naming a stage that is not installed."""
    mods: dict[str, ModuleType] = {}
    for key, mod in (
        ("map", "gatsbi_cli.grid.mapping"),
        ("segment", "gatsbi_cli.segment"),
        ("inspect", "gatsbi_cli.inspect"),
        ("gtsp", "gatsbi_cli.gtsp"),
        ("motion", "gatsbi_cli.motion"),
    ):
        try:
            mods[key] = __import__(mod, fromlist=["_"])
        except ImportError as exc:
            raise GatsbiError(
                f"stage {key!r} is not available ({exc}); this gatsbi installation is incomplete"
            ) from None
    return mods


def validate_run(
    log: str | os.PathLike[str], outdir: str | os.PathLike[str], cfg: RunConfig
) -> World | None:
    """Every check that needs no stage: paths, solver options, the truth world. Returns the
    loaded truth world (or None), so that minutes of mapping never end in a usage error."""
    if not Path(log).exists():
        raise GatsbiError(f"log {str(log)!r} does not exist")
    check_output(outdir, [log, cfg.truth], option="-o", folder=True)
    if cfg.flights is not None:
        from gatsbi_cli.flights import check_flights

        check_flights(cfg.flights, outdir, log, cfg.map.pose_topic)
    if cfg.solve_time is not None and not (math.isfinite(cfg.solve_time) and cfg.solve_time > 0):
        raise UsageError(f"--time-limit {cfg.solve_time!r} must be a positive number of seconds")
    if isinstance(cfg.seed, bool) or not 0 <= int(cfg.seed) < 2**63:
        raise UsageError(f"--seed {cfg.seed!r} must be a non-negative integer below 2**63")
    cfg.mission.validate()
    from gatsbi_cli.inspect.plan_size import check_plan_size

    check_plan_size(cfg.map.res, cfg.view.view_max, cfg.view.clearance)
    if cfg.truth:
        from gatsbi_cli.sim import World

        return World.load(cfg.truth)
    return None


def run_pipeline(
    log: str | os.PathLike[str],
    outdir: str | os.PathLike[str],
    cfg: RunConfig,
    say: Callable[[str], None] | None = None,
    progress: ProgressFn | None = None,
    detail: Callable[[str], None] | None = None,
    stage: Callable[[str], AbstractContextManager[StageProgress]] | None = None,
) -> RunResult:
    """Run every stage on ``log`` and write the artifacts into ``outdir``.

    Parameters
    ----------
    log
        A ROS1 ``.bag``, ROS2 bag or ``.mcap`` recording with clouds and poses.
    outdir
        The run folder (created if missing). The artifacts appear in it only when every stage
        succeeded (see the module docstring).
    cfg
        Every stage's configuration.
    say
        Gets one line per stage.
    progress
        Wraps the mapping scan iterator (a progress bar).
    detail
        Gets the stages' own notes (lazy rounds, dropped viewpoints).
    stage
        ``stage(name)`` returns a context manager whose value has ``say(message)`` and
        ``step(done, total)`` for the plan, solve and route stages
        (e.g. :class:`gatsbi_cli.cli.progress.Stage`).

    Returns
    -------
    RunResult
        The report body, the files written and the time per stage.

    Raises
    ------
    GatsbiError
        Any stage's error (bad log, nothing to inspect, no safe route, ...); the folder is left
        as it was.
    UsageError
        A run option is out of range (checked before the first stage).
    """
    say = say or (lambda _m: None)
    stage = stage or (lambda _name: _NoProgress())
    truth = validate_run(log, outdir, cfg)
    st = _import_stages()
    out = Path(outdir)
    created = not out.exists()
    out.mkdir(parents=True, exist_ok=True)
    try:
        with _locked(out):
            staging = Path(tempfile.mkdtemp(prefix=".run-", dir=out))
            run_id = uuid.uuid4().hex[:12]
            try:
                res = _run_stages(
                    log, staging, cfg, st, truth, run_id, say, progress, detail, stage
                )
                files = _commit(staging, out, run_id)
            finally:
                shutil.rmtree(staging, ignore_errors=True)
    except BaseException:
        if created:  # a failed run leaves no folder it made itself (only when still empty)
            with contextlib.suppress(OSError):
                out.rmdir()
        raise
    res.outdir = out
    res.files = [*files, out / RUN_FILE]
    return res


def _run_stages(
    log: str | os.PathLike[str],
    out: Path,
    cfg: RunConfig,
    st: dict[str, ModuleType],
    truth: World | None,
    run_id: str,
    say: Callable[[str], None],
    progress: ProgressFn | None,
    detail: Callable[[str], None] | None,
    stage: Callable[[str], AbstractContextManager[StageProgress]],
) -> RunResult:
    run = _Run(log, out, cfg, st, truth, say, progress, detail, stage)
    run.write_params()
    run.map_and_segment()
    run.plan_stage()
    run.solve_stage()
    run.route_stage()
    run.export_stage()
    run.coverage_stage()
    run.sorties_stage()
    return run.report_stage(run_id)


class _Run:
    """One run's state, carried from stage to stage (each step below is one stage).

    The steps run in the order of :func:`_run_stages`; each reads what the earlier ones set.
    Every file a step writes is registered in ``files`` (moved into place by ``_commit``).
    """

    def __init__(
        self,
        log: str | os.PathLike[str],
        out: Path,
        cfg: RunConfig,
        st: dict[str, ModuleType],
        truth: World | None,
        say: Callable[[str], None],
        progress: ProgressFn | None,
        detail: Callable[[str], None] | None,
        stage: Callable[[str], AbstractContextManager[StageProgress]],
    ) -> None:
        self.log, self.out, self.cfg, self.st, self.truth = log, out, cfg, st, truth
        self.progress, self.detail, self.stage = progress, detail, stage
        self.files: list[Path] = []
        self.clock = _Clock(say)
        self.sorties: JsonDict | None = None

    def path(self, key: str) -> Path:
        """The staged path of artifact ``key``, registered as written."""
        p = self.out / ARTIFACTS[key]
        self.files.append(p)
        return p

    def write_params(self) -> None:
        params = effective_params(self.log, self.cfg)
        with atomic_write(self.path("params"), "w") as fh:
            json.dump(params, fh, indent=1, allow_nan=False)
            fh.write("\n")

    def map_and_segment(self) -> None:
        cfg, log = self.cfg, self.log
        if cfg.flights is not None:  # a later flight: its scans into the earlier flights' map
            from gatsbi_cli.flights import map_next_flight

            sm = map_next_flight(log, cfg.map, cfg.flights, progress=self.progress)
        else:
            sm = self.st["map"].build_map(log, cfg.map, progress=self.progress)
        if sm.home is None and cfg.mission.home is None:
            raise MissionError(
                f"log {str(log)!r} has no NavSatFix to geo-reference the mission; "
                "pass --home LAT,LON,ALT (WGS84 of the take-off point), e.g. --home 38.98,-76.94,40"
            )
        self.clock.done("map", f"{sm.counts()['occupied']} occupied voxels at {sm.res:g} m")
        sm = self.st["segment"].segment_map(sm, cfg.segment)
        sm.save(self.path("map"))
        self.clock.done("segment", f"{sm.counts().get('bridge', 0)} bridge voxels")
        self.sm: SiteMap = sm

    def plan_stage(self) -> None:
        with self.stage("plan") as sp:
            plan = self.st["inspect"].plan_viewpoints(self.sm, self.cfg.view, progress=sp.say)
        self.st["inspect"].write_plan(plan, self.path("plan"))
        self.files.append(self.out / (ARTIFACTS["plan"] + ".json"))
        c = plan.counts
        self.clock.done(
            "plan",
            f"{c['inspectable']} inspectable / {c['uninspectable']} uninspectable, "
            f"{c['vertices']} vertices",
        )
        self.plan: Plan = plan

    def solve_stage(self) -> None:
        cfg, plan = self.cfg, self.plan
        with self.stage("solve") as sp:
            res = self.st["gtsp"].solve(
                plan.instance,
                mode=cfg.solve_mode,
                time_limit=cfg.solve_time,
                seed=cfg.seed,
                progress=sp.step,
            )
        self.st["gtsp"].write_tour(
            self.path("tour"),
            res,
            instance_path=self.out / ARTIFACTS["plan"],
            name=plan.instance.name,
        )
        self.clock.done("solve", f"tour cost {res.cost} cm")
        self.res: SolveResult = res

    def route_stage(self) -> None:
        detail = self.detail
        with self.stage("route") as sp:

            def route_note(msg: str) -> None:
                sp.say(msg)
                if detail is not None:
                    detail(msg)

            route = self.st["motion"].route_tour(
                self.sm, self.plan, self.res.tour, self.cfg.route, progress=route_note
            )
        route.save(self.path("route"))
        dropped = len(route.summary.get("dropped", []) or [])
        self.clock.done(
            "route",
            f"{plural(len(route.photos()), 'photo')}, {route.summary.get('flown_length_m')} m flown"
            + (
                f", {plural(dropped, 'viewpoint')} dropped (reasons in site.route; -v lists them)"
                if dropped
                else ""
            ),
        )
        self.route: Route = route

    def export_stage(self) -> None:
        from gatsbi_cli.mission import as_route_data, build_mission, write_mission

        cfg = self.cfg
        rd = as_route_data(self.route)
        tg = self.plan.meta.get("takeoff_ground")
        if rd.takeoff_ground is None and tg:
            rd.takeoff_ground = (float(tg[0]), float(tg[1]), float(tg[2]))
        launch = (
            (float(tg[0]), float(tg[1]), float(tg[2]))
            if tg and cfg.mission.launch is None
            else cfg.mission.launch
        )
        self.mcfg = dataclasses.replace(cfg.mission, launch=launch)
        self.rd: RouteData = rd
        self.mission = build_mission(rd, self.mcfg)
        self.mpath = self.out / f"mission{MISSION_SUFFIX['plan']}"
        write_mission(self.mission, self.mpath, "plan")
        if self.cfg.flights is not None and self._fly_through_repeats():
            self.rd = as_route_data(self.route)
            self.rd.takeoff_ground = rd.takeoff_ground
            self.mission = build_mission(self.rd, self.mcfg)
            write_mission(self.mission, self.mpath, "plan")
        self.files.append(self.mpath)
        self.clock.done("export", f"{len(self.mission.items)} mission items")

    def _fly_through_repeats(self) -> bool:
        """Photo points of a later flight's mission that, read back from the written file, see
        only faces the earlier flights photographed become plain waypoints (same path, no
        photo); the route file is rewritten. Whether any did."""
        from gatsbi_cli.flights import repeat_photos
        from gatsbi_cli.mission.build import resolve_geo
        from gatsbi_cli.route_file import make_waypoint

        at = resolve_geo(self.rd, self.mcfg)[1]
        rep = set(repeat_photos(self.sm, self.plan.meta, self.mpath, at).tolist())
        if not rep:
            return False
        k = 0
        wps = []
        for w in self.route.waypoints:
            if w["kind"] == "photo":
                if k in rep:
                    w = make_waypoint(w["position"], "path")
                k += 1
            wps.append(w)
        self.route.waypoints = wps
        self.route.summary["photos"] = len(self.route.photos())
        self.route.summary["repeat_photos_flown_through"] = len(rep)
        self.route.save(self.out / ARTIFACTS["route"])  # staged and registered by route_stage
        self.clock.say(
            f"{plural(len(rep), 'photo point')} of the mission would see only faces the earlier "
            "flights photographed: flown through without a photo"
        )
        return True

    def coverage_stage(self) -> None:
        """Coverage read back from the written mission file, not from the plan's bookkeeping;
        then the other mission formats, which carry each photo's GSD."""
        from gatsbi_cli.mission import write_mission
        from gatsbi_cli.mission.build import resolve_geo
        from gatsbi_cli.mission.score import score_written_mission

        self.launch = resolve_geo(self.rd, self.mcfg)[1]
        # the truth world was loaded and checked by validate_run before the first stage
        coverage, gsd = score_written_mission(
            self.mpath, self.sm, self.plan.meta, self.launch, self.truth
        )
        self.coverage, self.gsd = coverage, gsd
        for ph, g in zip(self.mission.photos, gsd, strict=True):
            ph.gsd_mm = g
        self.fmts = list(dict.fromkeys(("plan", *self.cfg.formats)))
        for fmt in self.fmts[1:]:
            p = self.out / f"mission{MISSION_SUFFIX[fmt]}"
            write_mission(self.mission, p, fmt)
            self.files.append(p)
        cm = coverage["map"]
        line = f"{100 * cm['fraction']:.1f} % of the inspectable surface (map)"
        if "truth" in coverage:
            ct = coverage["truth"]
            line += (
                f", {100 * ct['fraction']:.1f} % (true mesh), min clearance "
                f"{ct.get('min_clearance_m', float('nan')):.2f} m"
            )
        if self.cfg.flights is not None:
            from gatsbi_cli.flights import flights_coverage_of_mission

            self.flights = flights_coverage_of_mission(
                self.sm, self.plan.meta, self.mpath, self.launch, self.truth
            )
        self.clock.done("coverage", line)

    def sorties_stage(self) -> None:
        if self.cfg.sorties is None:
            return
        from gatsbi_cli.mission.sorties import MapRouter, plan_sorties, write_sorties

        keep_out = (self.plan.meta.get("view") or {}).get("keep_out")
        router = MapRouter(self.sm, self.route.params, self.cfg.seed, self.detail, keep_out)
        splan = plan_sorties(self.rd, self.launch, self.cfg.sorties, router, progress=self.detail)
        self.files += write_sorties(splan, self.rd, self.mcfg, self.out)
        self.sorties = splan.to_json()
        with atomic_write(
            self.out / SORTIES_FILE, "w"
        ) as fh:  # kept when 'gatsbi report' re-renders
            json.dump(self.sorties, fh, indent=1, allow_nan=False)
            fh.write("\n")
        self.files.append(self.out / SORTIES_FILE)
        self.clock.done("sorties", f"{plural(len(splan.sorties), 'sortie')}")

    def report_stage(self, run_id: str) -> RunResult:
        from gatsbi_cli.report import build_report, render_pictures, write_report

        cfg, res, clock, out = self.cfg, self.res, self.clock, self.out
        doc = build_report(
            sm=self.sm,
            plan_meta=self.plan.meta,
            route=self.rd,
            tour={
                "cost_cm": int(res.cost),
                "length_m": round(res.cost / 100.0, 2),
                "time_s": round(res.time_s, 3),
                "mode": res.mode,
                "seed": res.seed,
            },
            mission={
                "file": ARTIFACTS["mission"],
                "items": len(self.mission.items),
                "home": list(self.mission.home_lla),
                "formats": self.fmts,
                "photo_gsd_mm": self.gsd,
            },
            stages=clock.stages,
            speed=cfg.mission.speed or DEFAULT_SPEED,
            hold_s=cfg.mission.hold_s,
            coverage=self.coverage,
            source=Path(self.log).name,
            model=cfg.sorties.model if cfg.sorties is not None else None,
        )
        doc["run_id"] = run_id
        if self.cfg.flights is not None:
            doc["flights"] = self.flights
        if self.sorties is not None:
            doc["sorties"] = self.sorties
        if cfg.pictures:
            pics = render_pictures(out, self.sm, self.plan.meta, self.rd, title=Path(self.log).name)
            self.files += pics
            doc["pictures"] = [p.name for p in pics]
            clock.done("report", "pictures")
            doc["stages_s"] = {k: round(v, 3) for k, v in clock.stages.items()}
            doc["total_s"] = round(sum(clock.stages.values()), 3)
        write_report(doc, out)
        self.files.append(out / ARTIFACTS["report"])
        return RunResult(out, doc, self.files, clock.stages)

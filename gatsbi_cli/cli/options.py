"""One definition of every stage option, shared by the stage commands and ``gatsbi run``.

Each stage has an option group (a decorator adding its click options) and a builder that turns
the parsed values into the stage's config dataclass, so ``gatsbi plan --view`` and ``gatsbi run
--view`` cannot drift apart in name, meaning, default, parsing or exit status. Where ``gatsbi
run`` needs a default of its own it is listed in :data:`RUN_DEFAULTS` with the reason, and the
reason is shown in ``gatsbi run --help``.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any, TypeVar

import click

from gatsbi_cli.cli.common import parse_box, parse_floats, parse_range
from gatsbi_cli.errors import UsageError

F = TypeVar("F", bound=Callable[..., Any])

#: defaults of ``gatsbi run`` that differ from the stage command's, each with its reason
RUN_DEFAULTS: dict[str, tuple[Any, str]] = {
    "planner_time": (
        0.2,
        "run plans every leg of a whole bridge at once; the grid search finds most blocked "
        "legs first, RRT-Connect only tries the rest",
    ),
    "max_resolves": (10, "run keeps the lazy loop short; each re-solve starts from the last tour"),
}

CLEARANCE_HELP = (
    "Min distance from viewpoints and legs to every occupied or unknown voxel box, metres "
    "[default: 1 m + the map resolution: a surface can lie inside a voxel that grazing rays "
    "marked free, so 1 m + one voxel from the boxes keeps 1 m from the real surface]."
)


def _apply(decorators: list[Callable[[F], F]]) -> Callable[[F], F]:
    def deco(f: F) -> F:
        for d in reversed(decorators):
            f = d(f)
        return f

    return deco


def _run_default(name: str, default: Any, for_run: bool) -> tuple[Any, str]:
    """(default, help suffix) for option ``name``: the stage's, or run's own with its reason."""
    if for_run and name in RUN_DEFAULTS:
        value, why = RUN_DEFAULTS[name]
        return value, f" [run's default {value}: {why}]"
    return default, ""


# --------------------------------------------------------------------------------------- parsing


def parse_labels(values: tuple[str, ...] | str | None) -> tuple[int, ...]:
    """``--bridge-label 1`` / ``--bridge-label 1,2`` / repeated -> the label values."""
    if values is None:
        return ()
    texts = (values,) if isinstance(values, str) else tuple(values)
    out: list[int] = []
    for text in texts:
        try:
            vals = [int(v) for v in str(text).split(",") if v.strip() != ""]
        except ValueError:
            vals = []
        if not vals:
            raise UsageError(f"--bridge-label {text!r} must be integers N[,M...], e.g. 1")
        out += vals
    return tuple(out)


def parse_yawed_box(text: str, option: str) -> tuple[Any, Any, float | None]:
    """``x0,y0,z0:x1,y1,z1`` with an optional yaw in degrees as ``@YAW`` or ``:YAW`` about the
    box centre -> (lo, hi, yaw_deg or None)."""
    body, at, yaw = text.partition("@")
    if not at:
        parts = text.split(":")
        if len(parts) == 3:
            body, yaw = ":".join(parts[:2]), parts[2]
    lo, hi = parse_box(body, option)
    if yaw:
        try:
            y = float(yaw)
        except ValueError:
            y = float("nan")
        if not (abs(y) <= 360):
            raise UsageError(
                f"{option} {text!r}: the yaw must be degrees in [-360, 360], e.g. 10,-4,2:52,6,14@30"
            )
        return lo, hi, y
    return lo, hi, None


def extrinsic_rad(ext: tuple[float, ...]) -> tuple[float, float, float, float, float, float]:
    """CLI angles are degrees (like every angle option); the library takes radians."""
    import math

    return (
        ext[0],
        ext[1],
        ext[2],
        math.radians(ext[3]),
        math.radians(ext[4]),
        math.radians(ext[5]),
    )


# ------------------------------------------------------------------------------------------ plan


def clearance_option() -> Callable[[F], F]:
    """``--clearance``: one option for viewpoints (plan) and legs (route), same default."""
    return click.option("--clearance", type=float, default=None, help=CLEARANCE_HELP)


def view_options(for_run: bool = False) -> Callable[[F], F]:
    """Options of ``gatsbi plan`` (the View model); ``--clearance`` is added separately."""
    return _apply(
        [
            click.option(
                "--view",
                "view",
                default="2:10",
                show_default=True,
                help="Distance band MIN:MAX metres from the face centre.",
            ),
            click.option(
                "--cone",
                type=float,
                default=20.0,
                show_default=True,
                help="Viewing-cone half-angle around the face normal, degrees (0 = straight on), < 90.",
            ),
            click.option(
                "--min-alt",
                type=float,
                default=None,
                help="Lowest viewpoint height above home (home p_map z, else take-off z), metres.",
            ),
            click.option(
                "--max-alt",
                type=float,
                default=None,
                help="Highest viewpoint height above home, metres.",
            ),
            click.option(
                "--keep-out",
                "keep_out",
                multiple=True,
                metavar="x0,y0,z0:x1,y1,z1",
                help="Box no viewpoint may lie in (map frame); repeatable.",
            ),
            click.option(
                "--model",
                type=click.Choice(["cover", "paper"]),
                default="cover",
                show_default=True,
                help="cover: choose photos by their camera footprints over the exposed bridge "
                "surface (undersides included); paper: one GTSP set per voxel/cell seen within "
                "--cone, as in the GATSBI paper (gatsbi 0.1's tours).",
            ),
            click.option(
                "--camera",
                "camera",
                default="h20-wide",
                show_default=True,
                metavar="NAME|HxV[:W]|sensor:WxH:F[:W]",
                help="Inspection camera: a preset (h20-wide, h30-wide, p1-35, m3e-wide, generic), "
                "fields of view HFOVxVFOV degrees with an optional image width in pixels "
                "(70x55:4000), or sensor:WxH:FOCAL[:WIDTH] in mm (sensor:35.9x24:35:8192).",
            ),
            click.option(
                "--max-incidence",
                type=float,
                default=60.0,
                show_default=True,
                help="Largest angle between a sight line and the surface normal for a face to "
                "count as photographed, degrees (cover model).",
            ),
            click.option(
                "--gsd",
                type=float,
                default=None,
                metavar="MM",
                help="Ground sampling distance, mm per pixel, at the far end of the band: sets "
                "MAX of --view from the camera's field of view and image width.",
            ),
            click.option(
                "--gimbal-pitch",
                "gimbal_pitch",
                default=None,
                help="Camera pitch range MIN:MAX degrees (0 level, negative down); MAX > 0 "
                "allows undersides [default: the camera's, e.g. -90:30 for h20-wide; -90:0 with "
                "--model paper].",
            ),
            click.option(
                "--unknown-is-free",
                is_flag=True,
                help="Unknown voxels do not block the line of sight (viewpoints stay in known "
                "free space).",
            ),
            click.option(
                "--inspect-res",
                type=float,
                default=2.0,
                show_default=True,
                help="Inspection cell size, metres (one GTSP cluster per cell; 0 = the map "
                "resolution, one per voxel). 2 m keeps a 50 m bridge within a minute; 1 m is "
                "4x the cells.",
            ),
            click.option(
                "--max-candidates",
                type=int,
                default=None,
                help="Viewpoints kept per cluster by farthest-point sampling; 0 keeps all "
                "[default: auto, 4..30 aiming at <= 3000 vertices].",
            ),
            click.option(
                "--start",
                default=None,
                metavar="x,y,z",
                help="Take-off point (map frame) [default: the map's first pose].",
            ),
        ]
    )


def view_config(o: dict[str, Any]) -> Any:
    """ViewConfig from the parsed plan options (+ ``clearance``)."""
    from gatsbi_cli.inspect import ViewConfig

    vmin, vmax = parse_range(o["view"], "--view", "2:10")
    from gatsbi_cli.inspect.camera import parse_camera

    gimbal = None
    if o.get("gimbal_pitch") is not None:
        gimbal = parse_range(o["gimbal_pitch"], "--gimbal-pitch", "-90:0", allow_equal=True)
    ires = o["inspect_res"]
    if ires is not None and not (ires >= 0):
        raise UsageError(f"--inspect-res {ires!r} must be >= 0 metres (0 = the map resolution)")
    start = parse_floats(o["start"], 3, "--start", "0,0,0.5") if o["start"] else None
    return ViewConfig(
        view_min=vmin,
        view_max=vmax,
        cone_deg=o["cone"],
        clearance=o["clearance"],
        min_alt=o["min_alt"],
        max_alt=o["max_alt"],
        keep_out=[parse_box(b, "--keep-out") for b in o["keep_out"]],
        gimbal_pitch=gimbal,
        unknown_is_free=o["unknown_is_free"],
        inspect_res=ires or None,
        max_candidates=o["max_candidates"],
        start=(start[0], start[1], start[2]) if start else None,
        model=o.get("model", "cover"),
        camera=parse_camera(o.get("camera")),
        max_incidence=o.get("max_incidence", 60.0),
        gsd=o.get("gsd"),
    )


# ----------------------------------------------------------------------------------------- route


def route_options(for_run: bool = False) -> Callable[[F], F]:
    """Options of ``gatsbi route`` shared with ``gatsbi run`` (``--clearance``, ``--seed`` and
    the solver mode are added by each command)."""
    pt, pt_why = _run_default("planner_time", 0.5, for_run)
    st, st_why = _run_default("resolve_time", None, for_run)
    mr, mr_why = _run_default("max_resolves", 20, for_run)
    return _apply(
        [
            click.option(
                "--dd",
                type=float,
                default=1.25,
                show_default=True,
                help="Discrepancy ratio: a leg planned longer than DD x its straight line "
                "updates the edge cost and re-solves.",
            ),
            click.option(
                "--planner-time",
                type=float,
                default=pt,
                show_default=True,
                help="RRT-Connect seconds per blocked leg it tries (with --leg-planner rrt a "
                "failure is retried once with 4x)." + pt_why,
            ),
            click.option(
                "--leg-planner",
                type=click.Choice(["grid", "rrt+grid", "rrt"]),
                default="grid",
                show_default=True,
                help="Blocked legs: 'grid' searches the safe grid first (A*, complete on its "
                "nodes, deterministic; at most 20 bytes a grid node) and tries RRT-Connect when it "
                "finds nothing; 'rrt+grid' the other way round; 'rrt' is RRT-Connect alone (the "
                "paper's planner).",
            ),
            click.option(
                "--max-resolves",
                "--max-iterations",
                "max_resolves",
                type=int,
                default=mr,
                show_default=True,
                help="Cap on GTSP re-solves of the lazy edge loop." + mr_why,
            ),
            click.option(
                "--resolve-time",
                type=float,
                default=st,
                show_default=st is not None,
                help="Time limit of each warm GTSP re-solve, seconds [default: the budget "
                "share alone]." + st_why,
            ),
            click.option(
                "--solve-budget",
                type=float,
                default=0.005,
                show_default=True,
                help="Share of the solve mode's trial budget per warm re-solve (smaller: "
                "faster, longer tours).",
            ),
            click.option(
                "--unknown-clearance",
                type=float,
                default=None,
                help="Metres kept from unknown voxels (default: --clearance; 0: only never "
                "enter one, the plan's own viewpoint rule).",
            ),
            click.option(
                "--unknown-free",
                is_flag=True,
                help="Fly through unknown voxels (default: unknown is an obstacle).",
            ),
        ]
    )


def route_config(o: dict[str, Any], seed: int, solve_mode: str) -> Any:
    """RouteConfig from the parsed route options."""
    from gatsbi_cli.motion import RouteConfig

    return RouteConfig(
        dd=o["dd"],
        clearance=o["clearance"],
        planner_time=o["planner_time"],
        leg_planner=o["leg_planner"],
        seed=seed,
        max_iterations=o["max_resolves"],
        unknown_is_obstacle=not o["unknown_free"],
        unknown_clearance=o["unknown_clearance"],
        solve_mode=solve_mode,
        solve_time=o["resolve_time"],
        solve_budget=o["solve_budget"],
    )


def seed_option(help_text: str = "Seed of every random choice; same seed, same result.") -> Any:
    """``--seed``: a non-negative integer below 2**63."""
    return click.option(
        "--seed",
        type=click.IntRange(0, 2**63 - 1),
        default=1,
        show_default=True,
        help=help_text,
    )


# --------------------------------------------------------------------------------------- sorties


def sortie_options() -> Callable[[F], F]:
    """``--endurance``, ``--reserve``, ``--drones`` and the climb/descent speeds: battery-sized
    sorties (``gatsbi export-mission`` and ``gatsbi run``)."""
    return _apply(
        [
            click.option(
                "--endurance",
                type=float,
                default=None,
                metavar="MIN",
                help="Battery endurance in minutes: split the mission into sorties that each "
                "start and end at the take-off and fit it (minus --reserve); writes "
                "mission_1.plan, mission_2.plan, ...",
            ),
            click.option(
                "--reserve",
                default=None,
                metavar="PCT",
                help="Share of the endurance kept in reserve [default: 25%].",
            ),
            click.option(
                "--drones",
                type=int,
                default=None,
                metavar="K",
                help="Divide the photos among K drones (same take-off) so the longest drone's "
                "flight is as short as possible; writes mission_d1_s1.plan, ...",
            ),
            click.option(
                "--climb-speed",
                type=float,
                default=None,
                help="Take-off climb speed for the sortie time estimate, m/s [default: --speed].",
            ),
            click.option(
                "--descent-speed",
                type=float,
                default=None,
                help="Final descent speed for the sortie time estimate, m/s [default: --speed].",
            ),
        ]
    )


def sortie_config(
    o: dict[str, Any],
    speed: float | None,
    hold_s: float,
    seed: int = 1,
    homes: tuple[str, ...] = (),
) -> Any:
    """SortieConfig from the parsed sortie options, or None when no sortie option was given."""
    from gatsbi_cli.mission.build import DEFAULT_SPEED
    from gatsbi_cli.mission.sorties import FlightModel, SortieConfig, parse_reserve

    if o["endurance"] is None and o["drones"] is None:
        for name in ("reserve", "climb_speed", "descent_speed"):
            if o[name] is not None:
                raise UsageError(f"--{name.replace('_', '-')} needs --endurance or --drones")
        _drone_homes(homes, None)
        return None
    if o["reserve"] is not None and o["endurance"] is None:
        raise UsageError("--reserve needs --endurance")
    cfg = SortieConfig(
        endurance_min=o["endurance"],
        reserve=parse_reserve(o["reserve"] if o["reserve"] is not None else "25%"),
        drones=1 if o["drones"] is None else o["drones"],
        model=FlightModel(
            cruise=speed if speed is not None else DEFAULT_SPEED,
            climb=o["climb_speed"],
            descent=o["descent_speed"],
            hold_s=hold_s,
        ),
        seed=seed,
        homes=_drone_homes(homes, o["drones"]),
    )
    cfg.check()
    return cfg


def _drone_homes(
    homes: tuple[str, ...], drones: int | None
) -> tuple[tuple[float, float, float], ...]:
    """Several ``--home``: one per drone (WGS84, the altitude made ellipsoidal)."""
    if len(homes) <= 1:
        return ()
    from gatsbi_cli.mission.build import home_option

    if drones is None or len(homes) != drones:
        raise UsageError(
            f"{len(homes)} --home values need --drones {len(homes)} (one --home per drone)"
        )
    parsed = [home_option(h) for h in homes]
    return tuple((h.lat, h.lon, h.alt) for h in parsed)


# --------------------------------------------------------------------------- several flights


def _path_option(name: str, metavar: str, help: str, folder: bool = False) -> Callable[[F], F]:
    """An optional path option (no default): a folder with ``folder``, else a file."""
    kind = click.Path(file_okay=False) if folder else click.Path(dir_okay=False)
    return click.option(name, type=kind, default=None, metavar=metavar, help=help)


def flight_options(for_run: bool = False) -> Callable[[F], F]:
    """``--into`` (and ``--previous`` for run), ``--photo-topic``, ``--flown-mission``."""
    opts = []
    if for_run:
        opts.append(
            _path_option(
                "--previous",
                "OUTDIR",
                "Output folder of the earlier 'gatsbi run' of this site: insert LOG's scans "
                "into its map, mark what LOG's photos saw as inspected, plan only the rest.",
                folder=True,
            )
        )
    opts += [
        _path_option(
            "--into",
            "MAP",
            "Site map (.gmap) of the earlier flights: LOG's scans are inserted into it and "
            "LOG's photos recorded (one frame through NavSatFix; another site is refused).",
        ),
        click.option(
            "--photo-topic",
            default=None,
            help="The photo events of LOG: a mavros_msgs/CameraImageCaptured topic, or a "
            "sensor_msgs/Image / CompressedImage topic (with --flown-mission) [default: the only one].",
        ),
        _path_option(
            "--flown-mission",
            "MISSION",
            "The mission LOG flew (.plan / .waypoints): gimbal pitch for image stamps, or, "
            "without photo events, its photo points the flight passed within their acceptance "
            "radius.",
        ),
    ]
    return _apply(opts)


def flights_config(o: dict[str, Any]) -> Any:
    """FlightsConfig from the parsed options, or None without ``--previous`` / ``--into``."""
    from gatsbi_cli.errors import UsageError
    from gatsbi_cli.flights import FlightsConfig

    prev, into = o.get("previous"), o.get("into")
    if prev is None and into is None:
        for name in ("photo_topic", "flown_mission"):
            if o.get(name) is not None:
                opt = "--previous or --into" if "previous" in o else "--into"
                raise UsageError(f"--{name.replace('_', '-')} needs {opt} (the earlier flights)")
        return None
    if prev is not None and into is not None:
        raise UsageError("--previous and --into exclude each other; give one")
    cfg = FlightsConfig(prev, into, o.get("photo_topic"), o.get("flown_mission"))
    cfg.map_path()
    return cfg

"""``gatsbi export-mission ROUTE``: a route as a QGroundControl .plan, WPL, KML, GeoJSON, CSV,
DJI WPML .kmz or Litchi CSV."""

from __future__ import annotations

import sys
from typing import Any

import click

from gatsbi_cli.cli.common import echo_json, note, parse_floats
from gatsbi_cli.cli.options import sortie_options

FORMAT_CHOICES = ("plan", "wpl", "kml", "geojson", "csv", "kmz", "litchi")
_MAV = ("firmware", "gimbal", "camera", "hover_speed", "acceptance_radius")
_FENCE = ("geofence_margin", "no_geofence")
_POINTS_ONLY = (*_MAV, "speed", "hold_s", "rally", "alt_frame", "end")
# options each format cannot hold, with the reason said in the error
IGNORED: dict[str, tuple[tuple[str, ...], str]] = {
    "plan": (("drone",), "only DJI .kmz files name an aircraft"),
    "wpl": (
        ("drone", "rally", "hover_speed", *_FENCE),
        "a QGC WPL file holds mission items only (no rally points, geofence or hover speed)",
    ),
    "kml": ((*_POINTS_ONLY, "drone"), "KML holds the route and photo points, not flight settings"),
    "geojson": (
        (*_POINTS_ONLY, "drone"),
        "GeoJSON holds the route and photo points, not flight settings",
    ),
    "csv": (
        (*_POINTS_ONLY, *_FENCE, "drone"),
        "the photo CSV holds one row per photo, not flight settings",
    ),
    "kmz": (
        (*_MAV, "rally", *_FENCE),
        "DJI WPML has no MAVLink commands, rally points or geofence",
    ),
    "litchi": (
        (*_MAV, "rally", "end", "drone", *_FENCE),
        "a Litchi CSV holds waypoints only (finish action, aircraft and fences are set in Litchi)",
    ),
}


def _option_name(param: str) -> str:
    return "--" + {"hold_s": "hold", "as_json": "json"}.get(param, param).replace("_", "-")


def refuse_ignored(fmt: str, given: set[str]) -> None:
    """Raise a UsageError when an option given on the command line does nothing for ``fmt``."""
    from gatsbi_cli.errors import UsageError

    names, why = IGNORED[fmt]
    bad = [n for n in names if n in given]
    if bad:
        raise UsageError(
            f"{', '.join(_option_name(n) for n in bad)} "
            f"{'does' if len(bad) == 1 else 'do'} not apply to --format {fmt}: {why}"
        )


def stdout_is_terminal() -> bool:
    """True when stdout is a terminal (machine output is then refused)."""
    return sys.stdout.isatty()


@click.command("export-mission")
@click.argument("route", type=click.Path(dir_okay=False, allow_dash=True))
@click.option(
    "-o",
    "--output",
    default=None,
    help="Output file; '-' = stdout [default: stdout when it is a pipe or file; on a terminal "
    "-o is required].",
)
@click.option(
    "--format",
    "fmt",
    type=click.Choice(FORMAT_CHOICES),
    default=None,
    help="Output format [default: from the suffix of -o: .plan .waypoints .kml .geojson .csv "
    ".kmz; stdout: plan]. litchi writes Litchi's mission CSV (-o NAME.csv).",
)
@click.option(
    "--drone",
    default=None,
    help="DJI aircraft of --format kmz: m300, m350 (H20T), m30, m30t, m3e, m3t [default: m350].",
)
@click.option(
    "--home",
    multiple=True,
    help="WGS84 LAT,LON and ALT in metres above mean sea level (EGM96) of the launch point "
    "[default: the route's geo-reference from the log's NavSatFix]; with --drones K, once per "
    "drone (the first is drone 1's).",
)
@click.option(
    "--force",
    is_flag=True,
    help="Accept a --home more than 5 km from the log's own NavSatFix.",
)
@click.option(
    "--launch",
    default=None,
    help="Map-frame X,Y,Z of the launch point [default: the route's take-off ground point].",
)
@click.option(
    "--firmware",
    type=click.Choice(["px4", "ardupilot"]),
    default="px4",
    show_default=True,
    help="firmwareType of the .plan (12 PX4, 3 ArduPilot).",
)
@click.option(
    "--gimbal",
    type=click.Choice(["mount", "manager"]),
    default="mount",
    show_default=True,
    help="Gimbal pitch as DO_MOUNT_CONTROL (205) or DO_GIMBAL_MANAGER_PITCHYAW (1000).",
)
@click.option(
    "--camera",
    type=click.Choice(["capture", "digicam"]),
    default="capture",
    show_default=True,
    help="Photo as IMAGE_START_CAPTURE (2000, one shot) or DO_DIGICAM_CONTROL (203).",
)
@click.option(
    "--speed",
    type=float,
    default=None,
    help="Cruise speed in m/s; also adds DO_CHANGE_SPEED after take-off [default: 3, no speed item].",
)
@click.option(
    "--hover-speed",
    type=float,
    default=None,
    help="hoverSpeed of the .plan in m/s [default: --speed].",
)
@click.option(
    "--hold",
    "hold_s",
    type=float,
    default=1.0,
    show_default=True,
    help="Seconds to hover at each photo point before the photo.",
)
@click.option(
    "--acceptance-radius",
    type=float,
    default=0.5,
    show_default=True,
    help="Waypoint acceptance radius in metres.",
)
@click.option(
    "--geofence-margin",
    type=float,
    default=5.0,
    show_default=True,
    help="Inclusion geofence: the route's convex hull grown by this many metres.",
)
@click.option("--no-geofence", is_flag=True, help="Write no geofence.")
@click.option("--rally", is_flag=True, help="Add a rally point above the launch point.")
@click.option(
    "--alt-frame",
    type=click.Choice(["relative", "amsl"]),
    default="relative",
    show_default=True,
    help="Altitudes relative to home (frame 3) or above mean sea level, EGM96 (frame 0; "
    "kmz: EGM96 template, WGS84 ellipsoidal wayline).",
)
@click.option(
    "--end",
    type=click.Choice(["rtl", "land"]),
    default="rtl",
    show_default=True,
    help="Finish with NAV_RETURN_TO_LAUNCH or NAV_LAND at the launch point.",
)
@sortie_options()
@click.option(
    "--map",
    "map_path",
    type=click.Path(dir_okay=False),
    default=None,
    help="Site map for the sorties' legs to and from the take-off [default: site.gmap beside "
    "ROUTE].",
)
@click.option(
    "--json", "as_json", is_flag=True, help="Print a JSON summary on stdout (needs -o FILE)."
)
def cmd(
    route: str,
    output: str | None,
    fmt: str | None,
    drone: str | None,
    home: tuple[str, ...],
    force: bool,
    launch: str | None,
    firmware: str,
    gimbal: str,
    camera: str,
    speed: float | None,
    hover_speed: float | None,
    hold_s: float,
    acceptance_radius: float,
    geofence_margin: float,
    no_geofence: bool,
    rally: bool,
    alt_frame: str,
    end: str,
    as_json: bool,
    map_path: str | None,
    **sortie: Any,
) -> None:
    """Export ROUTE (from 'gatsbi route') as a mission a ground station, autopilot, DJI Pilot 2
    or Litchi flies."""
    from gatsbi_cli.geo import check_home_near
    from gatsbi_cli.mission import MissionConfig, load_route
    from gatsbi_cli.mission.build import home_option

    output = _output_or_stdout(output, as_json, route)
    f = _checked_format(click.get_current_context(), output, fmt, alt_frame, drone, no_geofence)
    drone_name = drone or "m350"
    scfg, map_path = _sortie_setup(sortie, speed, hold_s, f, output, map_path, route, home)
    launch_xyz = parse_floats(launch, 3, "--launch", "0,0,0.2") if launch else None
    cfg = MissionConfig(
        firmware=firmware,
        gimbal=gimbal,
        camera=camera,
        speed=speed,
        hover_speed=hover_speed,
        hold_s=hold_s,
        acceptance_radius=acceptance_radius,
        geofence_margin=None if no_geofence else geofence_margin,
        rally=rally,
        alt_frame=alt_frame,
        end=end,
        home=home_option(home[0]) if home else None,
        launch=(launch_xyz[0], launch_xyz[1], launch_xyz[2]) if launch_xyz else None,
    )
    rd = load_route(route)
    if cfg.home is not None:
        far = check_home_near(cfg.home, rd.home, force=force)
        if far:
            note(far)
    if scfg is not None:
        _export_sorties(rd, output, cfg, scfg, map_path or "", as_json)
        return
    m = _export(rd, output, cfg, f, drone_name)
    for n in m.notes:
        note(n)
    note(
        f"mission: {len(m.photos)} photos, {len(m.items)} items, home {m.home_lla[0]:.7f},{m.home_lla[1]:.7f},{m.home_lla[2]:.2f} m MSL (EGM96)"
        + ("" if output == "-" else f" -> {output}")
    )
    if as_json:
        echo_json(
            {
                "output": output,
                "home": list(m.home_lla),
                "format": f,
                "counts": m.counts(),
                "geofence_vertices": len(m.geofence),
                "notes": m.notes,
            }
        )


def _output_or_stdout(output: str | None, as_json: bool, route: str) -> str:
    """``-o`` checked: never a terminal, never an input; ``-`` (stdout) when omitted."""
    from gatsbi_cli.errors import UsageError
    from gatsbi_cli.fileio import check_output

    if output is None:
        if stdout_is_terminal():
            raise UsageError(
                "the mission is machine output and stdout is a terminal; write it to a file "
                "with -o mission.plan (or -o - to print it here)"
            )
        output = "-"
    if as_json and output == "-":
        raise UsageError("--json prints on stdout; give the mission a file with -o FILE")
    check_output(output, [route])  # an input is never overwritten, whatever its suffix
    return output


def _checked_format(
    ctx: click.Context,
    output: str,
    fmt: str | None,
    alt_frame: str,
    drone: str | None,
    no_geofence: bool,
) -> str:
    """The mission format (from ``--format`` or the suffix), with the options it ignores refused."""
    from gatsbi_cli.errors import GatsbiError, UsageError
    from gatsbi_cli.mission.writers import format_for

    try:
        f = format_for(output, fmt)
    except GatsbiError as exc:
        raise UsageError(str(exc)) from None
    given = {
        p.name
        for p in ctx.command.params
        if p.name and ctx.get_parameter_source(p.name) == click.core.ParameterSource.COMMANDLINE
    }
    refuse_ignored(f, given)
    if f == "litchi" and alt_frame == "amsl":
        raise UsageError(
            "--alt-frame amsl does not apply to --format litchi: Litchi altitudes are relative "
            "to the take-off point"
        )
    if f == "kmz":
        from gatsbi_cli.mission.wpml import drone_preset

        try:
            drone_preset(drone or "m350")
        except GatsbiError as exc:
            raise UsageError(str(exc)) from None
    if (
        no_geofence
        and ctx.get_parameter_source("geofence_margin") == click.core.ParameterSource.COMMANDLINE
    ):
        raise UsageError("--geofence-margin and --no-geofence exclude each other")
    return f


def _sortie_setup(
    sortie: dict[str, Any],
    speed: float | None,
    hold_s: float,
    f: str,
    output: str,
    map_path: str | None,
    route: str,
    homes: tuple[str, ...] = (),
) -> tuple[Any, str | None]:
    """(SortieConfig or None, the site map for the sorties' legs) from the sortie options."""
    from pathlib import Path

    from gatsbi_cli.cli.options import sortie_config
    from gatsbi_cli.errors import UsageError

    scfg = sortie_config(sortie, speed, hold_s, homes=homes)
    if scfg is None and map_path is not None:
        raise UsageError("--map is for sorties: give --endurance or --drones")
    if scfg is None:
        return None, map_path
    if f != "plan" or output == "-":
        raise UsageError(
            "--endurance/--drones write one QGroundControl .plan per sortie: give "
            "-o NAME.plan (NAME_1.plan, NAME_2.plan, ... are written beside it)"
        )
    if map_path is None:
        guess = Path(route).parent / "site.gmap"
        if route == "-" or not guess.is_file():
            raise UsageError(
                "--endurance/--drones plan the legs to and from the take-off on the site "
                "map: pass --map site.gmap"
            )
        map_path = str(guess)
    return scfg, map_path


def _export(rd: Any, output: str, cfg: Any, fmt: str, drone: str) -> Any:
    from gatsbi_cli.mission import build_mission
    from gatsbi_cli.mission.writers import write_mission

    m = build_mission(rd, cfg)
    write_mission(m, output, fmt, drone=drone)
    return m


def _export_sorties(
    rd: Any, output: str, cfg: Any, scfg: Any, map_path: str, as_json: bool
) -> None:
    from pathlib import Path

    from gatsbi_cli.cli.common import verbosity
    from gatsbi_cli.fileio import check_output
    from gatsbi_cli.mission.build import resolve_geo
    from gatsbi_cli.mission.sorties import (
        MapRouter,
        plan_sorties,
        sortie_table,
        with_launches,
        write_sorties,
    )
    from gatsbi_cli.sitemap import SiteMap

    geo, launch, _notes = resolve_geo(rd, cfg)
    scfg = with_launches(scfg, geo)
    sm = SiteMap.load(map_path)
    say = note if verbosity() >= 1 else None
    router = MapRouter(sm, rd.params, seed=int(rd.params.get("seed") or 1), progress=say)
    plan = plan_sorties(rd, launch, scfg, router, progress=say)
    out = Path(output)
    stem = out.stem
    for s in plan.sorties:
        check_output(str(out.parent / plan.file_name(s, stem)), [rd.source, map_path])
    files = write_sorties(plan, rd, cfg, out.parent, stem)
    doc = plan.to_json(stem)
    note(f"wrote {len(files)} sortie missions beside {output}")
    if as_json:
        echo_json(dict(doc, files=[str(p) for p in files]))
    else:
        click.echo(sortie_table(doc))

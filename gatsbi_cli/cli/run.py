"""``gatsbi run LOG -o OUTDIR``: every stage in one go, every artifact and the report in OUTDIR."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import click

from gatsbi_cli.cli.common import echo_json, note, progress, verbosity
from gatsbi_cli.cli.options import (
    clearance_option,
    flight_options,
    flights_config,
    route_config,
    route_options,
    seed_option,
    sortie_config,
    sortie_options,
    view_config,
    view_options,
)
from gatsbi_cli.cli.options_map import map_config, map_options, segment_config, segment_options
from gatsbi_cli.cli.progress import Stage, first_run_note
from gatsbi_cli.cli.progress import note as progress_note
from gatsbi_cli.wording import plural


@click.command("run")
@click.argument("log", type=click.Path())
@click.option(
    "-o",
    "--output",
    "outdir",
    required=True,
    type=click.Path(file_okay=False),
    help="Output folder (created if missing).",
)
@map_options(for_run=True)
@segment_options(for_run=True)
@view_options(for_run=True)
@clearance_option()
@route_options(for_run=True)
@click.option(
    "--mode",
    type=click.Choice(["fast", "default", "slow"]),
    default="fast",
    show_default=True,
    help="GTSP solver budget (the first solve and the lazy loop's re-solves).",
)
@click.option("--time-limit", type=float, default=None, help="GTSP solver time limit, seconds.")
@seed_option("Seed of the solver and the planner; same seed, same run.")
# mission
@click.option(
    "--home",
    multiple=True,
    help="WGS84 LAT,LON and ALT above mean sea level (EGM96) of the take-off point "
    "[default: from the log's NavSatFix]; with --drones K, once per drone (the first is drone 1's).",
)
@click.option(
    "--force", is_flag=True, help="Accept a --home more than 5 km from the log's NavSatFix."
)
@click.option(
    "--firmware", type=click.Choice(["px4", "ardupilot"]), default="px4", show_default=True
)
@click.option(
    "--gimbal", type=click.Choice(["mount", "manager"]), default="mount", show_default=True
)
@click.option(
    "--photo-command",
    "photo_command",
    type=click.Choice(["capture", "digicam"]),
    default="capture",
    show_default=True,
    help="Photo as IMAGE_START_CAPTURE (2000) or DO_DIGICAM_CONTROL (203) "
    "('gatsbi export-mission --camera'; --camera here names the inspection camera).",
)
@click.option(
    "--speed",
    type=float,
    default=None,
    help="Cruise speed m/s (DO_CHANGE_SPEED) [default: 3, no speed item].",
)
@click.option(
    "--hold", "hold_s", type=float, default=1.0, show_default=True, help="Hover seconds per photo."
)
@click.option("--geofence-margin", type=float, default=5.0, show_default=True)
@click.option("--no-geofence", is_flag=True)
@click.option("--rally", is_flag=True)
@click.option(
    "--alt-frame", type=click.Choice(["relative", "amsl"]), default="relative", show_default=True
)
@sortie_options()
@flight_options(for_run=True)
@click.option(
    "--formats",
    default="plan,wpl,kml,geojson,csv",
    show_default=True,
    help="Mission files to write (comma-separated).",
)
# report
@click.option(
    "--truth",
    type=click.Path(dir_okay=False),
    default=None,
    help="Simulator world .npz: score the photos (coverage, leg clearance).",
)
@click.option("--no-pictures", is_flag=True, help="Skip top.png / side.png.")
@click.option(
    "--json", "as_json", is_flag=True, help="Print report.json on stdout instead of the table."
)
def cmd(log: str, outdir: str, **o: Any) -> None:
    """Run map, segment, plan, solve, route and export on LOG; write every artifact, params.json
    and report.json (+ top/side pictures) into OUTDIR and print the report."""
    from gatsbi_cli.errors import UsageError
    from gatsbi_cli.mission import FORMATS, MissionConfig
    from gatsbi_cli.mission.build import home_option
    from gatsbi_cli.pipeline import RunConfig, run_pipeline
    from gatsbi_cli.report import report_table

    formats = tuple(f.strip() for f in o["formats"].split(",") if f.strip())
    bad = [f for f in formats if f not in FORMATS]
    if bad:
        raise UsageError(
            f"--formats {o['formats']!r}: {', '.join(bad)} not one of {', '.join(FORMATS)}"
        )
    if (
        o["no_geofence"]
        and click.get_current_context().get_parameter_source("geofence_margin")
        == click.core.ParameterSource.COMMANDLINE
    ):
        raise UsageError("--geofence-margin and --no-geofence exclude each other")
    if o["clearance"] is None:  # recorded in params.json as the value used
        from gatsbi_cli.clearance import default_clearance

        o["clearance"] = default_clearance(o["res"])
    cfg = RunConfig(
        map=map_config(o, window=False),
        segment=segment_config(o),
        view=view_config(o),
        route=route_config(o, seed=o["seed"], solve_mode=o["mode"]),
        mission=MissionConfig(
            firmware=o["firmware"],
            gimbal=o["gimbal"],
            camera=o["photo_command"],
            speed=o["speed"],
            hold_s=o["hold_s"],
            geofence_margin=None if o["no_geofence"] else o["geofence_margin"],
            rally=o["rally"],
            alt_frame=o["alt_frame"],
            home=home_option(o["home"][0]) if o["home"] else None,
        ),
        solve_mode=o["mode"],
        solve_time=o["time_limit"],
        seed=o["seed"],
        formats=formats,
        pictures=not o["no_pictures"],
        truth=o["truth"],
        sorties=sortie_config(o, o["speed"], o["hold_s"], o["seed"], o["home"]),
        flights=flights_config(o),
    )
    cfg.mission.validate()
    from gatsbi_cli.logs.home import check_home_against_log
    from gatsbi_cli.pipeline import validate_run

    validate_run(log, outdir, cfg)  # paths, options, --truth: all before the log is opened

    far = check_home_against_log(cfg.mission.home, log, o["force"], o["pose_topic"])
    if far:
        note(far)
    say = note if verbosity() >= 0 else (lambda _m: None)
    if Path(log).exists():  # a wrong path gets its error line first
        first_run_note("map", "plan", "solve", "route")
    res = run_pipeline(
        log,
        outdir,
        cfg,
        say=say,
        progress=progress,
        detail=progress_note if verbosity() >= 1 else None,
        stage=Stage,
    )
    if o["as_json"]:
        echo_json(res.report)
    else:
        click.echo(report_table(res.report))
        if "sorties" in res.report:
            from gatsbi_cli.mission.sorties import sortie_table

            click.echo(sortie_table(res.report["sorties"]))
        if "flights" in res.report:
            from gatsbi_cli.flights import flights_table

            click.echo(flights_table(res.report["flights"]))
    note(f"wrote {plural(len(res.files), 'file')} to {outdir}")

"""``gatsbi route``: collision-free legs for a tour (grid search, RRT-Connect), lazy edge checks,
re-solves."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import click

from gatsbi_cli.cli.common import echo_json, note, verbosity
from gatsbi_cli.cli.options import clearance_option, route_config, route_options, seed_option
from gatsbi_cli.cli.progress import Stage, first_run_note
from gatsbi_cli.wording import (
    clusters_removed,
    dropped_by_reason,
    dropped_text,
    plural,
    resolves_text,
)


@click.command("route")
@click.argument("tour", type=click.Path(dir_okay=False))
@click.option(
    "--map",
    "map_path",
    required=True,
    type=click.Path(dir_okay=False),
    help="Map (.gmap, or .bt/.ot) the plan was made on.",
)
@click.option(
    "--instance",
    type=click.Path(dir_okay=False),
    default=None,
    help="Plan instance (.gtsp with its .gtsp.json sidecar). Default: the tour file's 'Instance File' line.",
)
@click.option(
    "-o",
    "--output",
    type=click.Path(dir_okay=False, allow_dash=True),
    default=None,
    help="Route file (JSON, gatsbi-route v1). Default: TOUR with suffix .route; '-' for stdout.",
)
@route_options()
@clearance_option()
@seed_option("OMPL and solver seed; same seed, same route.")
@click.option(
    "--solve-mode",
    type=click.Choice(["fast", "default", "slow"]),
    default="fast",
    show_default=True,
    help="Search budget of each re-solve.",
)
@click.option("--json", "as_json", is_flag=True, help="Print the route summary as JSON on stdout.")
def cmd(
    tour: str,
    map_path: str,
    instance: str | None,
    output: str | None,
    seed: int,
    solve_mode: str,
    as_json: bool,
    **o: Any,
) -> None:
    """Turn the GTSP TOUR (from 'gatsbi solve') into a collision-free route: every leg straight
    when clear, else a grid search over the safe space (A*) or RRT-Connect (OMPL), in the order
    --leg-planner says; legs much longer than their straight line update the
    instance and the tour is re-solved. The route is written only if it passes an independent
    clearance check."""
    from gatsbi_cli.clearance import below_default_warning
    from gatsbi_cli.fileio import check_output
    from gatsbi_cli.gtsp import read_tour
    from gatsbi_cli.inspect import read_plan
    from gatsbi_cli.motion import route_tour
    from gatsbi_cli.motion.planner import configure_logging
    from gatsbi_cli.sitemap import SiteMap

    cfg = route_config(o, seed=seed, solve_mode=solve_mode)
    tf = read_tour(tour)
    inst_path = instance if instance is not None else tf.checked_instance()
    if output is None:
        output = str(Path(tour).with_suffix(".route"))
    check_output(output, [tour, map_path, inst_path])
    plan = read_plan(inst_path)
    sm = SiteMap.load(map_path)
    level = verbosity()
    configure_logging(max(level, 0))
    first_run_note("route")
    with Stage("route") as bar:

        def say(msg: str) -> None:
            bar.say(msg)
            if level >= 1:
                bar.echo(msg)

        route = route_tour(sm, plan, tf.tour, cfg, progress=say)
    s = route.summary
    warn = below_default_warning(float(route.params["clearance"]), sm.res)
    if warn:
        note(warn)
    shown = [] if level >= 1 else s["dropped"][:5]  # with -v the stage notes named them all
    for d in shown:
        note(f"dropped viewpoint {d['vertex'] + 1}: {d['reason']}")
    if level < 1 and len(shown) < len(s["dropped"]):
        more = len(s["dropped"]) - len(shown)
        note(
            f"... and {plural(more, 'more dropped viewpoint')} (all with -v, or in the route file's summary)"
        )
    route.save(output)
    summary = {"output": output, **{k: v for k, v in s.items() if k != "legs"}}
    if as_json:
        echo_json(summary)
        return
    lines = [
        f"route: {plural(s['photos'], 'photo point')}, {plural(s['waypoints'], 'waypoint')} -> {output}",
        f"  straight-line tour {s['tour_length_m']:.1f} m (the final viewpoint order), "
        f"flown {s['flown_length_m']:.1f} m (detours included)",
        f"  legs planned {s['legs_planned']} (straight {s['legs_straight']}, grid search {s.get('legs_grid', 0)}, RRT-Connect {s.get('legs_rrt', s['legs_replanned'])}, "
        f"over DD {s['legs_over_dd']}, no path {s['legs_forbidden']}); "
        f"re-solves {resolves_text(s, route.params.get('max_iterations'))}",
        f"  dropped viewpoints {dropped_text(len(s['dropped']), dropped_by_reason(s['dropped']), clusters_removed(s['dropped']))}",
        f"  min clearance {s['min_clearance_m']:.2f} m to "
        f"the voxel boxes (required: {s['clearance_rule']}), so at least "
        f"{s['min_surface_clearance_bound_m']:.2f} m to the real surface (one {sm.res:g} m voxel less)",
        f"  time {s['time_s']:.2f} s (grid {s['time_grid_s']:.2f}, legs {s['time_planning_s']:.2f}, "
        f"re-solves {s['time_solve_s']:.2f}, check {s['time_check_s']:.2f})",
    ]
    text = "\n".join(lines)
    if output == "-":
        click.echo(text, err=True)
    else:
        click.echo(text)

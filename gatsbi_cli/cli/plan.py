"""``gatsbi plan``: viewpoints of a segmented map -> GTSP instance (GTSPLIB) + ``.json`` sidecar."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import click

from gatsbi_cli.cli.common import echo_json, note
from gatsbi_cli.cli.options import clearance_option, view_config, view_options
from gatsbi_cli.cli.progress import Stage, first_run_note
from gatsbi_cli.errors import UsageError


@click.command("plan")
@click.argument("map_path", metavar="MAP", type=click.Path(dir_okay=False))
@view_options()
@clearance_option()
@click.option(
    "-o",
    "--output",
    default=None,
    help="Instance file; the sidecar goes to OUTPUT.json [default: MAP with suffix .gtsp].",
)
@click.option("--json", "as_json", is_flag=True, help="Print the counts as JSON on stdout.")
def cmd(map_path: str, output: str | None, as_json: bool, **o: Any) -> None:
    """Find the viewpoints that see each bridge voxel (or --inspect-res cell) of a segmented MAP
    and write the GTSP instance: one set per inspectable cluster plus the start vertex (set 1).

    Costs are rounded Euclidean distances in centimetres (FULL_MATRIX up to 3000 vertices, EUC_3D
    coordinates in cm above). OUTPUT.json carries per-vertex position, target, face, yaw, pitch.
    """
    from gatsbi_cli.clearance import below_default_warning
    from gatsbi_cli.fileio import check_output
    from gatsbi_cli.inspect import plan_viewpoints, write_plan
    from gatsbi_cli.inspect.plan_size import check_plan_size
    from gatsbi_cli.sitemap import SiteMap

    cfg = view_config(o)
    out = output if output is not None else str(Path(map_path).with_suffix(".gtsp"))
    if out == "-":
        raise UsageError("-o -: a plan is an instance plus a .json sidecar; give -o FILE.gtsp")
    check_output(out, [map_path], sidecars=[out + ".json"])
    sm = SiteMap.load(map_path)
    check_plan_size(sm.res, cfg.view_max, cfg.clearance)
    first_run_note("plan")
    with Stage("plan") as st:
        plan = plan_viewpoints(sm, cfg, progress=st.say)
    warn = below_default_warning(float(plan.meta["view"]["clearance"]), sm.res)
    if warn:
        note(warn)
    write_plan(plan, out)
    c = plan.counts
    if as_json:
        echo_json({"instance": out, "sidecar": out + ".json", **c})
        return
    note(f"wrote {out} ({c['weight_type']}, costs in cm) and {out}.json")
    if c["weight_type"] != "EXPLICIT":
        note(
            f"{c['vertices']} vertices > 3000: TSPLIB EUC_3D coordinates (cm) instead of a full "
            "matrix; 'gatsbi solve' reads it, GLNS does not (use --max-candidates to stay <= 3000)"
        )
    if c.get("model") == "cover":
        ia, pa = c["inspectable_area_m2"], c["planned_area_m2"]
        for label, value in (
            (
                "exposed bridge faces",
                f"{c['surface_faces']} ({sum(c['surface_area_m2'].values()):.0f} m2)",
            ),
            ("inspectable", f"{c['inspectable']} faces, {sum(ia.values()):.0f} m2"),
            *[(f"  {reason}", str(k)) for reason, k in c["uninspectable_by_reason"].items()],
            (
                "planned coverage",
                f"{100 * c['planned_fraction']:.1f} % (top {pa['top']:.0f}/{ia['top']:.0f}, sides "
                f"{pa['side']:.0f}/{ia['side']:.0f}, underside {pa['underside']:.0f}/{ia['underside']:.0f} m2)",
            ),
            (
                "photos",
                f"{c['photos']} (of {c['lattice_positions']} lattice + {c['fill_positions']} fill-in positions)",
            ),
            ("time", f"{c['time_s']['total_s']:.2f} s"),
        ):
            click.echo(f"{label + ':':<40} {value}")
        return
    cell_m = cfg.inspect_res if cfg.inspect_res is not None else sm.res
    rows = [
        (
            "bridge voxels",
            f"{c['bridge_voxels']} (already inspected, skipped: {c['inspected_voxels_skipped']})",
        ),
        ("inspection cells", f"{c['clusters_to_inspect']} at {cell_m:g} m"),
        ("inspectable", str(c["inspectable"])),
        ("uninspectable", str(c["uninspectable"])),
        *[(f"  {reason}", str(k)) for reason, k in c["uninspectable_by_reason"].items()],
        (
            "vertices",
            f"{c['vertices']} (candidates found {c['candidates_found']}, sight lines {c['sight_lines']}, kept <= {c['max_candidates'] or 'all'} per cluster)",
        ),
        ("clusters", f"{c['clusters']} (incl. the start)"),
        ("time", f"{c['time_s']['total_s']:.2f} s"),
    ]
    for label, value in rows:
        click.echo(f"{label + ':':<40} {value}")

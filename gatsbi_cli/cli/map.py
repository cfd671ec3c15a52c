"""``gatsbi map LOG``: the OctoMap-style occupancy map of a recorded log (env + bridge grid)."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import click

from gatsbi_cli.cli.common import echo_json, note, progress
from gatsbi_cli.cli.options import flight_options, flights_config
from gatsbi_cli.cli.options_map import map_config, map_options
from gatsbi_cli.cli.progress import first_run_note
from gatsbi_cli.wording import plural


@click.command("map")
@click.argument("log", nargs=-1, required=True, type=click.Path(dir_okay=True))
@click.option(
    "-o",
    "--output",
    default=None,
    help="Map file: .gmap (default, <LOG stem>.gmap), or .bt/.ot to write an OctoMap file instead.",
)
@map_options()
@flight_options()
@click.option("--json", "as_json", is_flag=True, help="Print a JSON summary on stdout.")
def cmd(log: tuple[str, ...], output: str | None, as_json: bool, **o: Any) -> None:
    """Build the occupancy map of LOG (.bag, ROS2 bag directory, .db3, .mcap; several split
    .bag files are read as one recording): OctoMap's sensor model and ray semantics, every
    point into the environment grid, bridge points (--bridge-topic or --bridge-label-field)
    into the bridge grid that 'gatsbi segment' uses. With --into MAP, LOG is a later flight of
    the same site: its scans are inserted into MAP's grids and its photos recorded (the result
    is unsegmented: run 'gatsbi segment' on it before 'gatsbi plan')."""
    from gatsbi_cli.errors import UsageError
    from gatsbi_cli.fileio import check_output
    from gatsbi_cli.grid.mapping import MapStats, build_map

    cfg = map_config(o)
    bridge_topic, bridge_label_field = cfg.bridge_topic, cfg.bridge_label_field
    bridge_label = ",".join(str(v) for v in cfg.bridge_labels)
    out = Path(output) if output else Path(Path(log[0]).name).with_suffix(".gmap")
    if str(out) == "-":
        raise UsageError("-o - is not supported: the map is a binary file; give a path")
    fcfg = flights_config(o)
    check_output(out, [*log, *(fcfg.inputs() if fcfg else [])])
    st = MapStats()
    if all(Path(src).exists() for src in log):  # a wrong path gets its error line first
        first_run_note("map")
    src_log = list(log) if len(log) > 1 else log[0]
    if fcfg is not None:
        from gatsbi_cli.flights import map_next_flight

        if len(log) > 1:
            raise UsageError("--into inserts one flight; give one LOG")
        sm = map_next_flight(log[0], cfg, fcfg, progress=progress, stats=st)
        f = sm.flights[-1]
        note(
            f"flight {f['flight']} inserted into {fcfg.into}: {plural(f['photos'], 'photo')} from "
            f"the {f['photo_source']}, frame shift {f['frame_shift_m']} m, "
            f"{100 * f['overlap']:.0f} % of its voxels on the map's"
        )
    else:
        sm = build_map(src_log, cfg, progress=progress, stats=st)
    if out.suffix in (".bt", ".ot"):
        from gatsbi_cli.grid.octomap_io import write_bt, write_ot

        (write_bt if out.suffix == ".bt" else write_ot)(sm, out)
    else:
        sm.save(out)
    c = sm.counts()
    bridge_occ = int(sm.bridge_occupied.sum())
    summary: dict[str, Any] = {
        "output": str(out),
        "source": sm.source,
        "res": sm.res,
        "frame": sm.frame,
        "scans": st.scans,
        "placed": st.placed,
        "skipped": st.skipped,
        "points": st.points,
        "clipped_at_max_range": st.clipped,
        "known": c["known"],
        "occupied": c["occupied"],
        "free": c["free"],
        "bridge_source": sm.params.get("bridge_source"),
        "bridge_points": st.bridge_points,
        "bridge_known": int(len(sm.bridge_keys)),
        "bridge_occupied": bridge_occ,
        "home": sm.home.to_json() if sm.home else None,
        "takeoff": list(sm.takeoff) if sm.takeoff is not None else None,
        "time_s": round(st.time_s, 3),
    }
    note(
        f"map: {plural(st.placed, 'scan')} placed, {st.skipped} skipped (of {st.scans}); {plural(st.points, 'point')} "
        f"-> {c['known']} known voxels at {sm.res:g} m ({c['occupied']} occupied, {c['free']} free)"
    )
    if sm.params.get("bridge_source") and bridge_occ == 0:
        what = (
            f"--bridge-topic {bridge_topic}"
            if bridge_topic
            else f"label {bridge_label} in field {bridge_label_field!r}"
        )
        note(
            f"warning: the bridge grid is empty (no point from {what}); 'gatsbi segment' will need --box"
        )
    if sm.params.get("bridge_source"):
        note(
            f"bridge grid ({sm.params['bridge_source']}): {st.bridge_points} points -> {bridge_occ} occupied voxels"
        )
    note(
        f"wrote {out} in {st.time_s:.1f} s" + ("" if sm.home else " (no geo-reference in the log)")
    )
    if as_json:
        echo_json(summary)

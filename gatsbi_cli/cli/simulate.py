"""``gatsbi simulate``: fly the online receding-horizon inspection (GATSBI or the frontier
baseline) in a simulated world and write the flight log, the flown mission and the report."""

from __future__ import annotations

import shutil
from pathlib import Path

import click

from gatsbi_cli.cli.common import echo_json, note, parse_floats, parse_range
from gatsbi_cli.errors import GatsbiError, UsageError

KIND_NAMES = ("arch", "box_girder", "covered", "iron_truss", "steel")


@click.command(
    "simulate",
    context_settings={"show_default": True},
    epilog="Example: gatsbi simulate --bridge box_girder --planner gatsbi --rpt 60 -o out/",
)
@click.option("--bridge", "kind", type=click.Choice(KIND_NAMES), default=None, help="Sim bridge.")
@click.option(
    "--world", "world_path", default=None, help="A world truth file (.npz, gatsbi sim --truth)."
)
@click.option(
    "--mesh", default=None, help="Your bridge mesh (PLY/OBJ/STL/OFF/GLB, map frame, metres, z up)."
)
@click.option(
    "--obstacles", default=None, help="With --mesh: everything else (trees, ground) as a mesh."
)
@click.option("--planner", type=click.Choice(["gatsbi", "frontier"]), default="gatsbi")
@click.option("--rpt", type=float, default=60.0, help="Replanning time: seconds flown per round.")
@click.option("--speed", type=float, default=3.0, help="Cruise speed, m/s.")
@click.option("--budget-min", type=float, default=60.0, help="Flight-time budget, minutes.")
@click.option(
    "--start",
    default=None,
    help="Hover point x,y,z (map frame) to start from [default: 15-25 m from the bridge, seeing part of it].",
)
@click.option(
    "--seed", type=int, default=0, help="Seed of the world, the sensor noise and the planners."
)
@click.option("--res", type=float, default=0.5, help="Map resolution, metres.")
@click.option("--view", default="2:10", help="Photo distance band MIN:MAX metres.")
@click.option("--cone", type=float, default=20.0, help="Viewing-cone half-angle, degrees.")
@click.option(
    "--max-incidence",
    type=float,
    default=60.0,
    help="Largest angle between a sight line and a face normal that counts as seen, degrees.",
)
@click.option(
    "--gimbal-pitch",
    default="-90:90",
    help="Camera pitch range MIN:MAX degrees (0:0 is the paper's fixed front camera).",
)
@click.option(
    "--clearance",
    type=float,
    default=None,
    help="Distance kept from occupied and unknown voxels, metres [default: 1 m + --res].",
)
@click.option("--decimate", type=int, default=5, help="Cast and keep one LiDAR sweep in N (10 Hz).")
@click.option(
    "--home",
    default="38.9897,-76.9378,40",
    help="WGS84 lat,lon,alt of the take-off point (geo-references the log and flown.plan).",
)
@click.option(
    "--round-maps",
    is_flag=True,
    help="Also write each round's map to OUT/rounds/rNNN/site.gmap (tens of MB a round).",
)
@click.option("-o", "--out", "outdir", required=True, help="Output folder (created if missing).")
@click.option("--json", "as_json", is_flag=True, help="Print the summary as JSON on stdout.")
def cmd(
    kind: str | None,
    world_path: str | None,
    mesh: str | None,
    obstacles: str | None,
    planner: str,
    rpt: float,
    speed: float,
    budget_min: float,
    start: str | None,
    seed: int,
    res: float,
    view: str,
    cone: float,
    max_incidence: float,
    gimbal_pitch: str,
    clearance: float | None,
    decimate: int,
    home: str,
    round_maps: bool,
    outdir: str,
    as_json: bool,
) -> None:
    """Fly the online inspection: hover and scan at the start, then per round map the new scans,
    plan (GATSBI: viewpoints over the bridge not yet inspected; frontier: the nearest reachable
    frontier), fly RPT seconds, mark what the photos saw; until nothing is left, the budget is
    used or two rounds make no progress; return and land.

    Writes OUT/flight.mcap (same layout as 'gatsbi sim'), flown.plan, site.gmap, world.npz,
    photos.csv, rounds.csv, report.json, inspection.png, exploration.png, and per round
    rounds/rNNN/ (site.gtsp, tour.txt, site.route; with --round-maps site.gmap).
    """
    from gatsbi_cli.geo import parse_home
    from gatsbi_cli.sim.online import OnlineConfig, simulate_online, write_outputs

    given = [n for n, v in (("--bridge", kind), ("--world", world_path), ("--mesh", mesh)) if v]
    if len(given) != 1:
        raise UsageError("give exactly one of --bridge KIND, --world WORLD.npz, --mesh BRIDGE.ply")
    if obstacles and not mesh:
        raise UsageError("--obstacles goes with --mesh")
    out = Path(outdir)
    if out.exists() and not out.is_dir():
        raise UsageError(f"-o {outdir!r} exists and is not a folder")
    st = parse_floats(start, 3, "--start", "0,0,9") if start else None
    vmin, vmax = parse_range(view, "--view", "2:10")
    glo, ghi = parse_range(gimbal_pitch, "--gimbal-pitch", "-90:90", allow_equal=True)
    try:
        h = parse_home(home)
    except GatsbiError as exc:
        raise UsageError(str(exc)) from None
    cfg = OnlineConfig(
        planner=planner,
        rpt=rpt,
        speed=speed,
        budget_s=budget_min * 60.0,
        start=None if st is None else (st[0], st[1], st[2]),
        seed=seed,
        res=res,
        view_min=vmin,
        view_max=vmax,
        cone_deg=cone,
        max_incidence=max_incidence,
        gimbal_pitch=(glo, ghi),
        clearance=clearance,
        decimate=decimate,
        home=(h.lat, h.lon, h.alt),
    )
    from gatsbi_cli.sim import World, make_world
    from gatsbi_cli.sim.online import world_from_meshes

    if kind:
        world = make_world(kind, seed=seed)
    elif world_path:
        world = World.load(world_path)
    else:
        assert mesh is not None
        world = world_from_meshes(mesh, obstacles)
    # each round's plan, tour and route are written as it flies, into a folder that becomes
    # OUT/rounds only when the whole simulation has been written
    staging = out / ".rounds.partial"
    if staging.exists():
        shutil.rmtree(staging)
    try:
        result = simulate_online(world, cfg, say=note, round_dir=staging, round_maps=round_maps)
        # the true-surface figures are scored from flown.plan as written and read back
        files = write_outputs(
            result, world, str(out), score_truth=True, seed=seed, round_dir=staging
        )
    finally:
        if staging.exists():
            shutil.rmtree(staging, ignore_errors=True)
    s = result.summary()
    note(
        f"{planner}: {100 * result.inspected_fraction:.1f} % of {s['inspectable_voxels']} "
        f"inspectable voxels inspected ({100 * float(result.scores['true_inspectable_surface_fraction']):.1f}"
        f" % of their true surface seen), {result.flown_m:.0f} m in {result.t[-1] / 60:.1f} min, "
        f"{s['rounds']} rounds, closest approach {result.min_true_clearance_m:.2f} m; "
        f"{result.stop_reason}"
    )
    note(f"wrote {len(files)} files to {out}")
    if as_json:
        echo_json(s)

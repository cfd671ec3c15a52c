"""``gatsbi sim``: simulate a LiDAR survey flight around a synthetic bridge and write a log."""

from __future__ import annotations

from typing import Any

import click

from gatsbi_cli.cli.common import echo_json, note, parse_floats, progress
from gatsbi_cli.errors import GatsbiError, UsageError

KIND_NAMES = ("arch", "box_girder", "covered", "iron_truss", "steel")
#: Closest approach a mission flight may make to the world by default (its legs keep 1 m from
#: the map; the survey default of 2 m would refuse close photos), metres.
MISSION_MIN_CLEARANCE = 0.5


def _heights(text: str | None) -> tuple[float, ...] | None:
    if text is None:
        return None
    parts = [p for p in text.split(",") if p.strip()]
    try:
        vals = tuple(float(p) for p in parts)
    except ValueError:
        vals = ()
    if not vals:
        raise UsageError(
            f"--height {text!r} must be one or more comma-separated heights in metres, e.g. 7,14"
        )
    return vals


@click.command(
    "sim",
    context_settings={"show_default": True},
    epilog="Example: gatsbi sim --bridge arch --out arch.mcap --truth arch_truth.npz --seed 1 --decimate 5",
)
@click.option(
    "--bridge",
    "kind",
    type=click.Choice(KIND_NAMES),
    default=None,
    help="Bridge kind to build (or --world with --fly-mission).",
)
@click.option(
    "--fly-mission",
    "fly_mission",
    type=click.Path(dir_okay=False),
    default=None,
    help="Fly this mission (.plan / .waypoints) instead of a survey: climb at home, fly through "
    "its path points, stop at each photo point with its heading and gimbal pitch, hover its hold "
    "time, log a mavros_msgs/CameraImageCaptured event per photo, return and land (--duration "
    "cuts it short).",
)
@click.option(
    "--world",
    "world_file",
    type=click.Path(dir_okay=False),
    default=None,
    help="With --fly-mission: the world to fly in, a --truth .npz of an earlier 'gatsbi sim' "
    "(its home is the take-off unless --home is given) [default: rebuilt from --bridge and the "
    "world options].",
)
@click.option(
    "-o",
    "--out",
    required=True,
    help="Log to write: NAME.bag (ROS1), NAME.mcap (bare MCAP) or a new directory NAME (ROS2 bag, mcap storage).",
)
@click.option(
    "--truth",
    default=None,
    help="Also write the world (mesh, per-triangle labels, parameters) to this .npz truth file.",
)
@click.option(
    "--seed",
    type=int,
    default=0,
    help="Seed of the world (tree placement, terrain) and of the sensor noise.",
)
@click.option(
    "--format",
    "fmt",
    type=click.Choice(["auto", "ros1", "ros2", "mcap"]),
    default="auto",
    help="Log format; auto decides by the --out suffix.",
)
@click.option(
    "--compression",
    type=click.Choice(["auto", "none", "lz4", "bz2", "zstd"]),
    default="auto",
    help="Chunk compression: auto = lz4 (ROS1) / zstd (ROS2, MCAP); lz4 and bz2 are ROS1 only, zstd ROS2/MCAP only.",
)
@click.option(
    "--span",
    type=float,
    default=None,
    help="Bridge span in metres, 10 to 1000; the flight is held in memory until the log is written (a 500 m box girder at --decimate 10: 761 scans, 0.33 GB peak) [default: per kind: arch 40, box_girder 50, covered 30, iron_truss 45, steel 55].",
)
@click.option(
    "--width",
    type=float,
    default=None,
    help="Deck width in metres [default: per kind: 9, 10, 6, 7, 11].",
)
@click.option(
    "--deck-height",
    type=float,
    default=None,
    help="Deck top above the ground in metres [default: per kind: 10, 9, 6, 8, 10].",
)
@click.option(
    "--offset",
    default=None,
    help="Bridge centre x,y,z in the map frame (the take-off point is the origin) [default: the origin is 25 m off the deck edge, a quarter span from mid-span].",
)
@click.option(
    "--heading",
    type=float,
    default=0.0,
    help="Span direction in degrees counter-clockwise from east.",
)
@click.option(
    "--obstacles/--no-obstacles",
    default=True,
    help="Add approach embankments, trees and utility poles (label 0).",
)
@click.option(
    "--terrain",
    type=float,
    default=0.4,
    help="Ground relief amplitude in metres (0 = flat apart from the creek under the bridge).",
)
@click.option(
    "--standoff",
    type=float,
    default=10.0,
    help="Horizontal distance of the survey laps from the deck edge, metres.",
)
@click.option(
    "--height",
    "heights",
    default=None,
    help="Survey height(s) above the take-off ground, comma-separated, e.g. 7,14 [default: deck top - 3 (at least 4) and bridge top + 6].",
)
@click.option(
    "--laps",
    type=int,
    default=1,
    help="Laps around the bridge at each survey height (directions alternate between heights).",
)
@click.option("--speed", type=float, default=3.0, help="Horizontal flight speed, m/s.")
@click.option(
    "--climb-speed",
    type=float,
    default=1.5,
    help="Vertical speed for take-off, climbs and landing, m/s.",
)
@click.option(
    "--duration",
    type=float,
    default=None,
    help="Cut the flight after this many seconds [default: the whole flight].",
)
@click.option(
    "--return-home/--no-return-home",
    default=True,
    help="End the flight by returning above home and landing.",
)
@click.option(
    "--azimuth-step",
    type=float,
    default=0.4,
    help="LiDAR azimuth step between firings, degrees (VLP-16 at 10 Hz: 0.2).",
)
@click.option("--rate", type=float, default=10.0, help="LiDAR sweep rate, Hz.")
@click.option("--max-range", type=float, default=100.0, help="LiDAR maximum range, metres.")
@click.option(
    "--noise", type=float, default=0.02, help="Gaussian range noise (standard deviation), metres."
)
@click.option(
    "--dropout",
    type=float,
    default=0.01,
    help="Fraction of returns dropped at random (written as NaN points).",
)
@click.option(
    "--keep-misses",
    is_flag=True,
    help="Also write rays without a return as NaN points (organized-driver style) instead of omitting them.",
)
@click.option(
    "--extrinsic",
    default="0.1,0,-0.12,90,0,0",
    help="base_link -> lidar mounting x,y,z (m),roll,pitch,yaw (deg); roll 90 makes the spin plane vertical.",
)
@click.option(
    "--motion-distortion/--no-motion-distortion",
    default=True,
    help="Cast each firing from the pose at its own instant (per-point 'time' field) or the whole sweep from the sweep start.",
)
@click.option(
    "--decimate",
    type=int,
    default=1,
    help="Keep one LiDAR sweep in N (10 Hz with 5 logs 2 clouds/s).",
)
@click.option("--pose-rate", type=float, default=20.0, help="Rate of /pose and /tf, Hz.")
@click.option("--fix-rate", type=float, default=5.0, help="Rate of /fix (NavSatFix), Hz.")
@click.option(
    "--home",
    default="38.9897,-76.9378,40",
    help="WGS84 lat,lon,alt of the vehicle at take-off (the first pose, 0.3 m above the map origin on the ground); /fix follows from it.",
)
@click.option(
    "--start-time",
    type=float,
    default=1_700_000_000.0,
    help="Log start time, seconds since the Unix epoch.",
)
@click.option(
    "--bridge-topic",
    type=click.Choice(["on", "off"]),
    default="off",
    help="Also publish /lidar/bridge_points (bridge returns only, as the paper's AirSim wrapper "
    "did); with two clouds in a log, readers need --cloud-topic /lidar/points.",
)
@click.option(
    "--min-clearance",
    type=float,
    default=2.0,
    help="Refuse flights passing closer than this to any geometry, metres.",
)
@click.option("--json", "as_json", is_flag=True, help="Print a JSON summary on stdout.")
def cmd(**o: Any) -> None:
    """Simulate a LiDAR survey flight around a synthetic bridge and write a ROS log.

    The world is a labelled triangle mesh (1 bridge, 0 other obstacles, 2 ground) in the map frame
    (ENU, origin at the take-off point). The drone takes off, flies LAPS stadium laps at STANDOFF
    from the deck edge at each survey height facing the bridge, returns and lands. A 16-beam
    LiDAR (+-15 deg) is cast with open3d's RaycastingScene. Topics: /lidar/points (PointCloud2:
    x,y,z,intensity,time,ring,label), /tf, /tf_static, /pose, /fix, and with
    --bridge-topic on also /lidar/bridge_points. With --fly-mission the drone flies a written
    mission instead and the log also holds /mavros/camera/image_captured (one event per photo).
    """
    from gatsbi_cli.errors import SimError

    if o["fly_mission"] is None and o["kind"] is None:
        raise UsageError("give --bridge KIND (or --fly-mission MISSION with --world or --bridge)")
    if o["world_file"] is not None and o["fly_mission"] is None:
        raise UsageError("--world is the world of a mission flight; give --fly-mission too")
    try:  # every sim parameter is an option: a value out of range is a usage error
        flight = _flight_config(o)
        world_args: dict[str, Any] = {
            "span": o["span"],
            "width": o["width"],
            "height": o["deck_height"],
            "seed": o["seed"],
            "offset": parse_floats(o["offset"], 3, "--offset", "30,20,0") if o["offset"] else None,
            "heading_deg": o["heading"],
            "obstacles": o["obstacles"],
            "terrain": o["terrain"],
        }

        def bar(items: Any, length: int) -> Any:
            return progress(items, "simulating sweeps", length)

        summary = _simulate(o, flight, world_args, bar)
    except SimError as exc:
        raise UsageError(str(exc)) from None
    note(
        f"wrote {summary['path']} ({summary['format']}, {summary['bytes'] / 1e6:.1f} MB): "
        f"{summary['scans']} clouds, {summary['points']} points ({summary['bridge_points']} bridge), "
        f"{summary['poses']} poses, {summary['fixes']} fixes, {summary['duration_s']:.0f} s flight, "
        f"heights {', '.join(f'{v:g}' for v in summary['heights'])} m, "
        f"closest approach {summary['min_clearance_m']} m"
        + (f", {summary['photos']} photos" if "photos" in summary else "")
    )
    if o["truth"] is not None:
        note(f"wrote {o['truth']} (truth world: {summary['world']['triangles']} triangles)")
    if o["as_json"]:
        echo_json(summary)


def _flight_config(o: dict[str, Any]) -> Any:
    from gatsbi_cli.geo import parse_home
    from gatsbi_cli.sim.flight import FlightConfig
    from gatsbi_cli.sim.lidar import LidarConfig

    ext = parse_floats(o["extrinsic"], 6, "--extrinsic", "0.1,0,-0.12,90,0,0")
    try:
        h = parse_home(o["home"], alt_is_msl=False)  # written into /fix as given (ellipsoidal)
    except GatsbiError as exc:
        raise UsageError(str(exc)) from None
    lidar = LidarConfig(
        azimuth_step_deg=o["azimuth_step"],
        rate_hz=o["rate"],
        max_range=o["max_range"],
        noise=o["noise"],
        dropout=o["dropout"],
        extrinsic=(ext[0], ext[1], ext[2], ext[3], ext[4], ext[5]),
    )
    min_clearance = o["min_clearance"]
    if o["fly_mission"] is not None and not _given("min_clearance"):
        min_clearance = MISSION_MIN_CLEARANCE
    return FlightConfig(
        speed=o["speed"],
        climb_speed=o["climb_speed"],
        standoff=o["standoff"],
        heights=_heights(o["heights"]),
        laps=o["laps"],
        duration=o["duration"],
        return_home=o["return_home"],
        decimate=o["decimate"],
        pose_rate=o["pose_rate"],
        fix_rate=o["fix_rate"],
        motion_distortion=o["motion_distortion"],
        keep_misses=o["keep_misses"],
        min_clearance=min_clearance,
        seed=o["seed"],
        start_time=o["start_time"],
        home=(h.lat, h.lon, h.alt),
        lidar=lidar,
    )


def _given(name: str) -> bool:
    src = click.get_current_context().get_parameter_source(name)
    return src == click.core.ParameterSource.COMMANDLINE


def _simulate(o: dict[str, Any], flight: Any, world_args: dict[str, Any], bar: Any) -> Any:
    fmt = None if o["fmt"] == "auto" else o["fmt"]
    if o["fly_mission"] is None:
        from gatsbi_cli.sim.run import simulate_to_log

        return simulate_to_log(
            o["kind"],
            o["out"],
            world_args,
            flight,
            truth=o["truth"],
            fmt=fmt,
            bridge_topic=o["bridge_topic"] == "on",
            compression=o["compression"],
            progress=bar,
        )
    from gatsbi_cli.sim import World, make_world
    from gatsbi_cli.sim.mission_flight import fly_mission_to_log

    if o["truth"] is not None:
        raise UsageError("--truth writes a survey's world; a mission flight flies in --world")
    if o["world_file"] is not None:
        world = World.load(o["world_file"])
        if world.meta.get("home") and not _given("home"):  # fly where the survey flew
            import dataclasses

            flight = dataclasses.replace(flight, home=tuple(float(v) for v in world.meta["home"]))
    else:
        world = make_world(o["kind"], **world_args)
    summary = fly_mission_to_log(
        o["fly_mission"],
        o["out"],
        world,
        flight,
        fmt=fmt,
        bridge_topic=o["bridge_topic"] == "on",
        compression=o["compression"],
        progress=bar,
    )
    summary["world"] = {"triangles": len(world.triangles)}
    return summary

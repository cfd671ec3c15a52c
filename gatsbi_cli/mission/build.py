"""Turn a route (map frame) into a MAVLink photo-inspection mission (WGS84).

Item sequence: ``NAV_TAKEOFF`` to the take-off waypoint's altitude, ``DO_CHANGE_SPEED`` when a
speed is set, then per route waypoint: a plain ``NAV_WAYPOINT`` for path points; for a photo
point the gimbal pitch command (issued *before* the waypoint so the gimbal moves during the leg,
not while the camera fires; for ArduPilot also ``CONDITION_YAW`` to the heading, since ArduCopter
ignores a waypoint's yaw), ``NAV_WAYPOINT`` with the heading in param 4 and the hold time in
param 1 (the vehicle settles), then one photo. PX4 and ArduPilot both run DO_ items once the NAV
item before them has completed. The route's final ``land`` waypoint (above the
launch point) is a plain waypoint followed by ``NAV_RETURN_TO_LAUNCH`` (or ``NAV_LAND``).

Geodesy only through :meth:`GeoHome.map_to_geodetic` (pymap3d). The launch point (planned home)
is the route's ``takeoff_ground`` (the first pose of the log), else the geo-reference point of the
route's home, else the take-off waypoint; ``--home`` gives the WGS84 position of that launch point.
"""

from __future__ import annotations

import math
import os
from dataclasses import asdict, dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from gatsbi_cli.errors import MissionError, UsageError
from gatsbi_cli.geo import GeoHome, yaw_enu_to_mavlink
from gatsbi_cli.mission.model import (
    CMD_CONDITION_YAW,
    CMD_DO_CHANGE_SPEED,
    CMD_DO_DIGICAM_CONTROL,
    CMD_DO_GIMBAL_MANAGER_PITCHYAW,
    CMD_DO_MOUNT_CONTROL,
    CMD_IMAGE_START_CAPTURE,
    CMD_NAV_LAND,
    CMD_NAV_RETURN_TO_LAUNCH,
    CMD_NAV_TAKEOFF,
    CMD_NAV_WAYPOINT,
    FIRMWARES,
    FRAME_GLOBAL,
    FRAME_GLOBAL_RELATIVE_ALT,
    FRAME_MISSION,
    MAV_MOUNT_MODE_MAVLINK_TARGETING,
    NAN,
    Mission,
    MissionItem,
    PhotoPoint,
)
from gatsbi_cli.route_file import JsonDict, Route, RouteData, as_route_data

DEFAULT_SPEED = 3.0  # m/s, a careful inspection speed
#: Waypoints may lie at most this far below the launch point (a river under a bridge): deeper
#: means a route in another frame, or a corrupt one, and would fly the vehicle into the ground.
MAX_BELOW_LAUNCH_M = 30.0
#: Waypoints farther than this from the launch point (horizontally) are not an inspection.
MAX_REACH_M = 20_000.0
#: Altitudes a home may have, metres (Dead Sea shore to the highest airfields, with margin).
HOME_ALT_RANGE = (-1000.0, 10_000.0)
#: Gimbal pitch a photo may ask for, degrees (0 level, -90 straight down, +90 straight up).
PITCH_RANGE = (-90.0, 90.0)
ANGLE_EPS_DEG = 1e-6


def check_home(home: GeoHome, what: str, error: type[MissionError] | type[UsageError]) -> None:
    """Refuse a geo-reference outside WGS84 and plausible altitudes (``error`` says whose)."""
    vals = (home.lat, home.lon, home.alt)
    if not all(math.isfinite(v) for v in vals):
        raise error(f"{what} {home.lat!r},{home.lon!r},{home.alt!r} must be finite")
    if not (-90.0 <= home.lat <= 90.0 and -180.0 <= home.lon <= 180.0):
        raise error(
            f"{what} {home.lat!r},{home.lon!r} is not a WGS84 latitude (-90..90), longitude "
            "(-180..180)"
        )
    lo, hi = HOME_ALT_RANGE
    if not lo <= home.alt <= hi:
        raise error(f"{what} altitude {home.alt!r} m is outside {lo:g}..{hi:g} m")
    if not all(math.isfinite(v) and abs(v) <= 1e7 for v in home.p_map):
        raise error(f"{what} map point {list(home.p_map)!r} is not a finite map position")


def home_option(text: str) -> GeoHome:
    """``--home LAT,LON,ALT`` parsed and range-checked; any mistake is a :class:`UsageError`."""
    from gatsbi_cli.errors import GatsbiError
    from gatsbi_cli.geo import parse_home

    try:
        home = parse_home(text)
    except GatsbiError as exc:
        raise UsageError(str(exc)) from None
    check_home(home, "--home", UsageError)
    return home


def check_route(rd: RouteData, launch: tuple[float, float, float]) -> None:
    """Refuse a route a vehicle must not fly: waypoint order (take-off first, land only last),
    photo gimbal pitches outside -90..90 degrees, waypoints far below the launch point or
    absurdly far from it."""
    src = rd.source
    if rd.kinds[0] != "takeoff":
        raise MissionError(
            f"route {src!r} starts with a {rd.kinds[0]!r} waypoint, not 'takeoff'; regenerate it "
            "with 'gatsbi route'"
        )
    lands = [i for i, k in enumerate(rd.kinds) if k == "land"]
    if lands and lands[0] != len(rd.kinds) - 1:
        raise MissionError(
            f"route {src!r} lands at waypoint {lands[0]} of {len(rd.kinds)}; 'land' may only be "
            "the last waypoint"
        )
    for i in rd.photo_indices:
        p = float(rd.pitch[i])
        if not PITCH_RANGE[0] - ANGLE_EPS_DEG <= p <= PITCH_RANGE[1] + ANGLE_EPS_DEG:
            raise MissionError(
                f"route {src!r}: photo waypoint {i} asks for gimbal pitch {p!r} degrees, outside "
                f"{PITCH_RANGE[0]:g}..{PITCH_RANGE[1]:g}"
            )
    pos = rd.positions
    lx, ly, lz = launch
    if not all(math.isfinite(v) and abs(v) <= 1e7 for v in launch):
        raise MissionError(f"launch point {list(launch)!r} is not a finite map position")
    below = lz - pos[:, 2]
    i = int(np.argmax(below))
    if below[i] > MAX_BELOW_LAUNCH_M:
        raise MissionError(
            f"route {src!r}: waypoint {i} ({rd.kinds[i]}) is {below[i]:.1f} m below the launch "
            f"point (at most {MAX_BELOW_LAUNCH_M:g} m allowed): underground, or the route and the "
            "launch point are in different frames"
        )
    reach = np.hypot(pos[:, 0] - lx, pos[:, 1] - ly)
    j = int(np.argmax(reach))
    if reach[j] > MAX_REACH_M or float(np.max(pos[:, 2] - lz)) > MAX_REACH_M:
        raise MissionError(
            f"route {src!r}: waypoint {j} lies {reach[j]:.6g} m from the launch point; an "
            f"inspection stays within {MAX_REACH_M:g} m"
        )


def _check_geodetic(lla: NDArray[np.float64], src: str) -> None:
    ok = np.all(np.isfinite(lla), axis=1)
    ok &= (np.abs(lla[:, 0]) <= 90.0) & (np.abs(lla[:, 1]) <= 180.0)
    if not ok.all():
        i = int(np.flatnonzero(~ok)[0])
        raise MissionError(
            f"route {src!r}: waypoint {i} maps to {lla[i].tolist()!r}, not a WGS84 position; "
            "check the geo-reference (--home)"
        )


@dataclass
class MissionConfig:
    """Options of ``gatsbi export-mission`` (see the module docstring)."""

    firmware: str = "px4"  # px4 | ardupilot
    gimbal: str = "mount"  # mount (DO_MOUNT_CONTROL) | manager (DO_GIMBAL_MANAGER_PITCHYAW)
    camera: str = "capture"  # capture (IMAGE_START_CAPTURE) | digicam (DO_DIGICAM_CONTROL)
    speed: float | None = None  # m/s; set -> DO_CHANGE_SPEED after take-off
    hover_speed: float | None = None  # m/s; None -> speed
    hold_s: float = 1.0  # hover at each photo point before the photo
    acceptance_radius: float = 0.5  # m
    geofence_margin: float | None = 5.0  # m around the route's convex hull; None -> no geofence
    rally: bool = False  # one rally point above the launch point
    alt_frame: str = "relative"  # relative (frame 3) | amsl (frame 0)
    end: str = "rtl"  # rtl | land
    home: GeoHome | None = None  # WGS84 of the launch point; None -> the route's home
    launch: tuple[float, float, float] | None = None  # map-frame launch point override

    def validate(self) -> None:
        """Raise :class:`UsageError` for an option value outside its range or choices."""
        choices = {
            "firmware": ("px4", "ardupilot"),
            "gimbal": ("mount", "manager"),
            "camera": ("capture", "digicam"),
            "alt_frame": ("relative", "amsl"),
            "end": ("rtl", "land"),
        }
        for name, allowed in choices.items():
            if getattr(self, name) not in allowed:
                raise MissionError(
                    f"{name} {getattr(self, name)!r} must be one of {', '.join(allowed)}"
                )
        # option values: a mistake here is a usage error (exit status 2)
        for name in ("speed", "hover_speed"):
            v = getattr(self, name)
            if v is not None and not (math.isfinite(v) and 0 < v <= 30):
                raise UsageError(f"--{name.replace('_', '-')} {v!r} m/s must be in (0, 30]")
        if not (math.isfinite(self.hold_s) and 0 <= self.hold_s <= 600):
            raise UsageError(f"--hold {self.hold_s!r} s must be in [0, 600]")
        if not (math.isfinite(self.acceptance_radius) and 0 < self.acceptance_radius <= 50):
            raise UsageError(f"--acceptance-radius {self.acceptance_radius!r} m must be in (0, 50]")
        if self.geofence_margin is not None and not (
            math.isfinite(self.geofence_margin) and 0 <= self.geofence_margin <= 1000
        ):
            raise UsageError(f"--geofence-margin {self.geofence_margin!r} m must be in [0, 1000]")
        if self.home is not None:
            check_home(self.home, "--home", UsageError)
        if self.launch is not None and not all(
            math.isfinite(v) and abs(v) <= 1e7 for v in self.launch
        ):
            raise UsageError(f"--launch {list(self.launch)!r} must be a finite map position")

    def to_json(self) -> dict[str, Any]:
        """The configuration as recorded in ``params.json``."""
        d = asdict(self)
        d["home"] = self.home.to_json() if self.home else None
        d["launch"] = list(self.launch) if self.launch is not None else None
        return d


def _launch_point(route: RouteData, cfg: MissionConfig) -> tuple[tuple[float, float, float], str]:
    if cfg.launch is not None:
        return cfg.launch, "option"
    if route.takeoff_ground is not None:
        return route.takeoff_ground, "route take-off ground point"
    if route.home is not None:
        return route.home.p_map, "route geo-reference point"
    p = route.positions[0]
    return (
        float(p[0]),
        float(p[1]),
        float(p[2]),
    ), "take-off waypoint (no ground point in the route)"


def resolve_geo(
    route: RouteData, cfg: MissionConfig
) -> tuple[GeoHome, tuple[float, float, float], list[str]]:
    """The geo-reference to use, the map-frame launch point, and notes on how they were chosen."""
    launch, how = _launch_point(route, cfg)
    notes = [f"launch point {tuple(round(v, 3) for v in launch)} from the {how}"]
    if cfg.home is not None:
        geo = GeoHome(
            cfg.home.lat,
            cfg.home.lon,
            cfg.home.alt,
            p_map=launch,
            source=cfg.home.source or "--home",
        )
        notes.append("geo-reference: --home is the WGS84 position of the launch point")
    elif route.home is not None:
        geo = route.home
        notes.append(f"geo-reference: the route's home ({route.home.source or 'map'})")
    else:
        raise MissionError(
            f"route {route.source!r} has no geo-reference (the log had no NavSatFix); "
            "pass --home LAT,LON,ALT, the WGS84 position of the take-off point, e.g. --home 38.98,-76.94,40"
        )
    return geo, launch, notes


def convex_fence(points_xy: NDArray[np.float64], margin: float) -> NDArray[np.float64]:
    """Clockwise polygon ``(M, 2)`` (map x, y) around ``points_xy`` ``(N, 2)`` grown by ``margin`` metres."""
    from scipy.spatial import ConvexHull, QhullError

    ang = np.linspace(0.0, 2 * np.pi, 16, endpoint=False)
    ring = np.column_stack([np.cos(ang), np.sin(ang)]) * max(margin, 0.5) / np.cos(np.pi / 16)
    grown = (points_xy[:, None, :] + ring[None, :, :]).reshape(-1, 2)
    try:
        hull = ConvexHull(grown)
    except QhullError as exc:  # pragma: no cover - ring points are never degenerate
        raise MissionError(f"cannot build the geofence polygon ({exc})") from None
    poly = grown[hull.vertices]  # counter-clockwise in x-east/y-north
    return np.asarray(poly[::-1], dtype=np.float64)


def _gimbal_item(cfg: MissionConfig, pitch: float) -> MissionItem:
    if cfg.gimbal == "mount":
        return MissionItem(
            CMD_DO_MOUNT_CONTROL,
            FRAME_MISSION,
            [pitch, 0, 0, 0, 0, 0, MAV_MOUNT_MODE_MAVLINK_TARGETING],
        )
    # pitch, yaw relative to the vehicle (0: straight ahead), rates unset, flags 0 (yaw follows vehicle)
    return MissionItem(CMD_DO_GIMBAL_MANAGER_PITCHYAW, FRAME_MISSION, [pitch, 0, NAN, NAN, 0, 0, 0])


def _camera_item(cfg: MissionConfig) -> MissionItem:
    if cfg.camera == "capture":
        return MissionItem(CMD_IMAGE_START_CAPTURE, FRAME_MISSION, [0, 0, 1, 0, 0, 0, 0])
    return MissionItem(CMD_DO_DIGICAM_CONTROL, FRAME_MISSION, [0, 0, 0, 0, 1, 0, 0])


def build_mission(
    route: RouteData | Route | JsonDict | str | os.PathLike[str], cfg: MissionConfig | None = None
) -> Mission:
    """Build the :class:`Mission` of a route.

    Parameters
    ----------
    route
        A ``.route`` path, its JSON body, a :class:`RouteData` or a :class:`Route`.
    cfg
        Firmware, gimbal, camera, speeds, geofence, altitude frame and home
        (default :class:`MissionConfig`).

    Returns
    -------
    Mission
        Items in the order flown (take-off, path and photo points, return), geofence and rally.

    Raises
    ------
    MissionError
        The route has no photo point, no usable home, or positions outside WGS84 ranges.
    UsageError
        An option of ``cfg`` is out of range.
    """
    cfg = cfg or MissionConfig()
    cfg.validate()
    rd = as_route_data(route)
    if not rd.photo_indices:
        raise MissionError(
            f"route {rd.source!r} has no photo points ({len(rd.kinds)} waypoints: "
            f"{', '.join(sorted(set(rd.kinds)))}); nothing to inspect - check the plan's viewpoints"
        )
    geo, launch, notes = resolve_geo(rd, cfg)
    check_home(geo, f"route {rd.source!r} home" if cfg.home is None else "--home", MissionError)
    check_route(rd, launch)
    lla = geo.map_to_geodetic(rd.positions)  # (N, 3)
    home = geo.map_to_geodetic(np.asarray([launch]))[0]
    _check_geodetic(np.vstack([lla, home[None, :]]), rd.source)
    home_lla = (float(home[0]), float(home[1]), float(home[2]))
    rel = rd.positions[:, 2] - launch[2]
    amsl = lla[:, 2]
    if cfg.alt_frame == "relative":
        nav_frame, alts = FRAME_GLOBAL_RELATIVE_ALT, rel
    else:
        nav_frame, alts = FRAME_GLOBAL, amsl
    if rel[0] <= 0.0:
        notes.append(f"take-off waypoint is {rel[0]:.2f} m above the launch point (not above it)")

    items: list[MissionItem] = []
    photos: list[PhotoPoint] = []
    speed = cfg.speed if cfg.speed is not None else DEFAULT_SPEED
    hover = cfg.hover_speed if cfg.hover_speed is not None else speed

    def nav(i: int, cmd: int, p1: float, p2: float, p4: float) -> MissionItem:
        return MissionItem(
            cmd, nav_frame, [p1, p2, 0, p4, float(lla[i, 0]), float(lla[i, 1]), float(alts[i])]
        )

    items.append(nav(0, CMD_NAV_TAKEOFF, 0, 0, NAN))
    if cfg.speed is not None:
        items.append(
            MissionItem(CMD_DO_CHANGE_SPEED, FRAME_MISSION, [1, cfg.speed, -1, 0, 0, 0, 0])
        )
    for i in range(1, len(rd.kinds)):
        kind = rd.kinds[i]
        if kind == "photo":
            pitch = float(rd.pitch[i])
            heading = yaw_enu_to_mavlink(float(rd.yaw[i]))
            items.append(_gimbal_item(cfg, pitch))
            if cfg.firmware == "ardupilot":
                # ArduCopter ignores the waypoint's yaw (param 4): hold the heading with CONDITION_YAW
                # (absolute, default rate, shortest turn), which runs while the leg is flown
                items.append(
                    MissionItem(CMD_CONDITION_YAW, FRAME_MISSION, [heading, 0, 0, 0, 0, 0, 0])
                )
            items.append(nav(i, CMD_NAV_WAYPOINT, cfg.hold_s, cfg.acceptance_radius, heading))
            p = rd.positions[i]
            photos.append(
                PhotoPoint(
                    index=len(photos),
                    position=(float(p[0]), float(p[1]), float(p[2])),
                    lat=float(lla[i, 0]),
                    lon=float(lla[i, 1]),
                    alt_rel=float(rel[i]),
                    alt_amsl=float(amsl[i]),
                    heading_deg=heading,
                    yaw_enu=float(rd.yaw[i]),
                    pitch_deg=pitch,
                    target=rd.targets[i],
                    vertex=rd.vertex[i],
                    item_index=len(items) - 1,
                )
            )
            items.append(_camera_item(cfg))
        elif kind == "takeoff":
            continue  # a repeated take-off point adds nothing
        else:  # path, land
            items.append(nav(i, CMD_NAV_WAYPOINT, 0, cfg.acceptance_radius, NAN))
    items.append(_end_item(cfg, nav_frame, home_lla))

    fence, rally = _fence_and_rally(rd, cfg, geo, launch, lla, rel)
    return Mission(
        home_lla=home_lla,
        launch_map=(float(launch[0]), float(launch[1]), float(launch[2])),
        items=items,
        photos=photos,
        route_lla=[(float(a), float(b), float(c)) for a, b, c in lla],
        route_kinds=list(rd.kinds),
        firmware=FIRMWARES[cfg.firmware],
        cruise_speed=float(speed),
        hover_speed=float(hover),
        alt_frame=cfg.alt_frame,
        geofence=fence,
        rally=rally,
        params={"mission": cfg.to_json(), "geo": geo.to_json(), "route_source": rd.source},
        notes=notes,
    )


def _end_item(
    cfg: MissionConfig, nav_frame: int, home_lla: tuple[float, float, float]
) -> MissionItem:
    """The last item: return to launch, or land at the home point."""
    if cfg.end == "rtl":
        return MissionItem(CMD_NAV_RETURN_TO_LAUNCH, FRAME_MISSION, [0, 0, 0, 0, 0, 0, 0])
    land_alt = 0.0 if cfg.alt_frame == "relative" else home_lla[2]
    return MissionItem(CMD_NAV_LAND, nav_frame, [0, 0, 0, NAN, home_lla[0], home_lla[1], land_alt])


def _fence_and_rally(
    rd: RouteData,
    cfg: MissionConfig,
    geo: GeoHome,
    launch: tuple[float, float, float],
    lla: NDArray[np.float64],
    rel: NDArray[np.float64],
) -> tuple[list[tuple[float, float]], list[tuple[float, float, float]]]:
    """The geofence polygon (lat, lon) around the route and the launch, and the rally point
    (above the take-off waypoint; QGC rally altitudes are relative to home)."""
    fence: list[tuple[float, float]] = []
    if cfg.geofence_margin is not None:
        xy = np.vstack([rd.positions[:, :2], np.asarray(launch[:2])[None, :]])
        poly = convex_fence(xy, cfg.geofence_margin)
        pts = np.column_stack([poly, np.full(len(poly), launch[2])])
        g = geo.map_to_geodetic(pts)
        fence = [(float(a), float(b)) for a, b in g[:, :2]]
    rally: list[tuple[float, float, float]] = []
    if cfg.rally:
        rally = [(float(lla[0, 0]), float(lla[0, 1]), float(rel[0]))]
    return fence, rally

"""MAVLink mission vocabulary shared by the builder, the writers and the reader.

A :class:`MissionItem` is one MAVLink ``MISSION_ITEM`` as a ground station stores it: command,
frame, exactly seven params (NaN where a param is "unset"; the ``.plan`` writer turns NaN into
``null``), ``autocontinue``. Positions live in params 5..7 (lat, lon degrees; alt metres in the
item's frame).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

# MAV_CMD
CMD_NAV_WAYPOINT = 16
CMD_NAV_LOITER_TIME = 19
CMD_NAV_RETURN_TO_LAUNCH = 20
CMD_NAV_LAND = 21
CMD_NAV_TAKEOFF = 22
CMD_CONDITION_YAW = 115
CMD_DO_CHANGE_SPEED = 178
CMD_DO_SET_ROI = 201
CMD_DO_DIGICAM_CONTROL = 203
CMD_DO_MOUNT_CONTROL = 205
CMD_DO_SET_CAM_TRIGG_DIST = 206
CMD_DO_GIMBAL_MANAGER_PITCHYAW = 1000
CMD_IMAGE_START_CAPTURE = 2000

COMMAND_NAMES = {
    CMD_NAV_WAYPOINT: "NAV_WAYPOINT",
    CMD_NAV_LOITER_TIME: "NAV_LOITER_TIME",
    CMD_NAV_RETURN_TO_LAUNCH: "NAV_RETURN_TO_LAUNCH",
    CMD_NAV_LAND: "NAV_LAND",
    CMD_NAV_TAKEOFF: "NAV_TAKEOFF",
    CMD_CONDITION_YAW: "CONDITION_YAW",
    CMD_DO_CHANGE_SPEED: "DO_CHANGE_SPEED",
    CMD_DO_SET_ROI: "DO_SET_ROI",
    CMD_DO_DIGICAM_CONTROL: "DO_DIGICAM_CONTROL",
    CMD_DO_MOUNT_CONTROL: "DO_MOUNT_CONTROL",
    CMD_DO_SET_CAM_TRIGG_DIST: "DO_SET_CAM_TRIGG_DIST",
    CMD_DO_GIMBAL_MANAGER_PITCHYAW: "DO_GIMBAL_MANAGER_PITCHYAW",
    CMD_IMAGE_START_CAPTURE: "IMAGE_START_CAPTURE",
}

GIMBAL_COMMANDS = (CMD_DO_MOUNT_CONTROL, CMD_DO_GIMBAL_MANAGER_PITCHYAW)
CAMERA_COMMANDS = (CMD_IMAGE_START_CAPTURE, CMD_DO_DIGICAM_CONTROL)
# NAV commands whose params 5..7 are a position
POSITION_COMMANDS = (
    CMD_NAV_WAYPOINT,
    CMD_NAV_TAKEOFF,
    CMD_NAV_LAND,
    CMD_NAV_LOITER_TIME,
    CMD_DO_SET_ROI,
)

# MAV_FRAME
FRAME_GLOBAL = 0  # altitude AMSL
FRAME_MISSION = 2  # DO_ / CONDITION_ commands
FRAME_GLOBAL_RELATIVE_ALT = 3  # altitude relative to home
FRAME_GLOBAL_TERRAIN_ALT = 10

# MAV_AUTOPILOT
AUTOPILOT_ARDUPILOT = 3
AUTOPILOT_PX4 = 12
FIRMWARES = {"px4": AUTOPILOT_PX4, "ardupilot": AUTOPILOT_ARDUPILOT}

MAV_TYPE_QUADROTOR = 2
MAV_MOUNT_MODE_MAVLINK_TARGETING = 2

NAN = float("nan")


@dataclass
class MissionItem:
    """One mission item: ``params`` is exactly 7 floats (NaN = unset)."""

    command: int
    frame: int
    params: list[float]
    autocontinue: bool = True

    def __post_init__(self) -> None:
        if len(self.params) != 7:
            raise ValueError(f"a mission item has exactly 7 params, got {len(self.params)}")
        self.params = [float(p) for p in self.params]

    @property
    def name(self) -> str:
        """The MAVLink command name (``MAV_CMD_...``)."""
        return COMMAND_NAMES.get(self.command, f"MAV_CMD_{self.command}")

    @property
    def has_position(self) -> bool:
        """True for commands whose params 5-7 are a position."""
        return self.command in POSITION_COMMANDS

    @property
    def lat(self) -> float:
        """Latitude, degrees (param 5)."""
        return self.params[4]

    @property
    def lon(self) -> float:
        """Longitude, degrees (param 6)."""
        return self.params[5]

    @property
    def alt(self) -> float:
        """Altitude, metres in the item frame (param 7)."""
        return self.params[6]


def nan_to_none(v: float) -> float | None:
    """NaN -> None (JSON ``null``), other floats unchanged."""
    return None if math.isnan(v) else v


@dataclass
class PhotoPoint:
    """One photo of the mission: where (map frame and WGS84), heading, gimbal pitch, target."""

    index: int  # 0-based photo number
    position: tuple[float, float, float]  # map frame
    lat: float
    lon: float
    alt_rel: float  # metres above the launch point
    alt_amsl: float
    heading_deg: float  # MAVLink: degrees clockwise from north
    yaw_enu: float  # radians CCW from east
    pitch_deg: float  # 0 level, negative down
    target: tuple[float, float, float] | None
    vertex: int | None  # 0-based plan vertex
    item_index: int  # index (0-based) of its NAV_WAYPOINT in Mission.items
    gsd_mm: float | None = None  # ground sampling distance at the surface it sees, mm per pixel


@dataclass
class Mission:
    """A mission ready to be written in any of the export formats.

    ``home_lla`` is the planned home (launch point) WGS84 lat, lon, alt; relative altitudes are
    metres above it. ``route_lla`` ``(N, 3)`` is every route waypoint (take-off first) in WGS84 with
    AMSL altitude, for map views. ``geofence`` is one inclusion polygon ``[(lat, lon), ...]``,
    clockwise, or empty.
    """

    home_lla: tuple[float, float, float]
    launch_map: tuple[float, float, float]
    items: list[MissionItem]
    photos: list[PhotoPoint]
    route_lla: list[tuple[float, float, float]]
    route_kinds: list[str]
    firmware: int = AUTOPILOT_PX4
    vehicle_type: int = MAV_TYPE_QUADROTOR
    cruise_speed: float = 3.0
    hover_speed: float = 3.0
    alt_frame: str = "relative"
    geofence: list[tuple[float, float]] = field(default_factory=list)
    rally: list[tuple[float, float, float]] = field(default_factory=list)
    params: dict[str, Any] = field(default_factory=dict)
    notes: list[str] = field(default_factory=list)

    def counts(self) -> dict[str, int]:
        """Items, photos and the number of items of each command name."""
        out: dict[str, int] = {"items": len(self.items), "photos": len(self.photos)}
        for it in self.items:
            out[it.name] = out.get(it.name, 0) + 1
        return out

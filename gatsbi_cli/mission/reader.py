"""Read QGroundControl ``.plan`` and ``QGC WPL 100/110`` mission files back.

Reads files written by QGroundControl, Mission Planner and gatsbi (CRLF line endings fine).
:func:`mission_points` recovers the route from the items: take-off, path waypoints and photo
points (a ``NAV_WAYPOINT`` followed by a photo command, with the last gimbal pitch before it);
:func:`points_to_map` turns them into map-frame positions with a :class:`GeoHome`.
"""

from __future__ import annotations

import json
import math
import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from gatsbi_cli.errors import MissionError
from gatsbi_cli.geo import GeoHome, msl_to_ellipsoid, yaw_mavlink_to_enu
from gatsbi_cli.mission.model import (
    CAMERA_COMMANDS,
    CMD_NAV_TAKEOFF,
    CMD_NAV_WAYPOINT,
    FRAME_GLOBAL,
    FRAME_GLOBAL_RELATIVE_ALT,
    GIMBAL_COMMANDS,
    MissionItem,
)


@dataclass
class MissionFile:
    """A mission file's contents. ``home`` is lat, lon, alt (AMSL) or None."""

    path: str
    kind: str  # "plan" | "wpl"
    items: list[MissionItem]
    home: tuple[float, float, float] | None
    firmware: int | None = None
    vehicle_type: int | None = None
    cruise_speed: float | None = None
    hover_speed: float | None = None
    geofence: list[list[tuple[float, float]]] = field(default_factory=list)
    rally: list[tuple[float, float, float]] = field(default_factory=list)
    ground_station: str = ""

    @property
    def commands(self) -> list[int]:
        """The command number of every item, in order."""
        return [it.command for it in self.items]


@dataclass
class MissionPoint:
    """A positioned point recovered from a mission: ``alt`` AMSL if ``home`` is known."""

    kind: str  # takeoff | path | photo
    lat: float
    lon: float
    alt_amsl: float
    yaw_enu: float | None  # radians, None when the item left the heading unset
    pitch_deg: float | None  # photo points only
    item_index: int


def _param(v: Any, where: str) -> float:
    if v is None:
        return math.nan
    if isinstance(v, bool) or not isinstance(v, (int, float)):
        raise MissionError(f"{where}: param {v!r} is not a number or null")
    return float(v)


def _read_plan(path: str, doc: Any) -> MissionFile:
    if not isinstance(doc, dict) or doc.get("fileType") != "Plan":
        found = doc.get("fileType") if isinstance(doc, dict) else type(doc).__name__
        raise MissionError(
            f"{path!r} is not a QGroundControl plan (fileType {found!r}, expected 'Plan')"
        )
    mission = doc.get("mission")
    if not isinstance(mission, dict) or not isinstance(mission.get("items"), list):
        raise MissionError(f"{path!r} has no mission.items list; it is not a complete .plan")
    home_raw = mission.get("plannedHomePosition")
    home = None
    if home_raw is not None:
        try:
            lat, lon, alt = (float(v) for v in home_raw)
        except (TypeError, ValueError):
            raise MissionError(
                f"{path!r}: plannedHomePosition {home_raw!r} must be [lat, lon, alt]"
            ) from None
        home = (lat, lon, alt)
    items: list[MissionItem] = []
    for i, raw in enumerate(mission["items"]):
        where = f"{path!r} item {i + 1}"
        if not isinstance(raw, dict):
            raise MissionError(f"{where} is {raw!r}, not an object")
        if raw.get("type") != "SimpleItem":
            raise MissionError(
                f"{where} has type {raw.get('type')!r}; only SimpleItem (no complex survey items) is read"
            )
        params = raw.get("params")
        if not isinstance(params, list) or len(params) != 7:
            raise MissionError(f"{where} params {params!r} must be a list of exactly 7 values")
        try:
            cmd, frame = int(raw["command"]), int(raw["frame"])
        except (KeyError, TypeError, ValueError):
            raise MissionError(f"{where} lacks an integer command or frame") from None
        items.append(
            MissionItem(
                cmd, frame, [_param(p, where) for p in params], bool(raw.get("autoContinue", True))
            )
        )
    fence = []
    gf = doc.get("geoFence") if isinstance(doc.get("geoFence"), dict) else {}
    for poly in gf.get("polygons", []) if isinstance(gf, dict) else []:
        pts = poly.get("polygon", []) if isinstance(poly, dict) else []
        fence.append([(float(p[0]), float(p[1])) for p in pts])
    rp = doc.get("rallyPoints") if isinstance(doc.get("rallyPoints"), dict) else {}
    rally = [
        (float(p[0]), float(p[1]), float(p[2]))
        for p in (rp.get("points", []) if isinstance(rp, dict) else [])
    ]

    def opt(k: str) -> float | None:
        v = mission.get(k)
        return float(v) if isinstance(v, (int, float)) and not isinstance(v, bool) else None

    fw, vt = opt("firmwareType"), opt("vehicleType")
    return MissionFile(
        path=path,
        kind="plan",
        items=items,
        home=home,
        firmware=None if fw is None else int(fw),
        vehicle_type=None if vt is None else int(vt),
        cruise_speed=opt("cruiseSpeed"),
        hover_speed=opt("hoverSpeed"),
        geofence=fence,
        rally=rally,
        ground_station=str(doc.get("groundStation", "")),
    )


def _read_wpl(path: str, text: str) -> MissionFile:
    lines = text.splitlines()
    header = lines[0].strip().split()
    if len(header) != 3 or header[:2] != ["QGC", "WPL"] or header[2] not in ("100", "110"):
        raise MissionError(f"{path!r} first line {lines[0]!r} is not 'QGC WPL 110'")
    rows: list[tuple[int, MissionItem]] = []
    for n, line in enumerate(lines[1:], start=2):
        s = line.strip()
        if not s or s.startswith("#"):
            continue
        f = s.split("\t") if "\t" in s else s.split()
        if len(f) != 12:
            raise MissionError(
                f"{path!r} line {n}: {len(f)} fields, a QGC WPL line has 12 (seq current frame command p1..p4 lat lon alt autocontinue)"
            )
        try:
            seq, frame, cmd = int(f[0]), int(f[2]), int(f[3])
            params = [float(v) for v in f[4:11]]
            auto = int(float(f[11])) != 0
        except ValueError:
            raise MissionError(f"{path!r} line {n}: {s!r} has a non-numeric field") from None
        rows.append((seq, MissionItem(cmd, frame, params, auto)))
    if not rows:
        raise MissionError(f"{path!r} holds no waypoint lines (not even the home line 0)")
    home_item = rows[0][1] if rows[0][0] == 0 else None
    items = [it for seq, it in rows if not (seq == 0 and it is home_item)]
    home = (home_item.lat, home_item.lon, home_item.alt) if home_item is not None else None
    return MissionFile(path=path, kind="wpl", items=items, home=home)


def read_mission(path: str | os.PathLike[str]) -> MissionFile:
    """Read a mission file written by gatsbi or by a ground station.

    Parameters
    ----------
    path
        A QGroundControl ``.plan`` (JSON) or a ``QGC WPL 110`` file, detected by content.

    Returns
    -------
    MissionFile
        The items with their MAVLink commands, frames and params, and the planned home.

    Raises
    ------
    MissionError
        The file is missing, unreadable, or neither format.
    """
    p = Path(path)
    if not p.is_file():
        raise MissionError(f"mission file {str(path)!r} does not exist or is not a file")
    try:
        text = p.read_text(encoding="utf-8-sig")
    except (OSError, UnicodeDecodeError) as exc:
        raise MissionError(f"{str(path)!r} cannot be read as text ({exc})") from None
    if text.lstrip().startswith("QGC WPL"):
        return _read_wpl(str(path), text)
    try:
        doc = json.loads(text)
    except json.JSONDecodeError as exc:
        raise MissionError(
            f"{str(path)!r} is neither a QGroundControl .plan (JSON error: {exc.msg} at line {exc.lineno}) "
            "nor a 'QGC WPL 110' file"
        ) from None
    return _read_plan(str(path), doc)


def mission_points(mf: MissionFile) -> list[MissionPoint]:
    """Take-off, path and photo points of a mission, in order (AMSL altitudes).

    Relative-altitude items need the file's home; terrain-frame items cannot be placed and raise.
    """
    out: list[MissionPoint] = []
    pitch: float | None = None
    for i, it in enumerate(mf.items):
        if it.command in GIMBAL_COMMANDS:
            pitch = it.params[0]
            continue
        if it.command in CAMERA_COMMANDS:
            if (
                out
                and out[-1].kind == "path"
                and out[-1].item_index == _last_nav_index(mf.items, i)
            ):
                out[-1].kind = "photo"
                out[-1].pitch_deg = pitch
            continue
        if it.command not in (CMD_NAV_WAYPOINT, CMD_NAV_TAKEOFF):
            continue
        if it.frame == FRAME_GLOBAL_RELATIVE_ALT:
            if mf.home is None:
                raise MissionError(
                    f"{mf.path!r} item {i + 1} has a relative altitude but the file has no home"
                )
            alt = it.alt + mf.home[2]
        elif it.frame == FRAME_GLOBAL:
            alt = it.alt
        else:
            raise MissionError(
                f"{mf.path!r} item {i + 1} ({it.name}) uses frame {it.frame}; only frames 0 and 3 can be placed"
            )
        yaw = None if math.isnan(it.params[3]) else yaw_mavlink_to_enu(it.params[3])
        kind = "takeoff" if it.command == CMD_NAV_TAKEOFF else "path"
        out.append(MissionPoint(kind, it.lat, it.lon, alt, yaw, None, i))
    return out


def _last_nav_index(items: list[MissionItem], before: int) -> int:
    for j in range(before - 1, -1, -1):
        if items[j].command not in GIMBAL_COMMANDS and items[j].command not in CAMERA_COMMANDS:
            return j
    return -1


def points_to_map(points: list[MissionPoint], geo: GeoHome) -> NDArray[np.float64]:
    """Map-frame positions ``(N, 3)`` of mission points through ``geo`` (pymap3d).

    Mission files hold EGM96 mean-sea-level altitudes; ``geo`` is ellipsoidal like every
    :class:`GeoHome` (a NavSatFix, or :func:`file_home`), so the geoid height is added back.
    """
    if not points:
        return np.zeros((0, 3))
    lla = np.asarray([[p.lat, p.lon, p.alt_amsl] for p in points], dtype=np.float64)
    lla[:, 2] = msl_to_ellipsoid(lla[:, 0], lla[:, 1], lla[:, 2])
    return geo.geodetic_to_map(lla)


def file_home(mf: MissionFile, p_map: tuple[float, float, float]) -> GeoHome:
    """The file's planned home (mean sea level) as a :class:`GeoHome` at map point ``p_map``."""
    if mf.home is None:
        raise MissionError(f"{mf.path!r} has no planned home position")
    lat, lon, alt = mf.home
    return GeoHome(lat, lon, float(msl_to_ellipsoid(lat, lon, alt)), p_map=p_map, source=mf.path)

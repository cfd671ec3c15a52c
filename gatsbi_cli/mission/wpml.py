"""DJI WPML missions (``.kmz``) for DJI Pilot 2 / FlightHub 2, and a reader for them.

Laid out as DJI's WPML specification (Cloud API, "DJI WPML") describes: a ZIP archive with
``wpmz/template.kml`` (the editable waypoint template) and ``wpmz/waylines.wpml`` (what the
aircraft executes), KML 2.2 with the ``wpml`` namespace. ``missionConfig`` carries
``flyToWaylineMode``, ``finishAction``, ``exitOnRCLost``, ``takeOffSecurityHeight``,
``globalTransitionalSpeed``, ``globalRTHHeight`` and the ``droneInfo``/``payloadInfo`` enums of
the chosen ``--drone`` preset. One Placemark per waypoint: height relative to the take-off
point (``relativeToStartPoint``, the default) or, with ``--alt-frame amsl``, EGM96 altitude in
the template and WGS84 ellipsoidal height in the wayline (``executeHeightMode`` ``WGS84``);
heading (``smoothTransition`` to the photo heading), stop at every point (straight legs as the
route planner checked them); at photo points an action group ``gimbalRotate`` (pitch),
``hover`` (settle) and ``takePhoto``.
"""

from __future__ import annotations

import io
import math
import os
import xml.etree.ElementTree as ET
import zipfile
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from gatsbi_cli._version import __version__
from gatsbi_cli.errors import MissionError
from gatsbi_cli.geo import geoid_undulation
from gatsbi_cli.mission.model import Mission
from gatsbi_cli.mission.waypoints import FlightPoint, flight_points, headings_for_legs

KML_NS = "http://www.opengis.net/kml/2.2"
WPML_NS = "http://www.dji.com/wpmz/1.0.2"
WPML_NS_PREFIX = "http://www.dji.com/wpmz/"
TEMPLATE = "wpmz/template.kml"
WAYLINES = "wpmz/waylines.wpml"
MAX_WAYPOINTS = 65536  # wpml:index is in [0, 65535]
MAX_REL_HEIGHT = 1500.0  # m, the highest height limit DJI enterprise aircraft accept
TRANSITIONAL_MAX = 15.0  # m/s, globalTransitionalSpeed range [0, 15]
# Every action-group id must be unique within a file and in [0, 65535].
MAX_ACTION_GROUPS = 65536


@dataclass(frozen=True)
class DronePreset:
    """``droneInfo``/``payloadInfo`` enums of one aircraft + camera, and its limits."""

    name: str
    label: str
    drone_enum: int
    drone_sub_enum: int
    payload_enum: int
    payload_sub_enum: int = 0
    payload_position: int = 0
    max_speed: float = 15.0  # m/s
    pitch_range: tuple[float, float] = (-90.0, 30.0)  # controllable gimbal pitch, degrees


# Enum values from DJI WPML "Common Elements" (droneEnumValue/payloadEnumValue).
DRONES: dict[str, DronePreset] = {
    p.name: p
    for p in (
        DronePreset(
            "m300", "Matrice 300 RTK + Zenmuse H20T", 60, 0, 43, 0, 0, 23.0, (-120.0, 30.0)
        ),
        DronePreset(
            "m350", "Matrice 350 RTK + Zenmuse H20T", 89, 0, 43, 0, 0, 23.0, (-120.0, 30.0)
        ),
        DronePreset("m30", "Matrice 30", 67, 0, 52, 0, 0, 23.0, (-120.0, 45.0)),
        DronePreset("m30t", "Matrice 30T", 67, 1, 53, 0, 0, 23.0, (-120.0, 45.0)),
        DronePreset("m3e", "Mavic 3 Enterprise (M3E)", 77, 0, 66, 0, 0, 15.0, (-90.0, 35.0)),
        DronePreset("m3t", "Mavic 3 Thermal (M3T)", 77, 1, 67, 0, 0, 15.0, (-90.0, 35.0)),
    )
}
DEFAULT_DRONE = "m350"


def drone_preset(name: str) -> DronePreset:
    """The :class:`DronePreset` named ``name``; a clear error listing the presets otherwise."""
    try:
        return DRONES[name]
    except KeyError:
        raise MissionError(
            f"drone preset {name!r} is unknown; one of {', '.join(DRONES)} "
            "(M300/M350 RTK with H20T, M30/M30T, Mavic 3 Enterprise/Thermal)"
        ) from None


def _dji_heading(mav_deg: float) -> float:
    """MAVLink heading [0, 360) -> DJI heading angle [-180, 180)."""
    return (mav_deg + 180.0) % 360.0 - 180.0


def _fmt(v: float, digits: int = 6) -> str:
    s = f"{v:.{digits}f}".rstrip("0").rstrip(".")
    return "0" if s in ("-0", "") else s


class _Doc:
    """A KML document with the wpml namespace; ``w(parent, 'tag', text)`` adds a wpml child."""

    def __init__(self) -> None:
        self.root = ET.Element(f"{{{KML_NS}}}kml")
        self.doc = ET.SubElement(self.root, f"{{{KML_NS}}}Document")

    @staticmethod
    def w(parent: ET.Element, tag: str, text: Any = None) -> ET.Element:
        el = ET.SubElement(parent, f"{{{WPML_NS}}}{tag}")
        if text is not None:
            el.text = text if isinstance(text, str) else _fmt(float(text))
        return el

    @staticmethod
    def k(parent: ET.Element, tag: str, text: str | None = None) -> ET.Element:
        el = ET.SubElement(parent, f"{{{KML_NS}}}{tag}")
        if text is not None:
            el.text = text
        return el

    def tobytes(self) -> bytes:
        ET.register_namespace("", KML_NS)
        ET.register_namespace("wpml", WPML_NS)
        ET.indent(self.root, space="  ")
        return ET.tostring(self.root, encoding="UTF-8", xml_declaration=True) + b"\n"


@dataclass
class _Plan:
    points: list[FlightPoint]
    headings: list[float]
    ell: list[float]  # ellipsoidal heights
    end: str
    drone: DronePreset
    speed: float
    absolute: bool
    distance: float
    duration: float
    security_height: float
    rth_height: float


def _plan(m: Mission, drone: DronePreset) -> _Plan:
    pts, end = flight_points(m)
    if len(pts) > MAX_WAYPOINTS:
        raise MissionError(
            f"the mission has {len(pts)} waypoints; a DJI WPML wayline holds at most {MAX_WAYPOINTS}"
        )
    for i, p in enumerate(pts):
        if not (-MAX_REL_HEIGHT <= p.alt_rel <= MAX_REL_HEIGHT):
            raise MissionError(
                f"waypoint {i} is {p.alt_rel:.1f} m above the take-off point; DJI aircraft fly "
                f"within +-{MAX_REL_HEIGHT:g} m of it"
            )
        if p.photo and p.pitch_deg is not None:
            lo, hi = drone.pitch_range
            if not (lo <= p.pitch_deg <= hi):
                raise MissionError(
                    f"photo at waypoint {i} needs gimbal pitch {p.pitch_deg:.1f} deg; the "
                    f"{drone.label} gimbal turns {lo:g} to {hi:g} deg (plan with --gimbal-pitch {lo:g}:{min(hi, 0):g})"
                )
    if m.cruise_speed > drone.max_speed:
        raise MissionError(
            f"speed {m.cruise_speed:g} m/s is above the {drone.label}'s {drone.max_speed:g} m/s"
        )
    lat = np.asarray([p.lat for p in pts])
    lon = np.asarray([p.lon for p in pts])
    ell = np.asarray([p.alt_msl for p in pts]) + geoid_undulation(lat, lon)
    import pymap3d

    e, n, u = pymap3d.geodetic2enu(lat, lon, ell, lat[0], lon[0], ell[0])
    enu = np.column_stack([e, n, u])
    dist = float(np.linalg.norm(np.diff(enu, axis=0), axis=1).sum()) if len(pts) > 1 else 0.0
    hold = sum(p.hold_s for p in pts)
    rels = [p.alt_rel for p in pts]
    return _Plan(
        points=pts,
        headings=headings_for_legs(pts),
        ell=[float(v) for v in ell],
        end=end,
        drone=drone,
        speed=m.cruise_speed,
        absolute=m.alt_frame != "relative",
        distance=dist,
        duration=dist / m.cruise_speed + hold,
        security_height=min(MAX_REL_HEIGHT, max(2.0, pts[0].alt_rel)),
        rth_height=min(MAX_REL_HEIGHT, max(2.0, max(rels) + 5.0)),
    )


def _mission_config(d: _Doc, p: _Plan) -> None:
    mc = d.w(d.doc, "missionConfig")
    d.w(mc, "flyToWaylineMode", "safely")
    d.w(mc, "finishAction", "goHome" if p.end == "rtl" else "autoLand")
    d.w(mc, "exitOnRCLost", "executeLostAction")
    d.w(mc, "executeRCLostAction", "hover")
    d.w(mc, "takeOffSecurityHeight", p.security_height)
    d.w(mc, "globalTransitionalSpeed", min(p.speed, TRANSITIONAL_MAX))
    d.w(mc, "globalRTHHeight", p.rth_height)
    di = d.w(mc, "droneInfo")
    d.w(di, "droneEnumValue", str(p.drone.drone_enum))
    d.w(di, "droneSubEnumValue", str(p.drone.drone_sub_enum))
    pi = d.w(mc, "payloadInfo")
    d.w(pi, "payloadEnumValue", str(p.drone.payload_enum))
    d.w(pi, "payloadSubEnumValue", str(p.drone.payload_sub_enum))
    d.w(pi, "payloadPositionIndex", str(p.drone.payload_position))


def _point(d: _Doc, folder: ET.Element, i: int, fp: FlightPoint) -> ET.Element:
    pm = d.k(folder, "Placemark")
    pt = d.k(pm, "Point")
    d.k(pt, "coordinates", f"{fp.lon:.10f},{fp.lat:.10f}")
    d.w(pm, "index", str(i))
    return pm


def _heading(d: _Doc, parent: ET.Element, tag: str, heading: float) -> None:
    hp = d.w(parent, tag)
    d.w(hp, "waypointHeadingMode", "smoothTransition")
    d.w(hp, "waypointHeadingAngle", _dji_heading(heading))
    d.w(hp, "waypointHeadingPathMode", "followBadArc")


def _actions(d: _Doc, pm: ET.Element, i: int, fp: FlightPoint, group: int, p: _Plan) -> None:
    if not fp.photo:
        return
    g = d.w(pm, "actionGroup")
    d.w(g, "actionGroupId", str(group))
    d.w(g, "actionGroupStartIndex", str(i))
    d.w(g, "actionGroupEndIndex", str(i))
    d.w(g, "actionGroupMode", "sequence")
    d.w(d.w(g, "actionTrigger"), "actionTriggerType", "reachPoint")
    pos = str(p.drone.payload_position)
    n = 0

    def action(func: str) -> ET.Element:
        nonlocal n
        a = d.w(g, "action")
        d.w(a, "actionId", str(n))
        d.w(a, "actionActuatorFunc", func)
        n += 1
        return d.w(a, "actionActuatorFuncParam")

    r = action("gimbalRotate")
    d.w(r, "gimbalHeadingYawBase", "aircraft")
    d.w(r, "gimbalRotateMode", "absoluteAngle")
    d.w(r, "gimbalPitchRotateEnable", "1")
    d.w(r, "gimbalPitchRotateAngle", fp.pitch_deg if fp.pitch_deg is not None else 0.0)
    for axis in ("Roll", "Yaw"):
        d.w(r, f"gimbal{axis}RotateEnable", "0")
        d.w(r, f"gimbal{axis}RotateAngle", "0")
    d.w(r, "gimbalRotateTimeEnable", "0")
    d.w(r, "gimbalRotateTime", "0")
    d.w(r, "payloadPositionIndex", pos)
    if fp.hold_s > 0:
        d.w(action("hover"), "hoverTime", fp.hold_s)
    t = action("takePhoto")
    d.w(t, "fileSuffix", f"gatsbi_wp{i}")
    d.w(t, "payloadPositionIndex", pos)
    d.w(t, "useGlobalPayloadLensIndex", "0")
    d.w(t, "payloadLensIndex", "wide")


def template_kml(p: _Plan, created_ms: int) -> bytes:
    """``wpmz/template.kml``: the waypoint template DJI Pilot 2 opens for editing."""
    d = _Doc()
    d.w(d.doc, "author", f"gatsbi {__version__}")
    d.w(d.doc, "createTime", str(created_ms))
    d.w(d.doc, "updateTime", str(created_ms))
    _mission_config(d, p)
    f = d.k(d.doc, "Folder")
    d.w(f, "templateType", "waypoint")
    d.w(f, "templateId", "0")
    cs = d.w(f, "waylineCoordinateSysParam")
    d.w(cs, "coordinateMode", "WGS84")
    d.w(cs, "heightMode", "EGM96" if p.absolute else "relativeToStartPoint")
    d.w(cs, "positioningType", "GPS")
    d.w(f, "autoFlightSpeed", p.speed)
    d.w(f, "globalHeight", p.points[0].alt_msl if p.absolute else p.points[0].alt_rel)
    d.w(f, "caliFlightEnable", "0")
    d.w(f, "gimbalPitchMode", "manual")
    gh = d.w(f, "globalWaypointHeadingParam")
    d.w(gh, "waypointHeadingMode", "followWayline")
    d.w(gh, "waypointHeadingPathMode", "followBadArc")
    d.w(f, "globalWaypointTurnMode", "toPointAndStopWithDiscontinuityCurvature")
    d.w(f, "globalUseStraightLine", "1")
    group = 0
    for i, fp in enumerate(p.points):
        pm = _point(d, f, i, fp)
        d.w(pm, "ellipsoidHeight", p.ell[i])
        d.w(pm, "height", fp.alt_msl if p.absolute else fp.alt_rel)
        d.w(pm, "useGlobalHeight", "0")
        d.w(pm, "useGlobalSpeed", "1")
        d.w(pm, "useGlobalHeadingParam", "0")
        _heading(d, pm, "waypointHeadingParam", p.headings[i])
        d.w(pm, "useGlobalTurnParam", "1")
        if fp.photo:
            _actions(d, pm, i, fp, group, p)
            group += 1
    return d.tobytes()


def waylines_wpml(p: _Plan) -> bytes:
    """``wpmz/waylines.wpml``: the wayline the aircraft executes."""
    d = _Doc()
    _mission_config(d, p)
    f = d.k(d.doc, "Folder")
    d.w(f, "templateId", "0")
    d.w(f, "executeHeightMode", "WGS84" if p.absolute else "relativeToStartPoint")
    d.w(f, "waylineId", "0")
    d.w(f, "distance", p.distance)
    d.w(f, "duration", p.duration)
    d.w(f, "autoFlightSpeed", p.speed)
    group = 0
    for i, fp in enumerate(p.points):
        pm = _point(d, f, i, fp)
        d.w(pm, "executeHeight", p.ell[i] if p.absolute else fp.alt_rel)
        d.w(pm, "waypointSpeed", p.speed)
        _heading(d, pm, "waypointHeadingParam", p.headings[i])
        tp = d.w(pm, "waypointTurnParam")
        d.w(tp, "waypointTurnMode", "toPointAndStopWithDiscontinuityCurvature")
        d.w(tp, "waypointTurnDampingDist", "0")
        d.w(pm, "useStraightLine", "1")
        if fp.photo:
            _actions(d, pm, i, fp, group, p)
            group += 1
    return d.tobytes()


def kmz_bytes(m: Mission, drone: str | DronePreset = DEFAULT_DRONE, created_ms: int = 0) -> bytes:
    """The ``.kmz`` archive of ``m`` for ``drone`` (preset name or :class:`DronePreset`).

    ``created_ms`` (Unix ms) goes into the template's create/update time; 0 keeps the file
    byte-identical between runs.
    """
    preset = drone_preset(drone) if isinstance(drone, str) else drone
    p = _plan(m, preset)
    buf = io.BytesIO()
    with zipfile.ZipFile(buf, "w", compression=zipfile.ZIP_DEFLATED) as z:
        for name, data in ((TEMPLATE, template_kml(p, created_ms)), (WAYLINES, waylines_wpml(p))):
            info = zipfile.ZipInfo(name, date_time=(1980, 1, 1, 0, 0, 0))
            info.compress_type = zipfile.ZIP_DEFLATED
            z.writestr(info, data)
    return buf.getvalue()


# ---------------------------------------------------------------- reader


@dataclass
class WpmlPoint:
    """One Placemark of a wayline: ``height`` in the file's height mode, heading DJI degrees."""

    index: int
    lat: float
    lon: float
    height: float
    heading_deg: float | None  # DJI [-180, 180], None when the file gives no angle
    actions: list[tuple[str, dict[str, str]]] = field(default_factory=list)

    @property
    def photo(self) -> bool:
        """True when the waypoint takes a photo."""
        return any(f == "takePhoto" for f, _ in self.actions)

    @property
    def pitch_deg(self) -> float | None:
        """The gimbal pitch the waypoint sets, degrees, or None."""
        for f, prm in self.actions:
            if f == "gimbalRotate" and prm.get("gimbalPitchRotateEnable", "1") == "1":
                return float(prm["gimbalPitchRotateAngle"])
        return None


@dataclass
class WpmlFile:
    """The executable wayline of a ``.kmz`` (or a bare ``waylines.wpml``)."""

    path: str
    namespace: str
    config: dict[str, str]
    drone_enum: int | None
    payload_enum: int | None
    height_mode: str
    points: list[WpmlPoint]
    has_template: bool
    template_height_mode: str | None = None


def _ns_of(root: ET.Element, where: str) -> str:
    for el in root.iter():
        if el.tag.startswith("{" + WPML_NS_PREFIX):
            return el.tag[1:].split("}")[0]
    raise MissionError(f"{where} has no DJI wpml elements (namespace {WPML_NS_PREFIX}...)")


def _parse(data: bytes, where: str) -> ET.Element:
    try:
        return ET.fromstring(data)
    except ET.ParseError as exc:
        raise MissionError(f"{where} is not well-formed XML ({exc})") from None


def _text(el: ET.Element | None, tag: str, ns: str) -> str | None:
    if el is None:
        return None
    c = el.find(f"{{{ns}}}{tag}")
    return None if c is None or c.text is None else c.text.strip()


def _num(v: str | None, what: str) -> float:
    try:
        x = float(v) if v is not None else math.nan
    except ValueError:
        raise MissionError(f"{what} {v!r} is not a number") from None
    if not math.isfinite(x):
        raise MissionError(f"{what} is missing or not a finite number ({v!r})")
    return x


def read_wpml(path: str | os.PathLike[str]) -> WpmlFile:
    """Read a DJI WPML ``.kmz`` (ZIP with ``wpmz/waylines.wpml``) or a bare ``.wpml`` file."""
    p = Path(path)
    where = repr(str(path))
    if not p.is_file():
        raise MissionError(f"mission file {where} does not exist or is not a file")
    template: bytes | None = None
    if zipfile.is_zipfile(p):
        with zipfile.ZipFile(p) as z:
            names = z.namelist()
            if WAYLINES not in names:
                raise MissionError(
                    f"{where} is a ZIP without {WAYLINES} (holds {', '.join(names[:5]) or 'nothing'}); "
                    "not a DJI WPML mission"
                )
            data = z.read(WAYLINES)
            template = z.read(TEMPLATE) if TEMPLATE in names else None
    else:
        data = p.read_bytes()
    root = _parse(data, where)
    ns = _ns_of(root, where)
    doc = root.find(f"{{{KML_NS}}}Document")
    if doc is None:
        raise MissionError(f"{where}: no kml Document element")
    mc = doc.find(f"{{{ns}}}missionConfig")
    if mc is None:
        raise MissionError(f"{where}: no wpml:missionConfig")
    config = {c.tag.split("}")[1]: (c.text or "").strip() for c in mc if len(c) == 0}
    de = _text(mc.find(f"{{{ns}}}droneInfo"), "droneEnumValue", ns)
    pe = _text(mc.find(f"{{{ns}}}payloadInfo"), "payloadEnumValue", ns)
    folder = doc.find(f"{{{KML_NS}}}Folder")
    if folder is None:
        raise MissionError(f"{where}: no wayline Folder")
    mode = _text(folder, "executeHeightMode", ns) or ""
    points: list[WpmlPoint] = []
    for pm in folder.findall(f"{{{KML_NS}}}Placemark"):
        coords = pm.findtext(f"{{{KML_NS}}}Point/{{{KML_NS}}}coordinates", "").strip()
        parts = coords.replace("\n", "").split(",")
        idx = int(_num(_text(pm, "index", ns), f"{where} wpml:index"))
        what = f"{where} waypoint {idx}"
        if len(parts) < 2:
            raise MissionError(f"{what}: coordinates {coords!r} are not 'lon,lat'")
        lon, lat = _num(parts[0], f"{what} longitude"), _num(parts[1], f"{what} latitude")
        h = _num(_text(pm, "executeHeight", ns), f"{what} executeHeight")
        hp = pm.find(f"{{{ns}}}waypointHeadingParam")
        ang = _text(hp, "waypointHeadingAngle", ns)
        hmode = _text(hp, "waypointHeadingMode", ns)
        heading = float(ang) if ang is not None and hmode in ("smoothTransition", "fixed") else None
        acts: list[tuple[str, dict[str, str]]] = []
        for g in pm.findall(f"{{{ns}}}actionGroup"):
            for a in g.findall(f"{{{ns}}}action"):
                func = _text(a, "actionActuatorFunc", ns) or ""
                prm_el = a.find(f"{{{ns}}}actionActuatorFuncParam")
                prm = (
                    {c.tag.split("}")[1]: (c.text or "").strip() for c in prm_el}
                    if prm_el is not None
                    else {}
                )
                acts.append((func, prm))
        points.append(WpmlPoint(idx, lat, lon, h, heading, acts))
    if [q.index for q in points] != list(range(len(points))):
        raise MissionError(f"{where}: waypoint indexes are not 0, 1, 2, ... in order")
    tmode = None
    if template is not None:
        troot = _parse(template, f"{where} {TEMPLATE}")
        cs = troot.find(f".//{{{ns}}}waylineCoordinateSysParam")
        tmode = _text(cs, "heightMode", ns)
    return WpmlFile(
        path=str(path),
        namespace=ns,
        config=config,
        drone_enum=None if de is None else int(de),
        payload_enum=None if pe is None else int(pe),
        height_mode=mode,
        points=points,
        has_template=template is not None,
        template_height_mode=tmode,
    )

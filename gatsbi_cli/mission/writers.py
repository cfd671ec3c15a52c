"""Mission writers: QGroundControl ``.plan``, ``QGC WPL 110``, KML, GeoJSON, CSV, DJI WPML
``.kmz`` and Litchi CSV.

Every writer goes through :func:`gatsbi_cli.fileio.atomic_write`; ``-`` writes to stdout (text
formats). Absolute altitudes are EGM96 mean sea level (:mod:`gatsbi_cli.mission.datum`). The
output suffix must fit the format: ``-o mission.kmz`` writes KMZ, ``-o mission.kmz --format
plan`` and unknown suffixes are refused.
"""

from __future__ import annotations

import csv
import io
import json
import math
import os
from pathlib import Path
from typing import Any
from xml.sax.saxutils import escape

from gatsbi_cli._version import __version__
from gatsbi_cli.errors import MissionError
from gatsbi_cli.fileio import atomic_write
from gatsbi_cli.mission.datum import DATUM_KEY, to_msl
from gatsbi_cli.mission.model import (
    FRAME_GLOBAL,
    FRAME_GLOBAL_RELATIVE_ALT,
    Mission,
    MissionItem,
    nan_to_none,
)

FORMATS = ("plan", "wpl", "kml", "geojson", "csv", "kmz", "litchi")
SUFFIX_FORMAT = {
    ".plan": "plan",
    ".waypoints": "wpl",
    ".wpl": "wpl",
    ".txt": "wpl",
    ".kml": "kml",
    ".geojson": "geojson",
    ".json": "geojson",
    ".csv": "csv",
    ".kmz": "kmz",
}
# suffixes each format may be written to (the first is its usual one)
FORMAT_SUFFIXES = {
    "plan": (".plan",),
    "wpl": (".waypoints", ".wpl", ".txt"),
    "kml": (".kml",),
    "geojson": (".geojson", ".json"),
    "csv": (".csv",),
    "kmz": (".kmz",),
    "litchi": (".csv",),
}
BINARY_FORMATS = ("kmz",)
GROUND_STATION = f"gatsbi {__version__}"


def format_for(path: str | os.PathLike[str], fmt: str | None) -> str:
    """The export format: ``fmt`` if given, else from the suffix of ``path`` (``-``: plan).

    Parameters
    ----------
    path : str or os.PathLike
        The mission file.
    fmt : str, optional
        One of :data:`FORMATS`.

    Returns
    -------
    str

    Raises
    ------
    MissionError
        An unknown format or suffix, one that does not fit ``fmt`` (``mission.kmz`` with
        ``plan``), or a binary format to standard output.
    """
    if fmt is not None and fmt not in FORMATS:
        raise MissionError(f"format {fmt!r} must be one of {', '.join(FORMATS)}")
    if str(path) == "-":
        f = fmt or "plan"
        if f in BINARY_FORMATS:
            raise MissionError(f"{f} is a binary archive; write it to a file with -o mission.kmz")
        return f
    suffix = Path(path).suffix.lower()
    if fmt is None:
        if suffix not in SUFFIX_FORMAT:
            known = " ".join(sorted(SUFFIX_FORMAT))
            raise MissionError(
                f"output {str(path)!r}: suffix {suffix or '(none)'!r} names no mission format; "
                f"use one of {known} or pass --format"
            )
        return SUFFIX_FORMAT[suffix]
    device = Path(path).exists() and not Path(path).is_file()  # -o /dev/null --format plan
    if suffix not in FORMAT_SUFFIXES[fmt] and not device:
        raise MissionError(
            f"output {str(path)!r} does not fit --format {fmt}: its files end in "
            f"{' or '.join(FORMAT_SUFFIXES[fmt])}"
            + (f" ({suffix} is {SUFFIX_FORMAT[suffix]})" if suffix in SUFFIX_FORMAT else "")
        )
    return fmt


def _item_json(it: MissionItem, jump_id: int) -> dict[str, Any]:
    params: list[float | None] = [nan_to_none(p) for p in it.params[:4]]
    tail = it.params[4:]
    if any(math.isnan(p) for p in tail):
        raise MissionError(
            f"{it.name} has a NaN in params 5-7 {tail!r}; a .plan allows null only in params 1-4"
        )
    params += tail
    d: dict[str, Any] = {
        "autoContinue": bool(it.autocontinue),
        "command": it.command,
        "doJumpId": jump_id,
        "frame": it.frame,
        "params": params,
        "type": "SimpleItem",
    }
    if it.has_position and it.frame in (FRAME_GLOBAL, FRAME_GLOBAL_RELATIVE_ALT):
        d["AMSLAltAboveTerrain"] = None
        d["Altitude"] = it.alt
        d["AltitudeMode"] = 1 if it.frame == FRAME_GLOBAL_RELATIVE_ALT else 2
    return d


def plan_document(m: Mission) -> dict[str, Any]:
    """The QGroundControl ``.plan`` JSON document of a mission.

    Parameters
    ----------
    m : Mission
        A validated mission.

    Returns
    -------
    dict
        ``fileType: Plan`` with the mission items, the planned home and the geofence (if any).
    """
    polygons = []
    if m.geofence:
        polygons.append(
            {"inclusion": True, "polygon": [[lat, lon] for lat, lon in m.geofence], "version": 1}
        )
    return {
        "fileType": "Plan",
        "geoFence": {"circles": [], "polygons": polygons, "version": 2},
        # .plan has no datum field: the ground-station string names it (QGC shows it as is)
        "groundStation": f"{GROUND_STATION} (absolute altitudes: EGM96 mean sea level)",
        "mission": {
            "cruiseSpeed": m.cruise_speed,
            "firmwareType": m.firmware,
            "globalPlanAltitudeMode": 1 if m.alt_frame == "relative" else 2,
            "hoverSpeed": m.hover_speed,
            "items": [_item_json(it, i + 1) for i, it in enumerate(m.items)],
            "plannedHomePosition": list(m.home_lla),
            "vehicleType": m.vehicle_type,
            "version": 2,
        },
        "rallyPoints": {"points": [list(p) for p in m.rally], "version": 2},
        "version": 1,
    }


def plan_text(m: Mission) -> str:
    """The QGroundControl ``.plan`` JSON text of a mission.

    Parameters
    ----------
    m : Mission
        A validated mission.

    Returns
    -------
    str
    """
    return json.dumps(plan_document(m), indent=4, allow_nan=False) + "\n"


def _num(v: float, digits: int) -> str:
    return "nan" if math.isnan(v) else f"{v:.{digits}f}"


def wpl_text(m: Mission) -> str:
    """``QGC WPL 110`` text: line 0 the home (AMSL), then every item; 12 tab-separated fields.

    Parameters
    ----------
    m : Mission
        A validated mission.

    Returns
    -------
    str
    """
    lines = ["QGC WPL 110"]
    lat, lon, alt = m.home_lla
    lines.append(
        "\t".join(
            [
                "0",
                "1",
                "0",
                "16",
                "0",
                "0",
                "0",
                "0",
                f"{lat:.10f}",
                f"{lon:.10f}",
                f"{alt:.4f}",
                "1",
            ]
        )
    )
    for seq, it in enumerate(m.items, start=1):
        p = it.params
        fields = [str(seq), "0", str(it.frame), str(it.command)]
        fields += [_num(v, 6) for v in p[:4]]
        if it.has_position:
            fields += [_num(p[4], 10), _num(p[5], 10), _num(p[6], 4)]
        else:
            fields += [_num(v, 6) for v in p[4:]]
        fields.append("1" if it.autocontinue else "0")
        lines.append("\t".join(fields))
    return "\n".join(lines) + "\n"


def geojson_document(m: Mission) -> dict[str, Any]:
    """GeoJSON FeatureCollection: the route line, the home and one Point per photo.

    Parameters
    ----------
    m : Mission
        A validated mission.

    Returns
    -------
    dict
    """
    feats: list[dict[str, Any]] = [
        {
            "type": "Feature",
            "geometry": {
                "type": "LineString",
                "coordinates": [[lon, lat, alt] for lat, lon, alt in m.route_lla],
            },
            "properties": {
                "name": "route",
                "kinds": m.route_kinds,
                "altitude": "amsl",
                "altitude_datum": m.params.get(DATUM_KEY, ""),
            },
        },
        {
            "type": "Feature",
            "geometry": {
                "type": "Point",
                "coordinates": [m.home_lla[1], m.home_lla[0], m.home_lla[2]],
            },
            "properties": {"name": "home"},
        },
    ]
    for ph in m.photos:
        feats.append(
            {
                "type": "Feature",
                "geometry": {"type": "Point", "coordinates": [ph.lon, ph.lat, ph.alt_amsl]},
                "properties": {
                    "name": f"photo {ph.index + 1}",
                    "photo": ph.index + 1,
                    "alt_rel_m": ph.alt_rel,
                    "heading_deg": ph.heading_deg,
                    "gimbal_pitch_deg": ph.pitch_deg,
                    "target": list(ph.target) if ph.target else None,
                    "position_map": list(ph.position),
                    "vertex": ph.vertex,
                },
            }
        )
    if m.geofence:
        ring = [[lon, lat] for lat, lon in m.geofence]
        ring = ring[::-1] + [ring[-1]]  # GeoJSON outer rings are counter-clockwise and closed
        feats.append(
            {
                "type": "Feature",
                "geometry": {"type": "Polygon", "coordinates": [ring]},
                "properties": {"name": "geofence"},
            }
        )
    return {"type": "FeatureCollection", "features": feats}


def kml_text(m: Mission) -> str:
    """KML: the route as an absolute-altitude LineString and one Placemark per photo.

    Parameters
    ----------
    m : Mission
        A validated mission.

    Returns
    -------
    str
    """
    coords = " ".join(f"{lon:.9f},{lat:.9f},{alt:.3f}" for lat, lon, alt in m.route_lla)
    out = [
        '<?xml version="1.0" encoding="UTF-8"?>',
        '<kml xmlns="http://www.opengis.net/kml/2.2">',
        "<Document>",
        f"<name>{escape(GROUND_STATION)} inspection mission</name>",
        f"<description>absolute altitudes: {escape(str(m.params.get(DATUM_KEY, '')))}</description>",
        '<Style id="route"><LineStyle><color>ff00a5ff</color><width>3</width></LineStyle></Style>',
        "<Placemark><name>route</name><styleUrl>#route</styleUrl>",
        f"<LineString><altitudeMode>absolute</altitudeMode><coordinates>{coords}</coordinates></LineString>",
        "</Placemark>",
        f"<Placemark><name>home</name><Point><altitudeMode>absolute</altitudeMode><coordinates>{m.home_lla[1]:.9f},{m.home_lla[0]:.9f},{m.home_lla[2]:.3f}</coordinates></Point></Placemark>",
    ]
    for ph in m.photos:
        data = {
            "alt_rel_m": f"{ph.alt_rel:.3f}",
            "heading_deg": f"{ph.heading_deg:.2f}",
            "gimbal_pitch_deg": f"{ph.pitch_deg:.2f}",
            "target": "" if ph.target is None else ",".join(f"{v:.3f}" for v in ph.target),
            "vertex": "" if ph.vertex is None else str(ph.vertex),
        }
        ext = "".join(
            f'<Data name="{k}"><value>{escape(v)}</value></Data>' for k, v in data.items()
        )
        out.append(
            f"<Placemark><name>photo {ph.index + 1}</name><ExtendedData>{ext}</ExtendedData>"
            f"<Point><altitudeMode>absolute</altitudeMode><coordinates>{ph.lon:.9f},{ph.lat:.9f},{ph.alt_amsl:.3f}</coordinates></Point></Placemark>"
        )
    if m.geofence:
        ring = " ".join(f"{lon:.9f},{lat:.9f}" for lat, lon in [*m.geofence, m.geofence[0]])
        out.append(
            "<Placemark><name>geofence</name><Polygon><outerBoundaryIs><LinearRing>"
            f"<coordinates>{ring}</coordinates></LinearRing></outerBoundaryIs></Polygon></Placemark>"
        )
    out += ["</Document>", "</kml>"]
    return "\n".join(out) + "\n"


CSV_COLUMNS = [
    "photo",
    "lat",
    "lon",
    "alt_rel_m",
    "alt_amsl_m",
    "heading_deg",
    "gimbal_pitch_deg",
    "target_x",
    "target_y",
    "target_z",
    "x",
    "y",
    "z",
    "vertex",
    "gsd_mm",
]


def csv_text(m: Mission) -> str:
    """One CSV row per photo point: lat, lon, altitude, heading, gimbal pitch, target voxel, map
    position.

    Parameters
    ----------
    m : Mission
        A validated mission.

    Returns
    -------
    str
    """
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(CSV_COLUMNS)
    for ph in m.photos:
        t = ph.target if ph.target is not None else (math.nan, math.nan, math.nan)
        w.writerow(
            [
                ph.index + 1,
                f"{ph.lat:.10f}",
                f"{ph.lon:.10f}",
                f"{ph.alt_rel:.4f}",
                f"{ph.alt_amsl:.4f}",
                f"{ph.heading_deg:.3f}",
                f"{ph.pitch_deg:.3f}",
                *(_num(v, 4) for v in t),
                *(f"{v:.4f}" for v in ph.position),
                "" if ph.vertex is None else ph.vertex,
                "" if ph.gsd_mm is None else f"{ph.gsd_mm:.3f}",
            ]
        )
    return buf.getvalue()


def mission_text(m: Mission, fmt: str) -> str:
    """The mission rendered in a text format.

    Parameters
    ----------
    m : Mission
        A validated mission.
    fmt : str
        A text format of :data:`FORMATS`.

    Returns
    -------
    str

    Raises
    ------
    MissionError
        A binary format, or a Litchi mission that needs several parts.
    """
    to_msl(m)
    if fmt in BINARY_FORMATS:
        raise MissionError(f"{fmt} is a binary archive, not text; write it with write_mission")
    if fmt == "litchi":
        from gatsbi_cli.mission.litchi import csv_text as litchi_csv
        from gatsbi_cli.mission.litchi import litchi_points, split_parts

        parts = split_parts(litchi_points(m))
        if len(parts) > 1:
            raise MissionError(
                f"the Litchi mission needs {len(parts)} parts; write it to a file (-o mission.csv)"
            )
        return litchi_csv(parts[0])
    if fmt == "plan":
        return plan_text(m)
    if fmt == "wpl":
        return wpl_text(m)
    if fmt == "kml":
        return kml_text(m)
    if fmt == "geojson":
        return json.dumps(geojson_document(m), indent=1, allow_nan=False) + "\n"
    if fmt == "csv":
        return csv_text(m)
    raise MissionError(f"format {fmt!r} must be one of {', '.join(FORMATS)}")


def mission_files(
    m: Mission, path: str | os.PathLike[str], fmt: str, drone: str = "m350"
) -> list[tuple[str | os.PathLike[str], str | bytes]]:
    """Every file that writing a mission makes, all rendered (and validated) before any is
    written.

    Parameters
    ----------
    m : Mission
        A validated mission.
    path : str or os.PathLike
        The mission file (several Litchi parts get numbered names beside it).
    fmt : str
        One of :data:`FORMATS`.
    drone : str
        The DJI drone preset (KMZ only).

    Returns
    -------
    list of (path, contents)
        Text or bytes per file.

    Raises
    ------
    MissionError
        What the format cannot hold (too many waypoints, an unknown drone, ...).
    """
    to_msl(m)
    if fmt == "kmz":
        from gatsbi_cli.mission.wpml import kmz_bytes

        return [(path, kmz_bytes(m, drone))]
    if fmt == "litchi" and str(path) != "-":
        from gatsbi_cli.mission.litchi import litchi_files

        return [(p, t) for p, t in litchi_files(m, path)]
    return [(path, mission_text(m, fmt))]


def write_mission(
    m: Mission, path: str | os.PathLike[str], fmt: str | None = None, drone: str = "m350"
) -> str:
    """Write ``m`` to ``path`` atomically.

    Parameters
    ----------
    m
        The mission (:func:`gatsbi_cli.mission.build_mission`).
    path
        Output file; ``-`` writes to stdout.
    fmt
        ``plan``, ``wpl``, ``kml``, ``geojson``, ``csv``, ``kmz`` or ``litchi``; None picks it
        from the suffix of ``path``.
    drone
        The DJI preset of ``kmz`` files (:data:`gatsbi_cli.mission.wpml.DRONES`).

    Returns
    -------
    str
        The format written. Litchi missions longer than 99 waypoints become ``NAME-partK.csv``
        files (a note in ``m.notes`` lists them).

    Raises
    ------
    MissionError
        The format is unknown or does not match the suffix, or the file cannot be written.
    """
    f = format_for(path, fmt)
    files = mission_files(m, path, f, drone)
    for p, data in files:
        with atomic_write(p, "wb" if isinstance(data, bytes) else "w") as fh:
            fh.write(data)
    return f

"""Missions from routes: WGS84 geodesy, yaw and gimbal conventions, writers per format, a reader.

``export_mission(route, out, cfg, fmt)`` is what ``gatsbi export-mission`` and ``gatsbi run`` call.
"""

from __future__ import annotations

import os

from gatsbi_cli.mission.build import DEFAULT_SPEED, MissionConfig, build_mission
from gatsbi_cli.mission.model import Mission, MissionItem, PhotoPoint
from gatsbi_cli.mission.reader import (
    MissionFile,
    MissionPoint,
    mission_points,
    points_to_map,
    read_mission,
)
from gatsbi_cli.mission.writers import FORMATS, format_for, mission_text, write_mission
from gatsbi_cli.route_file import (
    JsonDict,
    Route,
    RouteData,
    as_route_data,
    load_route,
    route_from_json,
)

__all__ = [
    "DEFAULT_SPEED",
    "FORMATS",
    "Mission",
    "MissionConfig",
    "MissionFile",
    "MissionItem",
    "MissionPoint",
    "PhotoPoint",
    "RouteData",
    "as_route_data",
    "build_mission",
    "export_mission",
    "format_for",
    "load_route",
    "mission_points",
    "mission_text",
    "points_to_map",
    "read_mission",
    "route_from_json",
    "write_mission",
]


def export_mission(
    route: RouteData | Route | JsonDict | str | os.PathLike[str],
    out: str | os.PathLike[str],
    cfg: MissionConfig | None = None,
    fmt: str | None = None,
) -> Mission:
    """Build the mission of a route and write it in one format.

    Parameters
    ----------
    route : RouteData, Route, dict, str or os.PathLike
        The route (see :func:`gatsbi_cli.route_file.as_route_data`).
    out : str or os.PathLike
        The mission file; ``-`` writes standard output (text formats).
    cfg : MissionConfig, optional
        Home, speed, hold, altitude reference, fence; default: :class:`MissionConfig` ().
    fmt : str, optional
        ``plan``, ``waypoints``, ``kml``, ``geojson``, ``csv``, ... (see
        :func:`gatsbi_cli.mission.writers.format_for`); default: from the suffix of ``out``.

    Returns
    -------
    Mission
        What was written.

    Raises
    ------
    MissionError
        An unknown format, a route without home and no ``cfg.home``, or a mission the format
        cannot hold.
    """
    f = format_for(out, fmt)  # validate before any work
    m = build_mission(route, cfg)
    write_mission(m, out, f)
    return m

"""Hand-made routes for the mission tests (the JSON contract of 'gatsbi route')."""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any

HOME = {
    "lat": 38.98,
    "lon": -76.94,
    "alt": 40.0,
    "p_map": [1.0, -2.0, 0.3],
    "source": "test NavSatFix",
}


def route_body(home: bool = True, photos: bool = True) -> dict[str, Any]:
    """Take-off above the launch point, a path point, three photos looking north/east/down, land."""
    wps: list[dict[str, Any]] = [
        {
            "position": [1.0, -2.0, 2.3],
            "kind": "takeoff",
            "yaw": None,
            "pitch": None,
            "vertex": 0,
            "target": None,
        },
        {
            "position": [6.0, -2.0, 4.3],
            "kind": "path",
            "yaw": None,
            "pitch": None,
            "vertex": None,
            "target": None,
        },
    ]
    if photos:
        wps += [
            # looking north (ENU yaw pi/2) -> MAVLink heading 0
            {
                "position": [11.0, -2.0, 4.3],
                "kind": "photo",
                "yaw": math.pi / 2,
                "pitch": -30.0,
                "vertex": 3,
                "target": [11.25, 3.25, 1.75],
            },
            # looking east (ENU yaw 0) -> heading 90
            {
                "position": [11.0, 8.0, 6.3],
                "kind": "photo",
                "yaw": 0.0,
                "pitch": 0.0,
                "vertex": 7,
                "target": [16.25, 8.25, 6.25],
            },
            {
                "position": [20.0, 8.0, 12.0],
                "kind": "path",
                "yaw": None,
                "pitch": None,
                "vertex": None,
                "target": None,
            },
            # looking west and straight down
            {
                "position": [25.0, 0.0, 9.0],
                "kind": "photo",
                "yaw": math.pi,
                "pitch": -90.0,
                "vertex": 12,
                "target": [25.25, 0.25, 4.25],
            },
        ]
    wps.append(
        {
            "position": [1.0, -2.0, 2.3],
            "kind": "land",
            "yaw": None,
            "pitch": None,
            "vertex": 0,
            "target": None,
        }
    )
    return {
        "format": "gatsbi-route",
        "version": 1,
        "frame": "map",
        "home": HOME if home else None,
        "params": {"dd": 1.25},
        "waypoints": wps,
        "summary": {
            "tour_length_m": 60.0,
            "flown_length_m": 70.0,
            "legs_planned": 5,
            "legs_replanned": 0,
            "resolves": 0,
            "dropped": [],
            "time_s": 0.1,
        },
        "takeoff_ground": [1.0, -2.0, 0.3],
    }


def write_route(path: Path, **kw: Any) -> Path:
    path.write_text(json.dumps(route_body(**kw), indent=1))
    return path

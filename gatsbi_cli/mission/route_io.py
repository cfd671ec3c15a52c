"""Read the route artifact (JSON kind ``gatsbi-route`` version 1) into plain arrays.

The mission exporter reads the JSON directly so it depends only on the file contract, not on
the motion-planning code: ``{frame, home, params, waypoints: [{position, kind, yaw, pitch,
vertex, target}], summary}``. ``gatsbi_cli.motion.Route`` objects are accepted too (anything with
``to_json()``/``to_dict()`` giving that body, or the attributes of the contract).
"""

from __future__ import annotations

import math
import os
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray

from gatsbi_cli.errors import MissionError
from gatsbi_cli.fileio import read_json_artifact
from gatsbi_cli.geo import GeoHome

ROUTE_KIND = "gatsbi-route"
ROUTE_VERSION = 1
WAYPOINT_KINDS = ("takeoff", "photo", "path", "land")


@dataclass
class RouteData:
    """A route as the exporter needs it.

    ``positions`` ``(N, 3) float64`` map frame; ``kinds`` per waypoint; ``yaw`` ``(N,)`` radians ENU
    (NaN where unset); ``pitch`` ``(N,)`` degrees (NaN where unset); ``vertex`` per waypoint
    (0-based plan vertex or None); ``targets`` per waypoint (map-frame point or None).
    """

    positions: NDArray[np.float64]
    kinds: list[str]
    yaw: NDArray[np.float64]
    pitch: NDArray[np.float64]
    vertex: list[int | None]
    targets: list[tuple[float, float, float] | None]
    frame: str = "map"
    home: GeoHome | None = None
    takeoff_ground: tuple[float, float, float] | None = None
    params: dict[str, Any] = field(default_factory=dict)
    summary: dict[str, Any] = field(default_factory=dict)
    source: str = ""

    @property
    def photo_indices(self) -> list[int]:
        return [i for i, k in enumerate(self.kinds) if k == "photo"]

    def to_json(self) -> dict[str, Any]:
        """The ``gatsbi-route`` body (without format/version)."""
        wps = []
        for i in range(len(self.kinds)):
            t = self.targets[i]
            wps.append(
                {
                    "position": [float(v) for v in self.positions[i]],
                    "kind": self.kinds[i],
                    "yaw": None if math.isnan(self.yaw[i]) else float(self.yaw[i]),
                    "pitch": None if math.isnan(self.pitch[i]) else float(self.pitch[i]),
                    "vertex": self.vertex[i],
                    "target": None if t is None else [float(v) for v in t],
                }
            )
        body: dict[str, Any] = {
            "frame": self.frame,
            "home": self.home.to_json() if self.home else None,
            "params": self.params,
            "waypoints": wps,
            "summary": self.summary,
        }
        if self.takeoff_ground is not None:
            body["takeoff_ground"] = list(self.takeoff_ground)
        return body


def _vec3(v: Any, what: str) -> tuple[float, float, float]:
    try:
        a = [float(x) for x in v]
    except (TypeError, ValueError):
        raise MissionError(f"{what} {v!r} is not a list of 3 numbers") from None
    if len(a) != 3 or not all(math.isfinite(x) for x in a):
        raise MissionError(f"{what} {v!r} must be 3 finite numbers [x, y, z]")
    return (a[0], a[1], a[2])


def _opt_float(v: Any, what: str) -> float:
    if v is None:
        return math.nan
    try:
        f = float(v)
    except (TypeError, ValueError):
        raise MissionError(f"{what} {v!r} is not a number or null") from None
    if not math.isfinite(f):
        raise MissionError(f"{what} {v!r} must be finite or null")
    return f


def route_from_json(doc: dict[str, Any], source: str = "route") -> RouteData:
    """Validate a ``gatsbi-route`` body and turn it into :class:`RouteData`."""
    wps = doc.get("waypoints")
    if not isinstance(wps, list) or not wps:
        raise MissionError(
            f"{source!r} has no waypoints (got {type(wps).__name__}); regenerate it with 'gatsbi route'"
        )
    pos, kinds, yaw, pitch, vertex, targets = [], [], [], [], [], []
    for i, w in enumerate(wps):
        if not isinstance(w, dict):
            raise MissionError(f"{source!r}: waypoint {i} is {w!r}, not an object")
        pos.append(_vec3(w.get("position"), f"{source!r}: waypoint {i} position"))
        k = w.get("kind")
        if k not in WAYPOINT_KINDS:
            raise MissionError(
                f"{source!r}: waypoint {i} kind {k!r} is not one of {', '.join(WAYPOINT_KINDS)}"
            )
        kinds.append(str(k))
        yaw.append(_opt_float(w.get("yaw"), f"{source!r}: waypoint {i} yaw"))
        pitch.append(_opt_float(w.get("pitch"), f"{source!r}: waypoint {i} pitch"))
        v = w.get("vertex")
        if v is not None and (not isinstance(v, int) or isinstance(v, bool) or v < 0):
            raise MissionError(
                f"{source!r}: waypoint {i} vertex {v!r} must be a non-negative integer or null"
            )
        vertex.append(v)
        t = w.get("target")
        targets.append(None if t is None else _vec3(t, f"{source!r}: waypoint {i} target"))
        if k == "photo" and (math.isnan(yaw[-1]) or math.isnan(pitch[-1])):
            raise MissionError(
                f"{source!r}: photo waypoint {i} lacks yaw or pitch ({w.get('yaw')!r}, {w.get('pitch')!r})"
            )
    try:
        home = GeoHome.from_json(doc.get("home"))
    except (KeyError, TypeError, ValueError) as exc:
        raise MissionError(f"{source!r}: home {doc.get('home')!r} is malformed ({exc})") from None
    tg = doc.get("takeoff_ground")
    params = doc.get("params") if isinstance(doc.get("params"), dict) else {}
    if tg is None and isinstance(params, dict):
        tg = params.get("takeoff_ground")
    summary = doc.get("summary") if isinstance(doc.get("summary"), dict) else {}
    return RouteData(
        positions=np.asarray(pos, dtype=np.float64).reshape(-1, 3),
        kinds=kinds,
        yaw=np.asarray(yaw, dtype=np.float64),
        pitch=np.asarray(pitch, dtype=np.float64),
        vertex=vertex,
        targets=targets,
        frame=str(doc.get("frame", "map")),
        home=home,
        takeoff_ground=None if tg is None else _vec3(tg, f"{source!r}: takeoff_ground"),
        params=dict(params or {}),
        summary=dict(summary or {}),
        source=source,
    )


def load_route(path: str | os.PathLike[str]) -> RouteData:
    """Read a ``.route`` file (``-`` = stdin)."""
    doc = read_json_artifact(path, ROUTE_KIND, ROUTE_VERSION, error=MissionError)
    return route_from_json(doc, str(path))


def as_route_data(route: Any) -> RouteData:
    """A :class:`RouteData` from a path, a JSON body, a RouteData or a ``motion.Route``-like object."""
    if isinstance(route, RouteData):
        return route
    if isinstance(route, (str, os.PathLike)):
        return load_route(route)
    if isinstance(route, dict):
        return route_from_json(route)
    for meth in ("to_json", "to_dict", "body"):
        f = getattr(route, meth, None)
        if callable(f):
            doc = f()
            if isinstance(doc, dict):
                return route_from_json(doc)
    raise MissionError(f"cannot read a route from {type(route).__name__!r}; pass a .route file")

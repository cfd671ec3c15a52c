"""The route artifact: the :class:`Route` model and its file format (JSON ``gatsbi-route`` v1).

This module sits on the low floor beside :mod:`gatsbi_cli.sitemap`: the route stage
(:mod:`gatsbi_cli.motion`) writes routes, the mission exporter (:mod:`gatsbi_cli.mission`), the
report and the safety check read them, and none of those needs the others to do so.

File body (``format``/``version`` added by :func:`gatsbi_cli.fileio.write_json_artifact`)::

    {frame, home, params, waypoints: [{position, kind, yaw, pitch, vertex, target}], summary}

``position``/``target`` are map-frame metres, ``yaw`` radians counter-clockwise from east (ENU),
``pitch`` degrees (0 level, negative down), ``vertex`` the 0-based plan vertex of a photo,
take-off or landing, ``kind`` one of :data:`WAYPOINT_KINDS`.

Two views of the same file:

- :class:`Route`: waypoints as JSON-shaped dicts, what the route stage builds and saves;
  :meth:`Route.load` raises :class:`~gatsbi_cli.errors.RouteError`.
- :class:`RouteData`: parallel arrays, what the exporter needs; :func:`load_route` and
  :func:`route_from_json` raise :class:`~gatsbi_cli.errors.MissionError`.
"""

from __future__ import annotations

import math
import os
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any, TypedDict, cast

import numpy as np
from numpy.typing import NDArray

from gatsbi_cli.documents import HomeJson
from gatsbi_cli.errors import MissionError, RouteError
from gatsbi_cli.fileio import read_json_artifact, write_json_artifact
from gatsbi_cli.geo import GeoHome

ROUTE_KIND = "gatsbi-route"
ROUTE_VERSION = 1
WAYPOINT_KINDS = ("takeoff", "photo", "path", "land")

#: A JSON object as read from or written to an artifact.
JsonDict = dict[str, Any]


class Waypoint(TypedDict):
    """One waypoint of a route file (see the module docstring for units and frames)."""

    position: list[float]
    kind: str
    yaw: float | None
    pitch: float | None
    vertex: int | None
    target: list[float] | None


class DroppedSummary(TypedDict):
    """A viewpoint the route stage gave up: 0-based vertex, position, why and what became of
    its cluster."""

    vertex: int
    position: list[float]
    reason: str


#: A planned leg between vertices ``from`` < ``to``: how (straight / rrt / none), its straight
#: and planned length, and whether the final route flies it (functional form: ``from`` is a
#: keyword).
LegSummary = TypedDict(
    "LegSummary",
    {
        "from": int,
        "to": int,
        "how": str,
        "straight_m": float,
        "planned_m": float | None,
        "in_route": bool,
    },
)


class RouteSummary(TypedDict, total=False):
    """The route stage's ``summary`` (``gatsbi route --json``): lengths in metres, times in
    seconds, counts of legs by how they were planned, dropped viewpoints, the safety check."""

    tour_length_m: float
    input_tour_length_m: float
    flown_length_m: float
    photos: int
    repeat_photos_flown_through: int  # a later flight's photo points that would see nothing new
    waypoints: int
    legs_planned: int
    legs_straight: int
    legs_replanned: int  # around an obstacle: legs_rrt + legs_grid
    legs_rrt: int
    legs_grid: int
    grid_expanded: int
    legs_over_dd: int
    legs_forbidden: int
    legs_no_path: int  # the online horizon's legs without a path (proved or not)
    legs_no_path_proved: int
    legs_detour_in_route: int
    rrt_iterations: int
    rrt_wall_capped: int
    resolves: int
    resolves_after_drops: int
    iteration_cap_hit: bool
    unreachable_vertices: int
    cut_off_vertices: int  # of those: given up before planning (the grid search's graph)
    dropped: list[DroppedSummary]
    legs: list[LegSummary]
    min_clearance_m: float
    min_unknown_clearance_m: float | None
    min_surface_clearance_bound_m: float
    clearance_rule: str
    safety_samples: int
    time_s: float
    time_grid_s: float
    safe_grid_built: bool
    time_planning_s: float
    time_solve_s: float
    time_check_s: float


def make_waypoint(
    position: NDArray[np.float64] | Sequence[float],
    kind: str,
    vertex: int | None = None,
    yaw: float | None = None,
    pitch: float | None = None,
    target: NDArray[np.float64] | Sequence[float] | None = None,
) -> Waypoint:
    """A :class:`Waypoint` with plain-float fields.

    Parameters
    ----------
    position : array, shape (3,)
        Map-frame position, metres.
    kind : str
        One of :data:`WAYPOINT_KINDS`.
    vertex : int, optional
        0-based plan vertex (photos, take-off, landing).
    yaw, pitch : float, optional
        Camera yaw (radians, ENU) and gimbal pitch (degrees); photos only.
    target : array, shape (3,), optional
        Map-frame point the camera looks at.

    Returns
    -------
    Waypoint
    """
    return {
        "position": [float(x) for x in position],
        "kind": kind,
        "yaw": None if yaw is None else float(yaw),
        "pitch": None if pitch is None else float(pitch),
        "vertex": None if vertex is None else int(vertex),
        "target": None if target is None else [float(x) for x in target],
    }


@dataclass
class Route:
    """An ordered flight: ``waypoints`` and the route stage's ``summary``.

    Attributes
    ----------
    frame : str
        Name of the map frame the positions are in.
    home : HomeJson or None
        Geo-reference (``GeoHome.to_json()`` body) or None when the log had none.
    params : dict
        Effective options of the route stage that made it.
    waypoints : list of Waypoint
        Take-off first, landing last.
    summary : RouteSummary
        Lengths, leg counts, timings (see ``gatsbi route --json``).
    """

    frame: str
    home: HomeJson | None
    params: JsonDict
    waypoints: list[Waypoint]
    summary: RouteSummary = field(default_factory=lambda: RouteSummary())

    def positions(self) -> NDArray[np.float64]:
        """Waypoint positions in flight order.

        Returns
        -------
        ndarray, shape (W, 3), float64
            Map frame, metres.
        """
        return np.array([w["position"] for w in self.waypoints], dtype=np.float64).reshape(-1, 3)

    def photos(self) -> list[Waypoint]:
        """The photo waypoints, in flight order.

        Returns
        -------
        list of Waypoint
        """
        return [w for w in self.waypoints if w["kind"] == "photo"]

    def to_json(self) -> JsonDict:
        """The file body.

        Returns
        -------
        dict
            ``frame``, ``home``, ``params``, ``waypoints``, ``summary`` (no ``format``/``version``).
        """
        return {
            "frame": self.frame,
            "home": self.home,
            "params": self.params,
            "waypoints": self.waypoints,
            "summary": self.summary,
        }

    def save(self, path: str | os.PathLike[str]) -> None:
        """Write the route as a JSON artifact (kind ``gatsbi-route`` version 1), atomically.

        Parameters
        ----------
        path : str or os.PathLike
            The file; ``-`` writes standard output.

        Raises
        ------
        GatsbiError
            The file cannot be written.
        """
        write_json_artifact(path, ROUTE_KIND, ROUTE_VERSION, self.to_json())

    @classmethod
    def load(cls, path: str | os.PathLike[str]) -> Route:
        """Read a route file, checking kind, version and every waypoint.

        Parameters
        ----------
        path : str or os.PathLike
            The file; ``-`` reads standard input.

        Returns
        -------
        Route

        Raises
        ------
        RouteError
            The file is missing, of another kind or version, or a waypoint is malformed.
        """
        doc = read_json_artifact(path, ROUTE_KIND, ROUTE_VERSION, error=RouteError)
        wps = doc.get("waypoints")
        if not isinstance(wps, list) or not wps:
            raise RouteError(f"{str(path)!r}: route has no waypoints; make it with 'gatsbi route'")
        out = [_checked_waypoint(w, n, str(path)) for n, w in enumerate(wps)]
        home = doc.get("home")
        return cls(
            frame=str(doc.get("frame", "map")),
            home=cast(HomeJson, home) if isinstance(home, dict) else None,
            params=dict(doc.get("params") or {}),
            waypoints=out,
            summary=cast(RouteSummary, dict(doc.get("summary") or {})),
        )


def _checked_waypoint(w: Any, n: int, path: str) -> Waypoint:
    try:
        pos = [float(v) for v in w["position"]]
        kind = str(w["kind"])
    except (KeyError, TypeError, ValueError):
        raise RouteError(f"{path!r}: waypoint {n} {w!r} lacks a position or kind") from None
    if len(pos) != 3 or not all(math.isfinite(v) for v in pos) or kind not in WAYPOINT_KINDS:
        raise RouteError(
            f"{path!r}: waypoint {n} has position {pos!r} / kind {kind!r}; need x,y,z and "
            f"one of {', '.join(WAYPOINT_KINDS)}"
        )
    return make_waypoint(
        pos,
        kind,
        vertex=None if w.get("vertex") is None else int(w["vertex"]),
        yaw=w.get("yaw"),
        pitch=w.get("pitch"),
        target=w.get("target"),
    )


@dataclass
class RouteData:
    """A route as the exporter needs it: parallel per-waypoint arrays.

    Attributes
    ----------
    positions : array, shape (N, 3), float64
        Map-frame positions.
    kinds : list of str
        Kind per waypoint.
    yaw : array, shape (N,), float64
        Radians ENU, NaN where unset.
    pitch : array, shape (N,), float64
        Degrees, NaN where unset.
    vertex : list of int or None
        0-based plan vertex per waypoint.
    targets : list of (x, y, z) or None
        Map-frame point each photo looks at.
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
    params: JsonDict = field(default_factory=dict)
    summary: JsonDict = field(default_factory=dict)
    source: str = ""

    @property
    def photo_indices(self) -> list[int]:
        """Indices of the photo waypoints."""
        return [i for i, k in enumerate(self.kinds) if k == "photo"]

    def to_json(self) -> JsonDict:
        """The ``gatsbi-route`` body, waypoints rebuilt from the arrays.

        Returns
        -------
        dict
            As :meth:`Route.to_json` (no ``format``/``version``).
        """
        wps = [
            make_waypoint(
                self.positions[i],
                self.kinds[i],
                vertex=self.vertex[i],
                yaw=None if math.isnan(self.yaw[i]) else float(self.yaw[i]),
                pitch=None if math.isnan(self.pitch[i]) else float(self.pitch[i]),
                target=self.targets[i],
            )
            for i in range(len(self.kinds))
        ]
        body: JsonDict = {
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


def route_from_json(doc: JsonDict, source: str = "route") -> RouteData:
    """Validate a ``gatsbi-route`` body and turn it into :class:`RouteData`.

    Parameters
    ----------
    doc : dict
        The file body (as :meth:`Route.to_json` gives it).
    source : str
        Name used in error messages.

    Returns
    -------
    RouteData

    Raises
    ------
    MissionError
        No waypoints, or a waypoint, the home or the take-off ground is malformed.
    """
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
    """Read a ``.route`` file as :class:`RouteData`.

    Parameters
    ----------
    path : str or os.PathLike
        The file; ``-`` reads standard input.

    Returns
    -------
    RouteData

    Raises
    ------
    MissionError
        The file is missing, of another kind or version, or malformed.
    """
    doc = read_json_artifact(path, ROUTE_KIND, ROUTE_VERSION, error=MissionError)
    return route_from_json(doc, str(path))


def as_route_data(route: RouteData | Route | JsonDict | str | os.PathLike[str]) -> RouteData:
    """A :class:`RouteData` from a path, a file body, a :class:`Route` or a RouteData.

    Parameters
    ----------
    route : RouteData, Route, dict, str or os.PathLike
        What to turn into parallel arrays; a RouteData is returned as it is.

    Returns
    -------
    RouteData

    Raises
    ------
    MissionError
        ``route`` is none of those, or what it holds is malformed.
    """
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


__all__ = [
    "ROUTE_KIND",
    "ROUTE_VERSION",
    "WAYPOINT_KINDS",
    "DroppedSummary",
    "JsonDict",
    "LegSummary",
    "Route",
    "RouteData",
    "RouteSummary",
    "Waypoint",
    "as_route_data",
    "load_route",
    "make_waypoint",
    "route_from_json",
]

"""Litchi mission CSV (Litchi Mission Hub "Import"), and a reader for it.

The header is Litchi's: ``latitude, longitude, altitude(m), heading(deg), curvesize(m),
rotationdir, gimbalmode, gimbalpitchangle``, 15 ``actiontypeN, actionparamN`` pairs,
``altitudemode, speed(m/s), poi_latitude, poi_longitude, poi_altitude(m), poi_altitudemode,
photo_timeinterval, photo_distinterval``. Altitudes are metres above the take-off point
(``altitudemode`` 0), inside Litchi's -200..500 m. The heading column only counts under the
mission's "Custom" heading mode (a global setting the CSV cannot carry), so every photo also
gets explicit actions: rotate aircraft (4) to the heading (degrees clockwise from north, 0..360), tilt camera (5) to the pitch, stay
(0) for the hold time, take photo (1). Litchi/DJI waypoints must be >= 0.6 m apart: photos
closer than that share one waypoint (up to 3 photos, 12 of the 15 actions).

A mission with more than :data:`MAX_WAYPOINTS` waypoints is written as parts
(``NAME-part1.csv`` ...); each part starts where the previous ended.
"""

from __future__ import annotations

import csv
import io
import math
import os
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from gatsbi_cli.errors import MissionError
from gatsbi_cli.mission.model import Mission
from gatsbi_cli.mission.waypoints import (
    FlightPoint,
    flight_points,
    headings_for_legs,
    pitches_for_legs,
)

N_ACTIONS = 15
HEADER = [
    "latitude",
    "longitude",
    "altitude(m)",
    "heading(deg)",
    "curvesize(m)",
    "rotationdir",
    "gimbalmode",
    "gimbalpitchangle",
    *[f"action{k}{n}" for n in range(1, N_ACTIONS + 1) for k in ("type", "param")],
    "altitudemode",
    "speed(m/s)",
    "poi_latitude",
    "poi_longitude",
    "poi_altitude(m)",
    "poi_altitudemode",
    "photo_timeinterval",
    "photo_distinterval",
]
MAX_WAYPOINTS = 99  # per mission (DJI SDK waypoint missions Litchi uploads)
ALT_RANGE = (-200.0, 500.0)  # m above the take-off point
PITCH_RANGE = (-90.0, 30.0)  # deg, Litchi's gimbal pitch range
MIN_SPACING = 0.6  # m between waypoints
MAX_STAY_MS = 32000
ACT_STAY, ACT_PHOTO, ACT_ROTATE, ACT_TILT = 0, 1, 4, 5
GIMBAL_INTERPOLATE = 2


@dataclass
class LitchiPoint:
    """One Litchi waypoint: position, altitude above take-off, and its photos (heading, pitch)."""

    lat: float
    lon: float
    alt: float
    heading_deg: float
    pitch_deg: float
    actions: list[tuple[int, float]] = field(default_factory=list)
    speed: float = 0.0
    new_part: bool = False  # starts a new mission (too many photos for one waypoint here)

    @property
    def photos(self) -> list[tuple[float, float]]:
        """(heading deg [0, 360), pitch deg) of each photo, from the actions before it."""
        out = []
        heading, pitch = self.heading_deg, self.pitch_deg
        for t, v in self.actions:
            if t == ACT_ROTATE:
                heading = v % 360.0
            elif t == ACT_TILT:
                pitch = v
            elif t == ACT_PHOTO:
                out.append((heading, pitch))
        return out


def _dist(a: FlightPoint, b: FlightPoint) -> float:
    import pymap3d

    e, n, u = pymap3d.geodetic2enu(b.lat, b.lon, b.alt_msl, a.lat, a.lon, a.alt_msl)
    return float(math.sqrt(e * e + n * n + u * u))


def _actions(
    photos: list[tuple[float, float]], hold_s: float, per_photo_stay: bool
) -> list[tuple[int, float]]:
    """Actions taking ``photos`` [(heading, pitch)] at one waypoint; a rotation or tilt is left
    out when the aircraft or gimbal is already there."""
    stay = (ACT_STAY, float(min(MAX_STAY_MS, round(hold_s * 1000.0))))
    acts: list[tuple[int, float]] = []
    if hold_s > 0 and not per_photo_stay:
        acts.append(stay)
    cur_h: float | None = None
    cur_p: float | None = None
    for h, p in photos:
        heading = round(h, 2) % 360.0  # Litchi's rotate action takes a heading in [0, 360)
        if cur_h is None or abs(heading - cur_h) > 1e-9:
            acts.append((ACT_ROTATE, heading))
        if cur_p is None or abs(p - cur_p) > 1e-9:
            acts.append((ACT_TILT, p))
        if hold_s > 0 and per_photo_stay:
            acts.append(stay)
        acts.append((ACT_PHOTO, 0.0))
        cur_h, cur_p = heading, p
    return acts


def _fit(photos: list[tuple[float, float]], hold_s: float) -> list[list[tuple[int, float]]]:
    """Action lists of at most 15 for the photos at one place: all at one waypoint if they fit
    (a stay before each photo, else one stay on arrival), else in consecutive chunks."""
    for per in (True, False):
        a = _actions(photos, hold_s, per)
        if len(a) <= N_ACTIONS:
            return [a]
    out: list[list[tuple[int, float]]] = []
    chunk: list[tuple[float, float]] = []
    for ph in photos:
        if chunk and len(_actions([*chunk, ph], hold_s, False)) > N_ACTIONS:
            out.append(_actions(chunk, hold_s, False))
            chunk = []
        chunk.append(ph)
    out.append(_actions(chunk, hold_s, False))
    return out


def litchi_points(m: Mission) -> list[LitchiPoint]:
    """The mission as Litchi waypoints, validated.

    Consecutive points closer than 0.6 m to the first of them are one waypoint with all their
    photos; when those need more than 15 actions, the rest go to a waypoint at the same place
    that starts a new mission part (``new_part``), since consecutive waypoints of one mission
    must be 0.6 m apart.
    """
    if m.alt_frame != "relative":
        raise MissionError(
            "Litchi altitudes are relative to the take-off point; --alt-frame amsl does not apply "
            "to --format litchi"
        )
    pts, _end = flight_points(m)
    headings, pitches = headings_for_legs(pts), pitches_for_legs(pts)
    groups: list[tuple[int, list[tuple[float, float]], float]] = []  # anchor, photos, hold
    for i, fp in enumerate(pts):
        if not (ALT_RANGE[0] <= fp.alt_rel <= ALT_RANGE[1]):
            raise MissionError(
                f"waypoint {i + 1} is {fp.alt_rel:.1f} m above the take-off point; Litchi allows "
                f"{ALT_RANGE[0]:g} to {ALT_RANGE[1]:g} m"
            )
        if fp.photo and not (PITCH_RANGE[0] <= pitches[i] <= PITCH_RANGE[1]):
            raise MissionError(
                f"photo at waypoint {i + 1} needs gimbal pitch {pitches[i]:.1f} deg; Litchi's "
                f"range is {PITCH_RANGE[0]:g} to {PITCH_RANGE[1]:g} deg"
            )
        shots = [(headings[i] % 360.0, pitches[i])] if fp.photo else []
        if groups and _dist(pts[groups[-1][0]], fp) < MIN_SPACING:
            a, ph, hold = groups[-1]
            groups[-1] = (a, ph + shots, max(hold, fp.hold_s))
        else:
            groups.append((i, shots, fp.hold_s))
    out: list[LitchiPoint] = []
    for a, photos, hold in groups:
        fp = pts[a]
        for k, acts in enumerate(_fit(photos, hold) if photos else [[]]):
            out.append(
                LitchiPoint(
                    fp.lat,
                    fp.lon,
                    fp.alt_rel,
                    (photos[0][0] if photos else headings[a]) % 360.0,
                    photos[0][1] if photos else pitches[a],
                    acts,
                    m.cruise_speed,
                    new_part=k > 0,
                )
            )
    if len(out) < 2:
        raise MissionError(f"a Litchi mission needs at least 2 waypoints, this one has {len(out)}")
    return out


def split_parts(points: list[LitchiPoint], limit: int = MAX_WAYPOINTS) -> list[list[LitchiPoint]]:
    """Missions of at most ``limit`` waypoints, also cut before every ``new_part`` point; a part
    cut for length starts at the previous part's last point (without repeating its photos)."""
    if limit < 2:
        raise MissionError(f"waypoint limit {limit} must be >= 2")
    parts: list[list[LitchiPoint]] = [[]]
    for p in points:
        cur = parts[-1]
        if p.new_part and cur:
            parts.append([p])
        elif len(cur) >= limit:
            last = cur[-1]
            parts.append(
                [
                    LitchiPoint(
                        last.lat,
                        last.lon,
                        last.alt,
                        last.heading_deg,
                        last.pitch_deg,
                        [],
                        last.speed,
                    ),
                    p,
                ]
            )
        else:
            cur.append(p)
    if any(len(q) < 2 for q in parts):
        raise MissionError(
            "the Litchi mission would have a part of one waypoint (a Litchi mission needs 2); "
            "too many photos at one spot at the very end of the route"
        )
    return parts


def _num(v: float, digits: int) -> str:
    s = f"{v:.{digits}f}".rstrip("0").rstrip(".")
    return "0" if s in ("-0", "") else s


def csv_text(points: list[LitchiPoint]) -> str:
    """The Litchi mission CSV (Litchi's own header and column order) of ``points``."""
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(HEADER)
    for p in points:
        acts = p.actions + [(-1, 0.0)] * (N_ACTIONS - len(p.actions))
        row = [
            f"{p.lat:.9f}",
            f"{p.lon:.9f}",
            _num(p.alt, 3),
            _num(p.heading_deg, 2),
            "0.2",  # curvesize(m): Litchi's smallest; straight legs with "Straight Lines" path mode
            "0",
            str(GIMBAL_INTERPOLATE),
            _num(p.pitch_deg, 2),
        ]
        for t, v in acts:
            row += [str(t), _num(v, 2)]
        row += ["0", _num(p.speed, 2), "0", "0", "0", "0", "-1", "-1"]
        w.writerow(row)
    return buf.getvalue()


def part_paths(path: str | os.PathLike[str], n: int) -> list[Path]:
    """``mission.csv`` for one part, else ``mission-part1.csv``, ``mission-part2.csv`` ..."""
    p = Path(path)
    if n == 1:
        return [p]
    return [p.with_name(f"{p.stem}-part{k}{p.suffix}") for k in range(1, n + 1)]


def litchi_files(
    m: Mission, path: str | os.PathLike[str], limit: int = MAX_WAYPOINTS
) -> list[tuple[Path, str]]:
    """``[(path, csv text), ...]`` of the mission, split into parts when it is too long."""
    pts = litchi_points(m)
    parts = split_parts(pts, limit)
    paths = part_paths(path, len(parts))
    if len(parts) > 1:
        spills = sum(p.new_part for p in pts)
        why = f"{len(pts)} waypoints are more than {limit} per mission" if len(pts) > limit else ""
        if spills:
            why += (" and " if why else "") + (
                f"{spills} spot{'s' if spills > 1 else ''} with more photos than 15 actions hold"
            )
        m.notes.append(
            f"Litchi: {why}: written as {len(parts)} parts "
            + ", ".join(q.name for q in paths)
            + " (fly them in order; each starts where the previous ended)"
        )
    return [(q, csv_text(pts)) for q, pts in zip(paths, parts, strict=True)]


def read_litchi(path: str | os.PathLike[str]) -> list[LitchiPoint]:
    """Read a Litchi mission CSV (metric header) into :class:`LitchiPoint` rows."""
    p = Path(path)
    if not p.is_file():
        raise MissionError(f"Litchi file {str(path)!r} does not exist or is not a file")
    text = p.read_text(encoding="utf-8-sig")
    rows = list(csv.reader(io.StringIO(text)))
    if not rows:
        raise MissionError(f"{str(path)!r} is empty")
    head = [h.strip() for h in rows[0]]
    need = ["latitude", "longitude", "altitude(m)", "heading(deg)", "gimbalpitchangle"]
    missing = [h for h in need if h not in head]
    if missing:
        raise MissionError(
            f"{str(path)!r} header lacks {', '.join(missing)}; not a Litchi mission CSV (metric)"
        )
    col = {h: i for i, h in enumerate(head)}
    out: list[LitchiPoint] = []
    for n, r in enumerate(rows[1:], start=2):
        if not any(c.strip() for c in r):
            continue
        if len(r) != len(head):
            raise MissionError(
                f"{str(path)!r} line {n}: {len(r)} fields, the header has {len(head)}"
            )
        try:
            vals = {h: float(r[i]) for h, i in col.items()}
        except ValueError:
            raise MissionError(f"{str(path)!r} line {n} has a non-numeric field") from None
        acts = []
        for k in range(1, N_ACTIONS + 1):
            t = vals.get(f"actiontype{k}", -1.0)
            if t >= 0:
                acts.append((int(t), vals.get(f"actionparam{k}", 0.0)))
        out.append(
            LitchiPoint(
                vals["latitude"],
                vals["longitude"],
                vals["altitude(m)"],
                vals["heading(deg)"],
                vals["gimbalpitchangle"],
                acts,
                vals.get("speed(m/s)", 0.0),
            )
        )
    if not out:
        raise MissionError(f"{str(path)!r} holds a header but no waypoints")
    return out


def photo_count(points: list[LitchiPoint]) -> int:
    """Number of photos taken over ``points``."""
    return int(np.sum([len(p.photos) for p in points]))

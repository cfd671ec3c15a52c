"""Fly a written mission in the simulator (``gatsbi sim --fly-mission mission.plan``).

The mission's take-off, path and photo points (:func:`gatsbi_cli.mission.reader.mission_points`)
are placed in the world frame through the simulator's home (the WGS84 of the take-off pose).
The drone climbs from home to the take-off point, flies through path points and stops at each
photo point (a trapezoid speed profile over the polyline between stops, the speed and the
acceleration of the flight-time model :class:`gatsbi_cli.mission.flight_time.FlightModel` with
``speed`` and ``climb_speed`` for climbs and descents, so that the report's estimate is this
simulator's rule), turns to the photo point's heading (MAVLink
param 4; unset: the travel direction) while it flies, hovers the point's hold time (param 1)
with the gimbal at the mission's pitch and takes the photo in the middle of the hover, returns
above home and lands. A ``duration`` cuts the flight short (photos after the cut are not
taken): a flight stopped early.
"""

from __future__ import annotations

import math
import os
from collections.abc import Callable, Iterable
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from gatsbi_cli.errors import SimError
from gatsbi_cli.geo import GeoHome
from gatsbi_cli.mission.flight_time import ACCEL_M_S2, FlightModel
from gatsbi_cli.sim.flight import (
    FlightConfig,
    Shots,
    Trajectory,
    _gauss_smooth,
)
from gatsbi_cli.sim.world import World

ACCEL = ACCEL_M_S2  # m/s^2
#: a mission point further than this from the home is refused (another site), metres
MAX_REACH_M = 5000.0
DT = 0.01  # s


@dataclass
class MissionRoute:
    """Points ``(W, 3)`` world frame, heading ``yaw (W,)`` rad ENU (NaN: travel direction),
    ``pitch (W,)`` deg (NaN: unchanged), ``hold (W,)`` s, ``photo (W,)`` bool."""

    points: NDArray[np.float64]
    yaw: NDArray[np.float64]
    pitch: NDArray[np.float64]
    hold: NDArray[np.float64]
    photo: NDArray[np.bool_]


def read_route(path: str | os.PathLike[str], geo: GeoHome) -> MissionRoute:
    """The mission file's points in the frame of ``geo``."""
    from gatsbi_cli.mission.reader import mission_points, points_to_map, read_mission

    mf = read_mission(path)
    pts = mission_points(mf)
    if not pts:
        raise SimError(f"--fly-mission {str(path)!r} has no waypoint to fly")
    xyz = points_to_map(pts, geo)
    far = float(np.linalg.norm(xyz[:, :2], axis=1).max())
    if far > MAX_REACH_M:
        raise SimError(
            f"--fly-mission {str(path)!r} reaches {far / 1000:.1f} km from the simulator's home "
            f"({geo.lat:.6f},{geo.lon:.6f}); was it planned for another site? give --home or --world"
        )
    photo = np.array([p.kind == "photo" for p in pts])
    hold = np.array([max(0.0, float(np.nan_to_num(mf.items[p.item_index].params[0]))) for p in pts])
    hold[~photo] = 0.0
    return MissionRoute(
        xyz,
        np.array([math.nan if p.yaw_enu is None else p.yaw_enu for p in pts]),
        np.array([math.nan if p.pitch_deg is None else p.pitch_deg for p in pts]),
        hold,
        photo,
    )


def _leg_times(length: float, v: float) -> NDArray[np.float64]:
    """Distances along a stop-to-stop leg of ``length`` sampled every ``DT`` (trapezoid)."""
    if length < 1e-6:
        return np.zeros(1)
    if length < v * v / ACCEL:
        v = math.sqrt(length * ACCEL)
    ta = v / ACCEL
    total = length / v + ta
    t = np.append(np.arange(0.0, total, DT), total)
    s = np.where(
        t < ta,
        0.5 * ACCEL * t**2,
        np.where(
            t > total - ta,
            length - 0.5 * ACCEL * (total - t) ** 2,
            0.5 * ACCEL * ta**2 + v * (t - ta),
        ),
    )
    return np.clip(s, 0.0, length)


def _turn(a: float, b: float, f: NDArray[np.float64]) -> NDArray[np.float64]:
    d = (b - a + math.pi) % (2 * math.pi) - math.pi
    return a + f * d


def mission_trajectory(route: MissionRoute, cfg: FlightConfig) -> tuple[Trajectory, Shots]:
    """The flown trajectory and the photos (times from take-off) of ``route``: through path
    points without stopping, stopping at each photo point (and the end)."""
    home = np.array([0.0, 0.0, cfg.rest_height])
    targets = [route.points[0] * [0, 0, 1] + home * [1, 1, 0], *route.points]
    yaw_t = [math.nan, *route.yaw]
    pitch_t = [math.nan, *route.pitch]
    hold = [0.0, *route.hold]
    photo = [True, *route.photo]  # stop above home before flying off
    if cfg.return_home:
        targets += [np.array([0.0, 0.0, route.points[-1][2]]), home]
        yaw_t += [math.nan, math.nan]
        pitch_t += [math.nan, math.nan]
        hold += [0.0, 0.0]
        photo += [True, True]
    photo[-1] = True
    model = FlightModel(cfg.speed, cfg.climb_speed, cfg.climb_speed, accel=ACCEL)
    ts: list[NDArray[np.float64]] = [np.zeros(1)]
    ps: list[NDArray[np.float64]] = [home[None, :]]
    ys: list[NDArray[np.float64]] = [np.zeros(1)]
    shots: list[tuple[float, NDArray[np.float64], float, float]] = []
    t, yaw, pitch = 0.0, 0.0, 0.0
    run: list[NDArray[np.float64]] = [home]
    for k, b in enumerate(targets):
        run.append(np.asarray(b, dtype=np.float64))
        if not photo[k]:
            continue  # a path point: flown through
        pts = np.array(run)
        run = [pts[-1]]
        d = np.diff(pts, axis=0)
        seg = np.linalg.norm(d, axis=1)
        cum = np.concatenate([[0.0], np.cumsum(seg)])
        length = float(cum[-1])
        up, down = float(np.maximum(d[:, 2], 0.0).sum()), float(np.maximum(-d[:, 2], 0.0).sum())
        s = _leg_times(length, model.run_speed(length, up, down))
        f = s / length if length > 0 else np.ones_like(s)
        goal = yaw_t[k]
        if not math.isfinite(goal):
            last = d[-1] if len(d) else np.zeros(3)
            goal = math.atan2(last[1], last[0]) if math.hypot(last[0], last[1]) > 0.5 else yaw
        n = len(s)
        ts.append(t + DT * np.arange(1, n + 1, dtype=np.float64))
        ps.append(np.column_stack([np.interp(s, cum, pts[:, i]) for i in range(3)]))
        ys.append(_turn(yaw, goal, f))
        t += DT * n
        yaw = float(ys[-1][-1])
        pitch = pitch_t[k] if math.isfinite(pitch_t[k]) else pitch
        m = max(1, int(round(hold[k] / DT))) if (hold[k] > 0 or route_photo(k, route)) else 0
        if m:
            ts.append(t + DT * np.arange(1, m + 1, dtype=np.float64))
            ps.append(np.repeat(pts[-1][None, :], m, axis=0))
            ys.append(np.full(m, yaw))
            if route_photo(k, route):
                shots.append((t + 0.5 * DT * m, pts[-1].copy(), yaw, pitch))
            t += DT * m
    return _trajectory(ts, ps, ys, route, cfg, shots)


def route_photo(k: int, route: MissionRoute) -> bool:
    """Whether target ``k`` of :func:`mission_trajectory` (0 = above home) is a photo point."""
    return 1 <= k <= len(route.photo) and bool(route.photo[k - 1])


def _trajectory(
    ts: list[NDArray[np.float64]],
    ps: list[NDArray[np.float64]],
    ys: list[NDArray[np.float64]],
    route: MissionRoute,
    cfg: FlightConfig,
    shots: list[tuple[float, NDArray[np.float64], float, float]],
) -> tuple[Trajectory, Shots]:
    t = np.concatenate(ts)
    p = np.vstack(ps)
    yaw = np.unwrap(np.concatenate(ys))
    if cfg.duration is not None:
        keep = t <= cfg.duration
        t, p, yaw = t[keep], p[keep], yaw[keep]
        shots = [s for s in shots if s[0] <= cfg.duration]
    if len(t) < 2:
        raise SimError(f"--duration {cfg.duration!r} s leaves no flight")
    vel = np.gradient(p, DT, axis=0)
    acc = _gauss_smooth(np.gradient(_gauss_smooth(vel, 0.3 / DT), DT, axis=0), 0.3 / DT)
    acc[:, 2] = 0.0
    acc = np.clip(acc, -5.0, 5.0)
    heights = (float(route.points[0][2]),)
    sh = Shots(
        np.array([s[0] for s in shots], dtype=np.float64),
        np.array([s[1] for s in shots], dtype=np.float64).reshape(-1, 3),
        np.array([s[2] for s in shots], dtype=np.float64),
        np.array([s[3] for s in shots], dtype=np.float64),
    )
    return Trajectory(t, p, yaw, acc, heights), sh


def fly_mission_to_log(
    mission: str | os.PathLike[str],
    out: str | os.PathLike[str],
    world: World,
    cfg: FlightConfig,
    fmt: str | None = None,
    bridge_topic: bool = False,
    compression: str = "auto",
    progress: Callable[[list[int], int], Iterable[int]] | None = None,
) -> dict[str, object]:
    """Fly ``mission`` in ``world`` (a :class:`~gatsbi_cli.sim.world.World`) with the sensors of
    ``cfg`` and write the log with its photo events to ``out``; returns the write summary."""
    from gatsbi_cli.sim.flight import fly
    from gatsbi_cli.sim.rosio import resolve_output, write_log

    resolve_output(out, fmt, compression)
    cfg.validate()
    geo = GeoHome(*cfg.home, p_map=(0.0, 0.0, cfg.rest_height), source="sim")
    route = read_route(mission, geo)
    traj, shots = mission_trajectory(route, cfg)
    flight = fly(world, traj, cfg, progress, shots)
    summary = write_log(flight, out, fmt=fmt, bridge_topic=bridge_topic, compression=compression)
    summary["mission"] = str(mission)
    summary["photo_points"] = int(route.photo.sum())
    return summary


__all__ = ["MissionRoute", "fly_mission_to_log", "mission_trajectory", "read_route"]

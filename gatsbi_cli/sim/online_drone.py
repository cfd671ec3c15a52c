"""The simulated drone of the online loop: trajectory samples with bounded acceleration and slew
rates (:class:`Drone`), flying a planner's leg, backing off along the flown path, going home."""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np
from numpy.typing import NDArray

from gatsbi_cli.errors import PlanError, RouteError
from gatsbi_cli.sim.legs import Leg, point_route, route_to_leg
from gatsbi_cli.sim.online_types import (
    CORNER_DEG,
    DT,
    MAX_BACKTRACKS,
    OnlineConfig,
    PassedPoint,
    Photo,
    wrap_angle,
)
from gatsbi_cli.sitemap import SiteMap


class Drone:
    """Accumulates trajectory samples (t, p, yaw, pitch) with bounded acceleration and slew rates."""

    def __init__(self, cfg: OnlineConfig, p0: NDArray[np.float64], yaw0: float = 0.0) -> None:
        self.cfg = cfg
        self.t = [0.0]
        self.p = [np.asarray(p0, dtype=np.float64).copy()]
        self.yaw = [float(yaw0)]
        self.pitch = [0.0]
        self._yr = math.radians(cfg.yaw_rate_deg) * DT
        self._gr = cfg.gimbal_rate_deg * DT

    @property
    def now(self) -> float:
        return self.t[-1]

    @property
    def pos(self) -> NDArray[np.float64]:
        return self.p[-1]

    def _slew(self, yaw_goal: float | None, pitch_goal: float | None) -> tuple[float, float]:
        y, g = self.yaw[-1], self.pitch[-1]
        if yaw_goal is not None and math.isfinite(yaw_goal):
            y += float(np.clip(wrap_angle(yaw_goal - y), -self._yr, self._yr))
        if pitch_goal is not None and math.isfinite(pitch_goal):
            g += float(np.clip(pitch_goal - g, -self._gr, self._gr))
        return y, g

    def _push(self, p: NDArray[np.float64], yaw: float, pitch: float) -> None:
        self.t.append(self.t[-1] + DT)
        self.p.append(p)
        self.yaw.append(yaw)
        self.pitch.append(pitch)

    def run(
        self,
        pts: NDArray[np.float64],
        yaw_goal: float | None,
        pitch_goal: float | None,
        speed: float | None = None,
        face_travel: bool = False,
        on_sample: Callable[[], None] | None = None,
    ) -> None:
        """Fly the polyline ``pts (K, 3)`` (from the current position) with one stop at its end:
        speed ``min(v, sqrt(2 a s), sqrt(2 a (L - s)))``; yaw slews to ``yaw_goal`` (or to the travel
        direction with ``face_travel``), the gimbal to ``pitch_goal``."""
        v_max = speed or self.cfg.speed
        a = self.cfg.accel
        pts = np.vstack([self.pos[None, :], np.asarray(pts, dtype=np.float64).reshape(-1, 3)])
        seg = np.linalg.norm(np.diff(pts, axis=0), axis=1)
        cum = np.concatenate([[0.0], np.cumsum(seg)])
        total = float(cum[-1])
        if total < 1e-6:
            return
        s = 0.0
        v = 0.0
        while s < total - 1e-9:
            v = min(v_max, v + a * DT, math.sqrt(2 * a * max(total - s, 0.0)))
            v = max(v, 0.05)
            s = min(total, s + v * DT)
            i = min(int(np.searchsorted(cum, s, side="right")) - 1, len(seg) - 1)
            f = (s - cum[i]) / seg[i] if seg[i] > 0 else 1.0
            p = pts[i] + f * (pts[i + 1] - pts[i])
            goal = yaw_goal
            if face_travel:
                d = pts[i + 1] - pts[i]
                goal = math.atan2(d[1], d[0]) if math.hypot(d[0], d[1]) > 1e-6 else None
            y, g = self._slew(goal, pitch_goal)
            self._push(p, y, g)
            if on_sample is not None:
                on_sample()

    def turn_to(self, yaw_goal: float | None, pitch_goal: float | None) -> None:
        """Hover until yaw and gimbal are on target."""
        for _ in range(100000):
            y, g = self.yaw[-1], self.pitch[-1]
            dy = (
                abs(wrap_angle(yaw_goal - y))
                if yaw_goal is not None and math.isfinite(yaw_goal)
                else 0
            )
            dg = abs(pitch_goal - g) if pitch_goal is not None and math.isfinite(pitch_goal) else 0
            if dy < 1e-6 and dg < 1e-6:
                return
            y, g = self._slew(yaw_goal, pitch_goal)
            self._push(self.pos.copy(), y, g)

    def hover(self, seconds: float, yaw_rate: float = 0.0) -> None:
        for _ in range(int(round(seconds / DT))):
            self._push(self.pos.copy(), self.yaw[-1] + yaw_rate * DT, self.pitch[-1])

    def arrays(
        self,
    ) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:
        return (
            np.asarray(self.t),
            np.asarray(self.p).reshape(-1, 3),
            np.unwrap(np.asarray(self.yaw)),
            np.asarray(self.pitch),
        )


def acc_of(t: NDArray[np.float64], p: NDArray[np.float64]) -> NDArray[np.float64]:
    if len(t) < 3:
        return np.zeros_like(p)
    vel = np.gradient(p, t, axis=0)
    acc = np.gradient(vel, t, axis=0)
    acc[:, 2] = 0.0
    return np.clip(acc, -20.0, 20.0)


def corner_indices(pts: NDArray[np.float64], tol: float = 0.01) -> NDArray[np.int64]:
    """Indices of the vertices of the polyline ``pts (K, 3)`` that a straight-line replay needs:
    the ends and every point off the chord of its neighbours by more than ``tol`` metres
    (Douglas-Peucker), in order."""
    pts = np.asarray(pts, dtype=np.float64).reshape(-1, 3)
    n = len(pts)
    if n <= 2:
        return np.arange(n, dtype=np.int64)
    keep = np.zeros(n, dtype=bool)
    keep[0] = keep[-1] = True
    stack = [(0, n - 1)]
    while stack:
        a, b = stack.pop()
        if b - a < 2:
            continue
        d = pts[b] - pts[a]
        ln = float(np.linalg.norm(d))
        q = pts[a + 1 : b] - pts[a]
        if ln < 1e-12:
            off = np.linalg.norm(q, axis=1)
        else:
            off = np.linalg.norm(np.cross(q, d / ln), axis=1)
        k = int(np.argmax(off))
        if off[k] > tol:
            keep[a + 1 + k] = True
            stack += [(a, a + 1 + k), (a + 1 + k, b)]
    return np.flatnonzero(keep)


def record_run(
    drone: Drone,
    passed: list[PassedPoint],
    pts: NDArray[np.float64],
    i0: int,
    rnd: int | None = None,
) -> None:
    """Record the polyline ``pts (K, 3)`` the drone has just flown (its samples from ``i0`` on) in
    ``passed``: every corner before the end (see :func:`corner_indices`, from the position it
    started at), each as a ``path`` point at the time the drone was nearest it, so that straight
    lines between the passed points replay the flight within a centimetre; then the end, where
    the drone is now. Each entry carries the round ``rnd`` when given; the corners are marked
    ``bend`` (flown through without a stop: :func:`backtrack` goes back to stops only)."""
    p = np.asarray(drone.p[i0:]).reshape(-1, 3)
    t = np.asarray(drone.t[i0:])
    poly = np.vstack([p[:1], np.asarray(pts, dtype=np.float64).reshape(-1, 3)])
    marks: list[tuple[list[float], float, bool]] = []
    for k in corner_indices(poly)[1:-1]:
        j = int(np.argmin(np.linalg.norm(p - poly[k], axis=1)))
        marks.append((poly[k].tolist(), float(t[j]), True))
    marks.append((drone.pos.tolist(), drone.now, False))
    for pos, tk, bend in marks:
        e: PassedPoint = {"position": pos, "kind": "path", "t": tk}
        if bend:
            e["bend"] = True
        if rnd is not None:
            e["round"] = rnd
        passed.append(e)


def fly_leg(
    drone: Drone,
    leg: Leg,
    cfg: OnlineConfig,
    photos: list[Photo],
    passed: list[PassedPoint],
    rnd: int,
    t_limit: float,
) -> None:
    """Fly ``leg`` until its end or until ``t_limit`` is passed at a stop.

    GATSBI legs (photo kinds with a yaw) stop at every photo point, turn the camera onto the
    target, hold and shoot. Frontier legs (``leg.explore``, or no yaw) face the travel direction
    with the camera level and shoot every ``photo_interval`` seconds; at the end of an explorer's
    leg the drone turns to its yaw (the frontier it flew to), holds and shoots once.
    """
    frontier_mode = leg.explore or not any(
        k == "photo" and math.isfinite(y) for k, y in zip(leg.kinds, leg.yaw, strict=False)
    )
    next_shot = [drone.now + cfg.photo_interval]

    def shoot() -> None:
        if drone.now >= next_shot[0]:
            next_shot[0] += cfg.photo_interval
            photos.append(
                Photo(drone.now, drone.pos.copy(), drone.yaw[-1], drone.pitch[-1], None, rnd)
            )

    run: list[NDArray[np.float64]] = []
    for i in range(len(leg.points)):
        run.append(leg.points[i])
        is_photo = leg.kinds[i] == "photo" and not frontier_mode
        corner = False
        if i + 1 < len(leg.points):
            a = leg.points[i] - (leg.points[i - 1] if i > 0 else drone.pos)
            b = leg.points[i + 1] - leg.points[i]
            na, nb = np.linalg.norm(a), np.linalg.norm(b)
            if na > 1e-9 and nb > 1e-9:
                corner = bool(float(a @ b) / (na * nb) < math.cos(math.radians(CORNER_DEG)))
        last = i + 1 == len(leg.points)
        if not (is_photo or corner or last):
            continue
        nxt = next((j for j in range(i, len(leg.points)) if leg.kinds[j] == "photo"), None)
        yaw_goal = float(leg.yaw[nxt]) if (nxt is not None and not frontier_mode) else None
        pitch_goal = float(leg.pitch[nxt]) if (nxt is not None and not frontier_mode) else 0.0
        i0 = len(drone.p) - 1
        drone.run(
            np.array(run),
            yaw_goal,
            pitch_goal,
            face_travel=frontier_mode,
            on_sample=shoot if frontier_mode else None,
        )
        record_run(drone, passed, np.array(run), i0, rnd)
        run = []
        if leg.explore and last and math.isfinite(float(leg.yaw[i])):
            is_photo, yaw_goal, pitch_goal = True, float(leg.yaw[i]), 0.0  # face the frontier
        if is_photo:
            drone.turn_to(yaw_goal, pitch_goal)
            drone.hover(cfg.hold_s)
            tgt = leg.targets[i]
            photos.append(
                Photo(drone.now, drone.pos.copy(), drone.yaw[-1], drone.pitch[-1], tgt, rnd)
            )
            passed[-1].update(
                {"kind": "photo", "yaw": drone.yaw[-1], "pitch": drone.pitch[-1], "t": drone.now}
            )
        if drone.now >= t_limit:
            return


#: a backtrack goes back to a stop at least this far from the drone (metres)
BACKTRACK_MIN_M = 1.0


def backtrack(drone: Drone, passed: list[PassedPoint], t_before: float | None = None) -> float:
    """Fly back along the flown samples to the last stop (passed waypoint) before ``t_before``
    (default: now), the gimbal level; returns that stop's time.

    The drone must be where it was at ``t_before`` (it is after a backtrack that returned that
    time), so repeated backtracks walk further back along the original flight, through space the
    map held free when it was flown.
    """
    t = np.asarray(drone.t)
    p = np.asarray(drone.p).reshape(-1, 3)
    t_end = drone.now if t_before is None else t_before
    # stops at the drone's own spot (several photos from one position) are no way back
    here = drone.pos
    stops = [
        float(w.get("t", 0.0))
        for w in passed
        if not w.get("bend", False)
        and float(w.get("t", 0.0)) < t_end - 1e-6
        and float(np.linalg.norm(np.asarray(w["position"]) - here)) > BACKTRACK_MIN_M
    ]
    t_back = stops[-1] if stops else 0.0
    i = int(np.searchsorted(t, t_back))
    j = int(np.searchsorted(t, t_end, side="right"))
    path = np.vstack([p[i:j][::-1][::5], p[i][None, :]])
    i0 = len(drone.p) - 1
    drone.run(path, None, 0.0)
    record_run(drone, passed, path, i0)
    return t_back


def return_home(
    sm: SiteMap,
    drone: Drone,
    start: NDArray[np.float64],
    rest: NDArray[np.float64],
    cfg: OnlineConfig,
    passed: list[PassedPoint],
) -> str:
    """Route back to the start (the top of the take-off column, :func:`fly_to_start`), descend
    and land."""
    note = fly_to_start(sm, drone, start, cfg, passed)
    drone.turn_to(None, 0.0)
    # the mission's last waypoint is the top of the take-off column; the descent below it is
    # the mission's landing item, not a leg (a leg ending on the ground is no leg to score)
    passed.append({"position": drone.pos.tolist(), "kind": "land", "t": drone.now})
    target = np.array([drone.pos[0], drone.pos[1], rest[2]])
    if np.linalg.norm(drone.pos - target) > 0.05:
        drone.run(target[None, :], None, 0.0, speed=cfg.climb_speed)
    return note


def fly_to_start(
    sm: SiteMap,
    drone: Drone,
    start: NDArray[np.float64],
    cfg: OnlineConfig,
    passed: list[PassedPoint],
) -> str:
    """Route back to the start (the top of the take-off column) in ``sm``; returns a note on
    how ('' for a plain route).

    When no route leaves the drone's spot (the map changed around it), back off along the flown
    path to earlier stops (up to :data:`MAX_BACKTRACKS`) and route from there; only when that
    fails too, retrace the whole flown path (the box girder's first 60-minute run retraced 23
    minutes of flight because its last spot was 0.83 m from a voxel the map no longer held free).
    """
    note = ""
    t_back: float | None = None
    for attempt in range(MAX_BACKTRACKS + 1):
        if np.linalg.norm(drone.pos - start) <= 0.5 * cfg.res:
            break
        try:
            route = point_route(sm, drone.pos, start[None, :], cfg)
            leg = route_to_leg(route, upto_vertex=1)
            if not any(k == "photo" for k in leg.kinds):
                raise RouteError("the start is not reachable in the map")
            i0 = len(drone.p) - 1
            drone.run(leg.points, None, 0.0)
            record_run(drone, passed, leg.points, i0)
            if attempt:
                note = f"routed home after backing off {attempt} stop(s)"
            break
        except (RouteError, PlanError) as exc:
            if attempt < MAX_BACKTRACKS:
                t_back = backtrack(drone, passed, t_back)
                continue
            # retrace the flown path (the map held it free when it was flown) back to the start
            note = f"no route home ({str(exc)[:120]}); retraced the flown path"
            p = np.asarray(drone.p).reshape(-1, 3)
            k = int(np.flatnonzero(np.linalg.norm(p - start, axis=1) < 0.5 * cfg.res)[-1:].sum())
            path = np.vstack([p[k:][::-1][::5], start[None, :]])
            i0 = len(drone.p) - 1
            drone.run(path, None, 0.0)
            record_run(drone, passed, path, i0)
    return note

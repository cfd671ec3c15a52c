"""Survey trajectories around a bridge and the simulated flight (poses, GNSS fixes, LiDAR sweeps).

The drone takes off vertically from the map origin (the home point on the ground; base_link
rests ``rest_height`` above it), climbs,
flies ``laps`` stadium-shaped laps at ``standoff`` metres from the deck edge around the bridge at
each survey height (alternating direction), returns above home and lands. Its heading always
faces the nearest point of the bridge axis (smoothed), so the default vertically-spinning LiDAR
slices the bridge side as the drone moves along it. Attitude tilts with the horizontal
acceleration as a multirotor's does.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Iterable
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray

from gatsbi_cli.errors import SimError
from gatsbi_cli.geo import GeoHome
from gatsbi_cli.sim.lidar import LidarConfig, sweep
from gatsbi_cli.sim.world import World

GRAVITY = 9.81
DEFAULT_HOME = (38.9897, -76.9378, 40.0)


#: ``progress(iterable, length) -> iterable``: wraps the sweep indices for a progress bar
SweepProgress = Callable[[Iterable[int], int], Iterable[int]]


@dataclass(frozen=True)
class FlightConfig:
    """Flight and logging parameters (metres, seconds, m/s).

    ``heights``: survey heights above the home ground; ``None`` = two heights derived from the
    world (3 m below the deck top but at least 4 m, and 6 m above the bridge's highest point, so
    the downward rays of the upper laps map the free space above the deck). ``decimate``: keep
    one sweep in ``decimate`` (a 10 Hz sensor with ``decimate=5`` logs 2 clouds per second).
    ``duration``: cut the flight after this many seconds (``None`` = whole flight).
    ``rest_height``: height of base_link above the home ground when landed (take-off pose z).
    ``home``: WGS84 lat, lon, alt of the take-off pose ``(0, 0, rest_height)``, as an autopilot
    records its home at arming; the map origin (the ground under it) is ``rest_height`` lower.
    """

    speed: float = 3.0
    climb_speed: float = 1.5
    standoff: float = 10.0
    heights: tuple[float, ...] | None = None
    laps: int = 1
    duration: float | None = None
    return_home: bool = True
    decimate: int = 1
    pose_rate: float = 20.0
    fix_rate: float = 5.0
    motion_distortion: bool = True
    keep_misses: bool = False
    min_clearance: float = 2.0
    rest_height: float = 0.3
    seed: int = 0
    start_time: float = 1_700_000_000.0
    home: tuple[float, float, float] = DEFAULT_HOME
    lidar: LidarConfig = field(default_factory=LidarConfig)

    def validate(self) -> None:
        """Raise SimError naming the bad parameter and its accepted range."""
        checks = [
            ("--speed", self.speed, 0.2, 20.0, "m/s"),
            ("climb speed", self.climb_speed, 0.2, 10.0, "m/s"),
            ("--standoff", self.standoff, 1.0, 60.0, "m"),
            ("--pose-rate", self.pose_rate, 1.0, 400.0, "Hz"),
            ("--fix-rate", self.fix_rate, 0.1, 50.0, "Hz"),
            ("minimum clearance", self.min_clearance, 0.0, 20.0, "m"),
            ("rest height", self.rest_height, 0.0, 5.0, "m"),
        ]
        for name, val, lo, hi, unit in checks:
            if not (math.isfinite(val) and lo <= val <= hi):
                raise SimError(f"{name} {val!r} {unit} must be between {lo:g} and {hi:g}")
        if not (1 <= self.laps <= 20):
            raise SimError(f"--laps {self.laps!r} must be between 1 and 20")
        if not (1 <= self.decimate <= 100):
            raise SimError(
                f"--decimate {self.decimate!r} must be between 1 and 100 (keep one sweep in N)"
            )
        if self.duration is not None and not (
            math.isfinite(self.duration) and 0.5 <= self.duration <= 7200
        ):
            raise SimError(f"--duration {self.duration!r} s must be between 0.5 and 7200")
        bad_heights = self.heights is not None and (
            not self.heights
            or not all(math.isfinite(h) and 1.0 <= h <= 200.0 for h in self.heights)
        )
        if bad_heights:
            raise SimError(
                f"--height {self.heights!r} must be one or more heights between 1 and 200 m"
            )
        if not math.isfinite(self.start_time) or self.start_time < 0:
            raise SimError(
                f"start time {self.start_time!r} must be a non-negative number of seconds"
            )
        GeoHome(*self.home)
        self.lidar.validate()


@dataclass
class Trajectory:
    """Dense body trajectory: ``t (K,)`` s from take-off, ``p (K, 3)`` map, ``yaw (K,)`` rad
    (unwrapped, ENU), ``acc (K, 3)`` m/s^2 (smoothed, drives the tilt)."""

    t: NDArray[np.float64]
    p: NDArray[np.float64]
    yaw: NDArray[np.float64]
    acc: NDArray[np.float64]
    heights: tuple[float, ...]

    @property
    def duration(self) -> float:
        return float(self.t[-1])

    def at(self, ts: NDArray[np.float64]) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """Poses at times ``ts (N,)``: positions ``(N, 3)`` and rotations map<-base ``(N, 3, 3)``."""
        ts = np.clip(np.asarray(ts, dtype=np.float64), self.t[0], self.t[-1])
        p = np.column_stack([np.interp(ts, self.t, self.p[:, i]) for i in range(3)])
        yaw = np.interp(ts, self.t, self.yaw)
        acc = np.column_stack([np.interp(ts, self.t, self.acc[:, i]) for i in range(3)])
        return p, attitude(yaw, acc)


def attitude(yaw: NDArray[np.float64], acc: NDArray[np.float64]) -> NDArray[np.float64]:
    """Multirotor attitude ``(N, 3, 3)``: body z along thrust ``acc + g``, heading ``yaw``."""
    f = np.asarray(acc, dtype=np.float64).copy()
    f[:, 2] += GRAVITY
    zb = f / np.linalg.norm(f, axis=1, keepdims=True)
    xc = np.column_stack([np.cos(yaw), np.sin(yaw), np.zeros_like(yaw)])
    yb = np.cross(zb, xc)
    yb /= np.linalg.norm(yb, axis=1, keepdims=True)
    xb = np.cross(yb, zb)
    return np.stack([xb, yb, zb], axis=2)


def _gauss_smooth(x: NDArray[np.float64], sigma: float) -> NDArray[np.float64]:
    """Gaussian smoothing along axis 0 with edge padding; ``sigma`` in samples."""
    if sigma <= 0:
        return x
    r = int(math.ceil(3 * sigma))
    k = np.exp(-0.5 * (np.arange(-r, r + 1) / sigma) ** 2)
    k /= k.sum()
    pad = [(r, r)] + [(0, 0)] * (x.ndim - 1)
    xp = np.pad(x, pad, mode="edge")
    if x.ndim == 1:
        return np.convolve(xp, k, mode="valid")
    return np.column_stack([np.convolve(xp[:, i], k, mode="valid") for i in range(x.shape[1])])


def _densify(points: list[NDArray[np.float64]], step: float) -> NDArray[np.float64]:
    out = [points[0][None]]
    for a, b in zip(points[:-1], points[1:], strict=True):
        n = max(1, int(math.ceil(np.linalg.norm(b - a) / step)))
        s = np.arange(1, n + 1)[:, None] / n
        out.append(a + s * (b - a))
    return np.vstack(out)


def _stadium(
    a: NDArray[np.float64], b: NDArray[np.float64], radius: float, step: float
) -> NDArray[np.float64]:
    """Closed loop ``(M, 2)`` at distance ``radius`` from segment a-b, counter-clockwise, from a's right."""
    d = b - a
    length = float(np.linalg.norm(d))
    u = d / length if length > 0 else np.array([1.0, 0.0])
    n = np.array([-u[1], u[0]])
    base = math.atan2(n[1], n[0])
    pts: list[NDArray[np.float64]] = []
    m = max(2, int(math.ceil(length / step)))
    # right side a->b, arc around b, left side b->a, arc around a
    pts.extend(a - radius * n + (i / m) * d for i in range(m))
    k = max(8, int(math.ceil(math.pi * radius / step)))
    pts.extend(
        b
        + radius
        * np.array(
            [math.cos(base - math.pi + math.pi * i / k), math.sin(base - math.pi + math.pi * i / k)]
        )
        for i in range(k)
    )
    pts.extend(b + radius * n - (i / m) * d for i in range(m))
    pts.extend(
        a + radius * np.array([math.cos(base + math.pi * i / k), math.sin(base + math.pi * i / k)])
        for i in range(k)
    )
    return np.array(pts)


def survey_heights(world: World, cfg: FlightConfig) -> tuple[float, ...]:
    """The survey heights: ``cfg.heights`` or (deck top - 3 but >= 4, highest point + 6)."""
    if cfg.heights is not None:
        return tuple(float(h) for h in cfg.heights)
    deck = float(world.meta.get("deck_height", 8.0))
    top = float(world.meta.get("top", deck + 1.0))
    return (max(4.0, deck - 3.0), max(deck + 6.0, top + 6.0))


def nearest_on_axis(world: World, xy: NDArray[np.float64]) -> NDArray[np.float64]:
    """Nearest points ``(N, 2)`` of the bridge axis segment to ``xy (N, 2)``."""
    axis = np.asarray(world.meta["axis"], dtype=np.float64)
    a, b = axis[0], axis[1]
    d = b - a
    s = np.clip(((xy - a) @ d) / max(float(d @ d), 1e-12), 0.0, 1.0)
    return a + s[:, None] * d


def build_trajectory(world: World, cfg: FlightConfig) -> Trajectory:
    """Take-off at the origin, ``laps`` stadium laps per survey height, return and land."""
    if "axis" not in world.meta:
        raise SimError(
            "world has no bridge axis in its meta (not made by make_world?); cannot plan a survey"
        )
    axis = np.asarray(world.meta["axis"], dtype=np.float64)
    half_width = float(world.meta.get("half_width", 5.0))
    radius = half_width + cfg.standoff
    heights = survey_heights(world, cfg)
    step = 0.2
    loop = _stadium(axis[0], axis[1], radius, step)
    home = np.array([0.0, 0.0, cfg.rest_height])
    start = int(np.argmin(np.linalg.norm(loop - home[:2], axis=1)))
    loop = np.roll(loop, -start, axis=0)
    waypoints: list[NDArray[np.float64]] = [home, np.array([0.0, 0.0, heights[0]])]
    for i, h in enumerate(heights):
        ring = loop if i % 2 == 0 else np.vstack([loop[:1], loop[:0:-1]])
        lap = np.column_stack([ring, np.full(len(ring), h)])
        waypoints.append(lap[0])
        for _ in range(cfg.laps):
            waypoints.extend(lap[1:])
            waypoints.append(lap[0])
    if cfg.return_home:
        waypoints.append(np.array([0.0, 0.0, heights[-1]]))
        waypoints.append(home)
    path = _densify(waypoints, step)
    # round the corners (climb -> level, joins between laps) without moving the end points much
    smooth = _gauss_smooth(path, sigma=1.5 / step)
    smooth[0], smooth[-1] = path[0], path[-1]
    seg = np.linalg.norm(np.diff(smooth, axis=0), axis=1)
    s = np.concatenate([[0.0], np.cumsum(seg)])
    total = float(s[-1])
    vert = np.abs(np.diff(smooth[:, 2])) / np.maximum(seg, 1e-9)
    v_seg = cfg.speed + (cfg.climb_speed - cfg.speed) * vert
    v_seg = _gauss_smooth(v_seg, sigma=2.0 / step)
    accel = 1.0
    s_mid = 0.5 * (s[:-1] + s[1:])
    v_seg = np.minimum(v_seg, np.sqrt(2 * accel * s_mid + 0.04))
    v_seg = np.minimum(v_seg, np.sqrt(2 * accel * (total - s_mid) + 0.04))
    t_path = np.concatenate([[0.0], np.cumsum(seg / v_seg)])
    dt = 0.01
    t = np.arange(0.0, t_path[-1], dt)
    if cfg.duration is not None:
        t = t[t <= cfg.duration]
    p = np.column_stack([np.interp(t, t_path, smooth[:, i]) for i in range(3)])
    target = nearest_on_axis(world, p[:, :2])
    look = target - p[:, :2]
    yaw = np.unwrap(np.arctan2(look[:, 1], look[:, 0]))
    yaw = _gauss_smooth(yaw, sigma=1.0 / dt)
    vel = np.gradient(p, dt, axis=0)
    acc = _gauss_smooth(np.gradient(_gauss_smooth(vel, 0.3 / dt), dt, axis=0), 0.3 / dt)
    acc[:, 2] = 0.0  # vertical acceleration changes thrust, not attitude
    return Trajectory(t, p, yaw, acc, heights)


@dataclass
class SimScan:
    """One logged sweep. ``stamp``: sweep start (s, epoch). Per point: ``points_lidar (N, 3) float32``
    in the lidar frame at the point's own firing (NaN rows = drop-outs / no return),
    ``intensity float32``, ``ring uint16``, ``label uint8``, ``time float32`` (s after ``stamp``)."""

    stamp: float
    points_lidar: NDArray[np.float32]
    intensity: NDArray[np.float32]
    ring: NDArray[np.uint16]
    label: NDArray[np.uint8]
    time: NDArray[np.float32]

    def __len__(self) -> int:
        return len(self.points_lidar)


@dataclass
class Shots:
    """Photos taken in flight: ``t (P,)`` epoch s, ``p (P, 3)`` camera position (map), ``yaw (P,)``
    rad ENU, ``pitch (P,)`` deg (the mission's heading and gimbal pitch at each photo point)."""

    t: NDArray[np.float64]
    p: NDArray[np.float64]
    yaw: NDArray[np.float64]
    pitch: NDArray[np.float64]

    def quaternions(self) -> NDArray[np.float64]:
        """Camera orientations ``(P, 4)`` x, y, z, w: camera x forward, y left, z up, in ENU."""
        from scipy.spatial.transform import Rotation

        if len(self.t) == 0:
            return np.zeros((0, 4))
        ang = np.column_stack([self.yaw, -np.radians(self.pitch)])
        return np.asarray(Rotation.from_euler("ZY", ang).as_quat(), dtype=np.float64)


@dataclass
class Flight:
    """A simulated flight: sweeps plus the pose and GNSS streams.

    ``pose_t (P,)`` epoch s, ``pose_p (P, 3)`` map, ``pose_q (P, 4)`` x, y, z, w (map <- base_link);
    ``fix_t (F,)``, ``fix_lla (F, 3)``; ``T_base_lidar (4, 4)``.
    """

    scans: list[SimScan]
    pose_t: NDArray[np.float64]
    pose_p: NDArray[np.float64]
    pose_q: NDArray[np.float64]
    fix_t: NDArray[np.float64]
    fix_lla: NDArray[np.float64]
    T_base_lidar: NDArray[np.float64]
    home: GeoHome
    trajectory: Trajectory
    config: FlightConfig
    world_meta: dict[str, Any]
    min_clearance: float = math.inf
    shots: Shots | None = None

    def summary(self) -> dict[str, Any]:
        n = np.array([len(s) for s in self.scans])
        valid = sum(int(np.isfinite(s.points_lidar[:, 0]).sum()) for s in self.scans)
        bridge = sum(int((s.label == 1).sum()) for s in self.scans)
        return {
            "scans": len(self.scans),
            "points": int(n.sum()),
            "valid_points": valid,
            "bridge_points": bridge,
            "poses": len(self.pose_t),
            "fixes": len(self.fix_t),
            "duration_s": round(self.trajectory.duration, 3),
            "heights": list(self.trajectory.heights),
            "min_clearance_m": round(self.min_clearance, 2)
            if math.isfinite(self.min_clearance)
            else None,
            **({"photos": len(self.shots.t)} if self.shots is not None else {}),
        }


def matrix_to_quat(R: NDArray[np.float64]) -> NDArray[np.float64]:
    """Rotations ``(N, 3, 3)`` -> unit quaternions ``(N, 4)`` x, y, z, w with w >= 0."""
    from scipy.spatial.transform import Rotation

    q = Rotation.from_matrix(R).as_quat()
    q[q[:, 3] < 0] *= -1.0
    return np.asarray(q, dtype=np.float64)


def check_clearance(world: World, traj: Trajectory, min_clearance: float) -> float:
    """Smallest distance (m) from the airborne flight (2.5 m above take-off and up, except the climb
    and descent column above home) to the world;
    SimError when it is below ``min_clearance``."""
    near_home = np.linalg.norm(traj.p[:, :2] - traj.p[0, :2], axis=1) < 1.0
    airborne = (traj.p[:, 2] > traj.p[0, 2] + 2.5) & ~(
        near_home & (traj.p[:, 2] < min(traj.heights) - 0.5)
    )
    idx = np.flatnonzero(airborne)[::10]
    if len(idx) == 0:
        return math.inf
    dist = world.distance(traj.p[idx])
    worst = int(np.argmin(dist))
    if dist[worst] < min_clearance:
        x, y, z = traj.p[idx[worst]]
        raise SimError(
            f"the flight passes {dist[worst]:.2f} m from the world at t={traj.t[idx[worst]]:.1f} s "
            f"(x={x:.1f}, y={y:.1f}, z={z:.1f}); raise --standoff or change --height"
        )
    return float(dist[worst])


def simulate_flight(
    world: World, cfg: FlightConfig, progress: SweepProgress | None = None
) -> Flight:
    """Fly a survey around ``world`` and simulate every kept LiDAR sweep (seeded by ``cfg.seed``).

    Parameters
    ----------
    world : World
        The world to scan.
    cfg : FlightConfig
        Laps, heights, speeds, LiDAR model, rates, decimation, home.
    progress : callable, optional
        ``progress(iterable, length) -> iterable`` around the sweep loop (a progress bar).

    Returns
    -------
    Flight
        Poses, sweeps and fixes, ready for :func:`gatsbi_cli.sim.rosio.write_log`.

    Raises
    ------
    SimError
        Bad options, or a survey path that would pass closer to the world than allowed.
    """
    cfg.validate()
    traj = build_trajectory(world, cfg)
    return fly(world, traj, cfg, progress)


def fly(
    world: World,
    traj: Trajectory,
    cfg: FlightConfig,
    progress: Callable[[list[int], int], Iterable[int]] | None = None,
    shots: Shots | None = None,
) -> Flight:
    """The LiDAR sweeps, poses and fixes of ``traj`` flown in ``world`` (a survey or a mission;
    ``shots``: its photos, times in seconds from take-off)."""
    clearance = check_clearance(world, traj, cfg.min_clearance)
    rng = np.random.default_rng(cfg.seed)
    lid = cfg.lidar
    period = 1.0 / lid.rate_hz
    n_sweeps = int(math.floor(traj.duration / period + 1e-9))
    kept = list(range(0, n_sweeps, cfg.decimate))
    C = lid.columns
    col_dt = period / C
    scans: list[SimScan] = []
    iterable: Iterable[int] = kept if progress is None else progress(kept, len(kept))
    for k in iterable:
        t0 = k * period
        times = t0 + np.arange(C) * col_dt if cfg.motion_distortion else np.full(C, t0)
        p_b, R_mb = traj.at(np.asarray(times, dtype=np.float64))
        sw = sweep(world, lid, p_b, R_mb, rng)
        keep = np.ones(len(sw.hit), dtype=bool) if cfg.keep_misses else sw.hit
        scans.append(
            SimScan(
                stamp=cfg.start_time + t0,
                points_lidar=sw.points_lidar[keep].astype(np.float32),
                intensity=sw.intensity[keep],
                ring=sw.ring[keep],
                label=sw.label[keep],
                time=sw.time[keep]
                if cfg.motion_distortion
                else np.zeros(int(keep.sum()), np.float32),
            )
        )
    T_bl = lid.T_base_lidar()
    pose_t = np.arange(0.0, traj.duration + 1e-9, 1.0 / cfg.pose_rate)
    pose_p, pose_R = traj.at(pose_t)
    fix_t = np.arange(0.0, traj.duration + 1e-9, 1.0 / cfg.fix_rate)
    # --home is where the vehicle stands when armed (PX4/ArduPilot "home"): the take-off pose
    home = GeoHome(*cfg.home, p_map=(0.0, 0.0, cfg.rest_height), source="sim")
    fix_p, _ = traj.at(fix_t)
    fix_lla = home.map_to_geodetic(fix_p)
    if shots is not None:
        shots = Shots(shots.t + cfg.start_time, shots.p, shots.yaw, shots.pitch)
    return Flight(
        scans=scans,
        pose_t=pose_t + cfg.start_time,
        pose_p=pose_p,
        pose_q=matrix_to_quat(pose_R),
        fix_t=fix_t + cfg.start_time,
        fix_lla=fix_lla,
        T_base_lidar=T_bl,
        home=home,
        trajectory=traj,
        config=cfg,
        world_meta=dict(world.meta),
        min_clearance=clearance,
        shots=shots,
    )

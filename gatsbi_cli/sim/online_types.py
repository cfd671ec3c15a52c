"""Options, records and the result of the online loop (:func:`gatsbi_cli.sim.online.simulate_online`),
and the packed voxel-key helpers its modules share."""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, field
from typing import TYPE_CHECKING, TypedDict

import numpy as np
from numpy.typing import ArrayLike, NDArray

from gatsbi_cli.errors import GatsbiError, UsageError
from gatsbi_cli.geo import GeoHome
from gatsbi_cli.mission.coverage import CameraModel
from gatsbi_cli.sim.lidar import LidarConfig

if TYPE_CHECKING:
    from gatsbi_cli.sim.flight import SimScan
    from gatsbi_cli.sitemap import SiteMap

PLANNERS = ("gatsbi", "frontier")
DEFAULT_HOME = (38.9897, -76.9378, 40.0)
DT = 0.05  # s between trajectory samples
CORNER_DEG = 15.0  # path corners sharper than this are flown with a stop
MAX_BACKTRACKS = 3
MISS_STRIDE = 2  # rays without return cleared to max range: one column in this many

#: A JSON object of a record (``to_json``) or of the summary.
Json = dict[str, object]


class PassedPoint(TypedDict, total=False):
    """A waypoint the drone passed: position, kind (takeoff | path | photo | land), flight time
    ``t`` (s), the round, for photos the yaw (rad ENU) and gimbal pitch (deg); ``bend``: a corner
    of the flown path passed without a stop (recorded so the waypoints replay the flight)."""

    position: list[float]
    kind: str
    t: float
    round: int
    yaw: float
    pitch: float
    bend: bool


@dataclass
class OnlineConfig:
    """Options of ``gatsbi simulate`` (metres, seconds, degrees).

    rpt: replanning time; budget_s: flight-time budget; speed/accel: cruise speed and the bound
    on acceleration; yaw_rate/gimbal_rate: slew rates; hold_s: hover at a photo point once yaw and
    gimbal are on target; res/max_range: the map; view_min/view_max/cone_deg/max_incidence/
    gimbal_pitch: the View model of the planner and of the photo bookkeeping (a photo inspects a
    face within ``max_incidence`` of its normal, the covering planner's rule); full_route: route
    the whole tour each round (default: only the horizon the round flies); warm_solve_budget: the
    trial-budget share of a warm solve; clearance: from occupied and unknown
    voxels (None: 1 m + res); decimate: cast and keep one LiDAR sweep in N; hover_turn_s: the
    on-the-spot turn at the start; photo_interval: seconds between the frontier explorer's photos;
    site_margin: the frontier explorer's site box around the bridge; min_start_clearance: the
    start's least distance from the true mesh.
    """

    planner: str = "gatsbi"
    rpt: float = 60.0
    speed: float = 3.0
    accel: float = 1.0
    climb_speed: float = 1.5
    yaw_rate_deg: float = 45.0
    gimbal_rate_deg: float = 60.0
    hold_s: float = 0.5
    budget_s: float = 3600.0
    start: tuple[float, float, float] | None = None
    seed: int = 0
    res: float = 0.5
    max_range: float = 40.0
    miss_range: float = 15.0
    view_min: float = 2.0
    view_max: float = 10.0
    cone_deg: float = 20.0
    max_incidence: float = 60.0
    gimbal_pitch: tuple[float, float] = (-90.0, 90.0)
    clearance: float | None = None
    decimate: int = 5
    hover_turn_s: float = 8.0
    photo_interval: float = 1.0
    site_margin: float = 10.0
    solve_mode: str = "fast"
    planner_time: float = 0.2
    max_candidates: int | None = None
    route_iterations: int = 6
    full_route: bool = False
    warm_solve_budget: float = 0.25
    #: a safety net only (None: one round per 3 s of the flight budget, at least 200); a
    #: frontier round flies to one near goal, often for a few seconds
    max_rounds: int | None = None
    min_start_clearance: float = 1.0
    home: tuple[float, float, float] = DEFAULT_HOME
    start_time: float = 1_700_000_000.0
    lidar: LidarConfig = field(default_factory=lambda: LidarConfig(azimuth_step_deg=1.2))
    camera: CameraModel = field(default_factory=CameraModel)

    def __post_init__(self) -> None:
        self.check()

    @property
    def round_cap(self) -> int:
        """The most rounds a flight may take (:attr:`max_rounds`, or one per 3 s of budget)."""
        if self.max_rounds is not None:
            return self.max_rounds
        return max(200, math.ceil(self.budget_s / 3.0))

    def check(self) -> None:
        """Raise :class:`UsageError` naming the bad option."""
        if self.planner not in PLANNERS:
            raise UsageError(f"--planner {self.planner!r} must be one of {', '.join(PLANNERS)}")
        ranges = [
            ("--rpt", self.rpt, 1.0, 3600.0),
            ("--speed", self.speed, 0.2, 20.0),
            ("acceleration", self.accel, 0.1, 20.0),
            ("climb speed", self.climb_speed, 0.2, 10.0),
            ("yaw rate", self.yaw_rate_deg, 1.0, 720.0),
            ("gimbal rate", self.gimbal_rate_deg, 1.0, 720.0),
            ("hold", self.hold_s, 0.0, 60.0),
            ("--budget-min", self.budget_s / 60.0, 0.0, 600.0),
            ("--res", self.res, 0.05, 5.0),
            ("max range", self.max_range, 1.0, 1000.0),
            ("photo interval", self.photo_interval, 0.1, 60.0),
            ("site margin", self.site_margin, 0.0, 200.0),
            ("hover turn", self.hover_turn_s, 0.5, 120.0),
        ]
        for name, v, lo, hi in ranges:
            if not (isinstance(v, (int, float)) and math.isfinite(v) and lo <= v <= hi):
                raise UsageError(f"{name} {v!r} must be between {lo:g} and {hi:g}")
        if not (0 <= self.view_min < self.view_max):
            raise UsageError(f"--view {self.view_min!r}:{self.view_max!r}: need 0 <= MIN < MAX")
        if not (0.0 < self.max_incidence < 90.0):
            raise UsageError(f"--max-incidence {self.max_incidence!r} must be in (0, 90) degrees")
        if not (0.0 <= self.cone_deg < 90.0):
            raise UsageError(f"--cone {self.cone_deg!r} must be in [0, 90) degrees")
        if self.clearance is not None and not (
            math.isfinite(self.clearance) and self.clearance >= 0
        ):
            raise UsageError(f"--clearance {self.clearance!r} must be >= 0 metres")
        if not (isinstance(self.decimate, int) and 1 <= self.decimate <= 100):
            raise UsageError(f"--decimate {self.decimate!r} must be an integer 1..100")
        if self.max_rounds is not None and not (
            isinstance(self.max_rounds, int) and self.max_rounds >= 1
        ):
            raise UsageError(f"max rounds {self.max_rounds!r} must be an integer >= 1")
        if self.start is not None and (
            len(self.start) != 3 or not all(math.isfinite(float(v)) for v in self.start)
        ):
            raise UsageError(f"--start {self.start!r} must be x,y,z metres in the map frame")
        self.lidar.validate()
        try:
            self.camera.validate()
        except GatsbiError as exc:
            raise UsageError(str(exc)) from None

    @property
    def clearance_m(self) -> float:
        """Clearance kept from occupied and unknown voxels (1 m + one voxel unless set)."""
        from gatsbi_cli.clearance import default_clearance

        return default_clearance(self.res) if self.clearance is None else float(self.clearance)

    def to_json(self) -> Json:
        d = asdict(self)
        d["clearance_effective"] = self.clearance_m
        return d


@dataclass
class Photo:
    """One photo: ``t`` s from take-off, position ``(3,)``, yaw (rad ENU), gimbal pitch (deg), the
    plan vertex's target voxel centre (or None), the round, and how many voxels it inspected."""

    t: float
    position: NDArray[np.float64]
    yaw: float
    pitch: float
    target_voxel: NDArray[np.float64] | None
    round: int
    new_voxels: int = 0

    def to_json(self) -> Json:
        return {
            "t": round(self.t, 3),
            "position": [round(float(v), 4) for v in self.position],
            "yaw": round(self.yaw, 6),
            "pitch": round(self.pitch, 4),
            "target_voxel": None
            if self.target_voxel is None
            else [round(float(v), 4) for v in self.target_voxel],
            "round": self.round,
            "new_voxels": self.new_voxels,
        }


@dataclass
class RoundRecord:
    """What one round did and cost: wall seconds for the map update (inserting the round's sweeps
    into both grids, the snapshot, its segmentation and the photo bookkeeping), plan, solve and
    route; ``sim_s`` the simulator's own wall time (flight samples and LiDAR ray casting against
    the true mesh, which a real drone does not spend); flight seconds; ``unfree_samples``."""

    index: int
    t_start: float
    t_end: float = 0.0
    map_s: float = 0.0
    plan_s: float = 0.0
    solve_s: float = 0.0
    route_s: float = 0.0
    fly_s: float = 0.0
    sim_s: float = 0.0
    photos: int = 0
    new_inspected: int = 0
    inspected: int = 0
    remaining: int = 0
    inspectable_left: int = 0
    env_known: int = 0
    env_occupied: int = 0
    flown_m: float = 0.0
    replan_cpu_s: float = 0.0
    #: flown samples of the round (or of its back-off) in voxels its map did not hold free
    unfree_samples: int = 0
    note: str = ""

    @property
    def replan_s(self) -> float:
        """One replanning round: map update + plan + solve + route."""
        return self.map_s + self.plan_s + self.solve_s + self.route_s

    def to_json(self) -> Json:
        d = {k: (round(v, 3) if isinstance(v, float) else v) for k, v in asdict(self).items()}
        d["replan_s"] = round(self.replan_s, 3)
        return d


@dataclass
class OnlineResult:
    """The finished simulation: trajectory samples, scans, photos, rounds, scores."""

    config: OnlineConfig
    world_meta: dict[str, object]
    t: NDArray[np.float64]
    p: NDArray[np.float64]
    yaw: NDArray[np.float64]
    pitch: NDArray[np.float64]
    scans: list[SimScan]
    scan_origins: NDArray[np.float64]
    photos: list[Photo]
    rounds: list[RoundRecord]
    stop_reason: str
    home: GeoHome
    start: NDArray[np.float64]
    ground: NDArray[np.float64]
    sitemap: SiteMap
    inspected_keys: NDArray[np.int64]
    inspectable_keys: NDArray[np.int64]
    curve: list[dict[str, float]]
    passed: list[PassedPoint]
    min_true_clearance_m: float
    legs_below_1m: int
    map_unfree_samples: int
    wall_s: float
    inspected_round: NDArray[np.int64] = field(default_factory=lambda: np.zeros(0, np.int64))
    first_plan_bridge_keys: NDArray[np.int64] = field(
        default_factory=lambda: np.zeros((0, 3), np.int64)
    )
    scores: dict[str, float | int | str] = field(default_factory=dict)

    @property
    def flown_m(self) -> float:
        return float(np.linalg.norm(np.diff(self.p, axis=0), axis=1).sum()) if len(self.p) else 0.0

    @property
    def inspected_fraction(self) -> float:
        """|V_BI| / |inspectable| (the paper's metric, voxels)."""
        n = len(self.inspectable_keys)
        return (
            float(np.isin(pack_keys(self.inspectable_keys), pack_keys(self.inspected_keys)).sum())
            / n
            if n
            else 0.0
        )

    def summary(self) -> Json:
        return {
            "planner": self.config.planner,
            "world": self.world_meta.get("kind", "mesh"),
            "stop_reason": self.stop_reason,
            "rounds": len(self.rounds),
            "flight_s": round(float(self.t[-1]) if len(self.t) else 0.0, 2),
            "flown_m": round(self.flown_m, 2),
            "photos": len(self.photos),
            "inspected_voxels": int(len(self.inspected_keys)),
            "inspectable_voxels": int(len(self.inspectable_keys)),
            "inspected_fraction": round(self.inspected_fraction, 4),
            "env_voxels_known": int(self.curve[-1]["env_known"]) if self.curve else 0,
            "site_voxels_known": int(self.curve[-1].get("site_known", 0)) if self.curve else 0,
            "min_true_clearance_m": round(self.min_true_clearance_m, 3),
            "legs_below_1m": self.legs_below_1m,
            "map_unfree_samples": self.map_unfree_samples,
            "max_replan_s": round(max((r.replan_s for r in self.rounds), default=0.0), 3),
            "max_replan_cpu_s": round(max((r.replan_cpu_s for r in self.rounds), default=0.0), 3),
            "median_replan_s": round(
                float(np.median([r.replan_s for r in self.rounds])) if self.rounds else 0.0, 3
            ),
            "wall_s": round(self.wall_s, 2),
            **self.scores,
        }


def pack_keys(keys: ArrayLike) -> NDArray[np.int64]:
    """Voxel keys ``(N, 3)`` packed into one int64 each (21 bits per axis, offset 2**20)."""
    k = np.asarray(keys, dtype=np.int64).reshape(-1, 3) + (1 << 20)
    return (k[:, 0] << 42) | (k[:, 1] << 21) | k[:, 2]


def unpack_keys(codes: NDArray[np.int64]) -> NDArray[np.int64]:
    """The keys ``(N, 3)`` of :func:`pack_keys` codes."""
    c = np.asarray(codes, dtype=np.int64).reshape(-1)
    m = (1 << 21) - 1
    return np.column_stack([(c >> 42) & m, (c >> 21) & m, c & m]) - (1 << 20)


def wrap_angle(a: float) -> float:
    """``a`` (rad) wrapped into [-pi, pi)."""
    return float((a + math.pi) % (2 * math.pi) - math.pi)

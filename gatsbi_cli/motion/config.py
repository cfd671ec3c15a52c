"""Options of the route stage (:class:`RouteConfig`), validated on construction."""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass
from typing import Any

from gatsbi_cli.errors import UsageError

#: The planners of blocked legs, in the order they are tried, by ``--leg-planner`` value.
LEG_PLANNERS: dict[str, tuple[str, ...]] = {
    "grid": ("grid", "rrt"),
    "rrt+grid": ("rrt", "grid"),
    "rrt": ("rrt", "rrt4"),
}


@dataclass
class RouteConfig:
    """Options of ``gatsbi route`` (lengths in metres, times in seconds).

    Attributes
    ----------
    dd : float
        Discrepancy ratio: a leg whose planned length exceeds ``dd`` x its straight line
        updates the GTSP edge cost and triggers a re-solve.
    clearance : float or None
        Metres from occupied (and unknown) voxels; None = the plan's clearance, else 1 m + one
        voxel (:func:`gatsbi_cli.clearance.default_clearance`).
    planner_time : float
        RRT-Connect time per blocked leg (with ``leg_planner="rrt"`` a failed leg is retried
        once with 4x).
    leg_planner : str
        How a leg whose straight line is blocked is planned (:data:`LEG_PLANNERS`): ``grid``
        (default) searches the safe grid first (A*, complete on its graph, deterministic) and
        tries RRT-Connect only when it finds nothing; ``rrt+grid`` tries RRT-Connect first and
        the grid when it fails; ``rrt`` is the paper's RRT-Connect alone (retried once with 4x
        the time).
    seed : int
        OMPL and solver seed.
    unknown_is_obstacle : bool
        Unknown voxels count as obstacles.
    unknown_clearance : float or None
        Distance kept from unknown voxels (None = ``clearance``; 0 = only never enter one, the
        plan's own viewpoint rule).
    max_iterations : int
        Cap on re-solves of the lazy loop.
    min_alt, max_alt : float or None
        Heights above the altitude reference as in the plan (None = the plan's).
    solve_mode, solve_time : str, float or None
        Re-solve options of :func:`gatsbi_cli.gtsp.solve`.
    solve_budget : float
        Its ``budget_scale``: a re-solve starts from the current tour, so a small share of the
        trial budget suffices.
    margin : float
        How far beyond the plan's vertices legs may go.
    rrt_range : float or None
        RRT-Connect's extension length (None = 8 voxels; OMPL's own default of a fifth of the
        box diagonal makes long, costly motion checks and detours on large sites).
    """

    dd: float = 1.25
    clearance: float | None = None
    planner_time: float = 0.5
    leg_planner: str = "grid"
    seed: int = 1
    unknown_is_obstacle: bool = True
    unknown_clearance: float | None = None
    max_iterations: int = 20
    min_alt: float | None = None
    max_alt: float | None = None
    solve_mode: str = "fast"
    solve_time: float | None = None
    solve_budget: float = 0.005
    margin: float = 10.0
    rrt_range: float | None = None

    def __post_init__(self) -> None:
        self.check()

    def check(self) -> None:
        """Check every value.

        Raises
        ------
        UsageError
            A value is out of range (the message names the option and a valid example).
        """
        if not (isinstance(self.dd, (int, float)) and math.isfinite(self.dd) and self.dd >= 1.0):
            raise UsageError(f"--dd {self.dd!r} must be a ratio >= 1 (the paper uses 1.25)")
        if self.clearance is not None and not (
            math.isfinite(self.clearance) and self.clearance >= 0
        ):
            raise UsageError(f"--clearance {self.clearance!r} must be a distance >= 0 metres")
        if not (math.isfinite(self.planner_time) and self.planner_time > 0):
            raise UsageError(f"--planner-time {self.planner_time!r} must be > 0 seconds, e.g. 0.5")
        if self.leg_planner not in LEG_PLANNERS:
            raise UsageError(
                f"--leg-planner {self.leg_planner!r} must be one of {', '.join(LEG_PLANNERS)}"
            )
        if self.unknown_clearance is not None and not (
            math.isfinite(self.unknown_clearance) and self.unknown_clearance >= 0
        ):
            raise UsageError(
                f"--unknown-clearance {self.unknown_clearance!r} must be a distance >= 0 metres"
            )
        if not isinstance(self.seed, int) or self.seed < 0:
            raise UsageError(f"--seed {self.seed!r} must be an integer >= 0")
        if not isinstance(self.max_iterations, int) or self.max_iterations < 0:
            raise UsageError(f"max_iterations {self.max_iterations!r} must be an integer >= 0")
        if not (math.isfinite(self.solve_budget) and self.solve_budget > 0):
            raise UsageError(
                f"solve_budget {self.solve_budget!r} must be > 0 (1 = the mode's full budget)"
            )
        if self.rrt_range is not None and not (
            math.isfinite(self.rrt_range) and self.rrt_range > 0
        ):
            raise UsageError(f"rrt_range {self.rrt_range!r} must be > 0 metres")
        if not (math.isfinite(self.margin) and self.margin >= 0):
            raise UsageError(f"margin {self.margin!r} must be >= 0 metres")
        for name in ("min_alt", "max_alt"):
            v = getattr(self, name)
            if v is not None and not math.isfinite(v):
                raise UsageError(f"--{name.replace('_', '-')} {v!r} must be a finite number")
        if self.min_alt is not None and self.max_alt is not None and self.min_alt >= self.max_alt:
            raise UsageError(f"--min-alt {self.min_alt!r} must be below --max-alt {self.max_alt!r}")


def config_json(cfg: RouteConfig) -> dict[str, Any]:
    """The options as a JSON object (for ``params.json``)."""
    return asdict(cfg)

"""The solver's result type (kept apart from the compiled solver so importing it is cheap)."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any


@dataclass
class SolveResult:
    """A solved tour.

    cost: tour cost (int, instance units); tour: 0-based vertices, one per set, in visiting order;
    time_s: search wall time (excluding compilation); seed, mode: how it was made;
    stats: extra figures (trials, restarts, compile_s, jobs, interrupted, stopped_by).
    """

    cost: int
    tour: list[int]
    time_s: float
    seed: int
    mode: str
    stats: dict[str, Any] = field(default_factory=dict)

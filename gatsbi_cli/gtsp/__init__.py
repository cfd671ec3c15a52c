"""Generalized TSP: instances, GTSPLIB files, tour files and the solver.

The solver's compiled kernels (numba) load only when :func:`solve` is first called.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

from gatsbi_cli.gtsp.instance import FORBIDDEN, GtspInstance
from gatsbi_cli.gtsp.io import TourFile, read_gtsplib, read_tour, write_gtsplib, write_tour
from gatsbi_cli.gtsp.result import SolveResult

if TYPE_CHECKING:
    from collections.abc import Sequence


def solve(
    inst: GtspInstance,
    mode: str = "default",
    time_limit: float | None = None,
    seed: int = 1,
    jobs: int = 1,
    init_tour: Sequence[int] | None = None,
    **kwargs: Any,
) -> SolveResult:
    """Solve ``inst``; see :func:`gatsbi_cli.gtsp.solver.solve` (imported lazily)."""
    from gatsbi_cli.gtsp.solver import solve as _solve

    return _solve(
        inst, mode=mode, time_limit=time_limit, seed=seed, jobs=jobs, init_tour=init_tour, **kwargs
    )


__all__ = [
    "FORBIDDEN",
    "GtspInstance",
    "SolveResult",
    "TourFile",
    "read_gtsplib",
    "read_tour",
    "solve",
    "write_gtsplib",
    "write_tour",
]

"""Generalized TSP: instances, GTSPLIB files, tour files and the solver.

The solver's compiled kernels (numba) load only when :func:`solve` is first called.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

from gatsbi_cli.gtsp.instance import FORBIDDEN, GtspInstance
from gatsbi_cli.gtsp.io import TourFile, read_gtsplib, read_tour, write_gtsplib, write_tour
from gatsbi_cli.gtsp.result import SolveResult

if TYPE_CHECKING:
    from collections.abc import Callable, Sequence


def solve(
    inst: GtspInstance,
    mode: str = "default",
    time_limit: float | None = None,
    seed: int = 1,
    jobs: int = 1,
    init_tour: Sequence[int] | None = None,
    budget_scale: float = 1.0,
    progress: Callable[[int, int], None] | None = None,
) -> SolveResult:
    """Solve ``inst`` with the large-neighbourhood search (its kernels compile or load here).

    Parameters
    ----------
    inst : GtspInstance
        The instance; set 0 holds the start.
    mode : {"fast", "default", "slow"}
        The trial budget.
    time_limit : float, optional
        Seconds per search at most (None: the mode's budget only).
    seed : int
        Seed of the search; the same seed gives the same tour unless the time limit or Ctrl-C
        cut the search.
    jobs : int
        Independent searches in processes (seeds ``seed .. seed + jobs - 1``), the best kept;
        capped at the CPUs available.
    init_tour : sequence of int, optional
        A previous tour (0-based vertices, one per set) to start warm from.
    budget_scale : float
        Multiplies the mode's trial budget (a warm re-solve uses a share of it).
    progress : callable, optional
        ``progress(trials_done, trials_total)`` after every chunk of trials (``jobs=1`` only).

    Returns
    -------
    SolveResult
        The best tour (0-based, one vertex per set, from set 0), its cost and statistics.

    Raises
    ------
    UsageError
        A bad mode, time limit, job count or seed.
    InstanceError
        ``init_tour`` is not a tour of ``inst``.
    SolverError
        Every search process died.

    See Also
    --------
    gatsbi_cli.gtsp.solver.solve : the implementation, imported lazily.
    """
    from gatsbi_cli.gtsp.solver import solve as _solve

    return _solve(
        inst, mode=mode, time_limit=time_limit, seed=seed, jobs=jobs, init_tour=init_tour,
        budget_scale=budget_scale, progress=progress,
    )  # fmt: skip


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

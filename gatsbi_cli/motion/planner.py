"""RRT-Connect legs through OMPL (pip ``ompl`` 2.x, nanobind API): the only module importing ompl.

Every OMPL object of a leg (state space, space information, simple setup, planner, states,
paths) lives inside :func:`plan_leg` and is released before it returns, so nanobind has nothing
to report as "leaked" at interpreter exit. OMPL's console output is off unless asked for.

Determinism: OMPL seeds every random generator it creates from one global seed generator;
``ompl.util.RNG.setSeed`` re-seeds it. Each leg re-seeds with a value derived from the route
seed and the two vertex ids before it creates its planner, so a leg's path depends only on the
seed and the leg, not on which legs were planned before it.
"""

from __future__ import annotations

import contextlib
import gc
import math
import os
import sys
from collections.abc import Iterator
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from gatsbi_cli.motion.grid import CODE_CHECK, CODE_SAFE, SafeGrid

_OMPL_LOG: dict[str, int | None] = {"level": None}


def ompl_version() -> str:
    try:
        from importlib.metadata import version

        return version("ompl")
    except Exception:  # pragma: no cover - metadata missing
        return "unknown"


def configure_logging(verbose: int = 0) -> None:
    """OMPL messages off (``verbose <= 0``), warnings and info (1), debug (2+)."""
    import ompl.util as ou

    if verbose <= 0:
        ou.noOutputHandler()
        ou.setLogLevel(ou.LOG_NONE)
    else:
        ou.useOutputHandler(ou.OutputHandlerSTD())
        ou.setLogLevel(ou.LOG_INFO if verbose == 1 else ou.LOG_DEBUG)
    _OMPL_LOG["level"] = verbose


@contextlib.contextmanager
def _stdout_to_stderr(active: bool) -> Iterator[None]:
    """OMPL's console handler prints info lines on stdout: send them to stderr (fd level)."""
    if not active:
        yield
        return
    try:
        sys.stdout.flush()
        saved = os.dup(1)
    except (OSError, ValueError):  # pragma: no cover - no real stdout
        yield
        return
    try:
        os.dup2(2, 1)
        yield
    finally:
        os.dup2(saved, 1)
        os.close(saved)


def leg_seed(seed: int, a: int, b: int) -> int:
    """A positive 31-bit seed for the leg between vertices ``a`` and ``b`` (order-free)."""
    i, j = (a, b) if a <= b else (b, a)
    x = (int(seed) * 1_000_003 + i * 92_821 + j * 7_919 + 12_345) % 2_147_483_647
    return x or 1


class _Validity:
    """The state validity callback: a byte lookup in the safe grid, exact test near its edge."""

    def __init__(self, grid: SafeGrid, ends: NDArray[np.float64]) -> None:
        self.code = grid.code
        self.d2 = grid.d2.reshape(-1)
        self.ox, self.oy, self.oz = (float(v) for v in grid.origin)
        self.inv = 1.0 / grid.h
        self.h = grid.h
        nx, ny, nz = grid.shape
        self.nx, self.ny, self.nz = nx, ny, nz
        self.thr = grid.threshold
        self.ends: list[tuple[float, float, float]] = []
        self.set_ends(ends)
        self.calls = 0

    def set_ends(self, ends: NDArray[np.float64]) -> None:
        self.ends = [(float(e[0]), float(e[1]), float(e[2])) for e in ends]

    def __call__(self, s: Any) -> bool:
        self.calls += 1
        x = s[0]
        y = s[1]
        z = s[2]
        i = int((x - self.ox) * self.inv + 0.5)
        j = int((y - self.oy) * self.inv + 0.5)
        k = int((z - self.oz) * self.inv + 0.5)
        if 0 <= i < self.nx and 0 <= j < self.ny and 0 <= k < self.nz:
            f = (i * self.ny + j) * self.nz + k
            c = self.code[f]
            if c == CODE_SAFE:
                return True
            if c == CODE_CHECK:
                dx = x - (self.ox + i * self.h)
                dy = y - (self.oy + j * self.h)
                dz = z - (self.oz + k * self.h)
                if (
                    math.sqrt(self.d2[f]) * self.h - math.sqrt(dx * dx + dy * dy + dz * dz)
                    >= self.thr
                ):
                    return True
        # the leg's own end points were checked exactly by the caller
        for ex, ey, ez in self.ends:
            if abs(x - ex) < 1e-9 and abs(y - ey) < 1e-9 and abs(z - ez) < 1e-9:
                return True
        return False


_VALIDITY: dict[int, _Validity] = {}


def _validity_for(grid: SafeGrid) -> _Validity:
    v = _VALIDITY.get(id(grid))
    if v is None or v.code is not grid.code:
        _VALIDITY.clear()
        v = _VALIDITY[id(grid)] = _Validity(grid, np.zeros((0, 3)))
    return v


def release() -> None:
    """Drop cached callbacks and collect garbage so no OMPL object outlives the route stage."""
    _VALIDITY.clear()
    gc.collect()


@dataclass
class LegPlan:
    """An RRT-Connect result: ``points (P, 3)`` from start to goal (ends included), or None."""

    points: NDArray[np.float64] | None
    length: float
    time_s: float
    status: str
    validity_calls: int


def plan_leg(
    grid: SafeGrid,
    start: NDArray[np.floating[Any]],
    goal: NDArray[np.floating[Any]],
    time_limit: float,
    seed: int,
    simplify: bool = True,
) -> LegPlan:
    """Plan from ``start`` to ``goal`` (``(3,)``, both already known valid) in ``grid``'s bounds."""
    with _stdout_to_stderr((_OMPL_LOG["level"] or 0) > 0):
        return _plan_leg(grid, start, goal, time_limit, seed, simplify)


def _plan_leg(
    grid: SafeGrid,
    start: NDArray[np.floating[Any]],
    goal: NDArray[np.floating[Any]],
    time_limit: float,
    seed: int,
    simplify: bool,
) -> LegPlan:
    import time

    import ompl.base as ob
    import ompl.geometric as og
    import ompl.util as ou

    if _OMPL_LOG["level"] is None:
        configure_logging(0)
    t0 = time.perf_counter()
    a = np.asarray(start, dtype=np.float64).reshape(3)
    b = np.asarray(goal, dtype=np.float64).reshape(3)
    # re-seeding after the first use makes OMPL log an error; keep it off the console
    ou.noOutputHandler()
    ou.RNG.setSeed(int(seed))
    if (_OMPL_LOG["level"] or 0) > 0:
        ou.restorePreviousOutputHandler()
    validity = _validity_for(grid)
    validity.set_ends(np.stack([a, b]))
    validity.calls = 0
    points: NDArray[np.float64] | None = None
    length = math.inf
    status = "not run"
    space = ob.RealVectorStateSpace(3)
    bounds = ob.RealVectorBounds(3)
    for d in range(3):
        bounds.setLow(d, float(min(grid.lower[d], a[d], b[d])))
        bounds.setHigh(d, float(max(grid.upper[d], a[d], b[d])))
    space.setBounds(bounds)
    si = ob.SpaceInformation(space)
    si.setStateValidityChecker(validity)
    # motion checks every quarter voxel: the resolution is a fraction of the space's extent
    si.setStateValidityCheckingResolution(min(1.0, (grid.res / 4.0) / space.getMaximumExtent()))
    si.setup()
    ss = og.SimpleSetup(si)
    s0 = space.allocState()
    s1 = space.allocState()
    for d in range(3):
        s0[d] = float(a[d])
        s1[d] = float(b[d])
    ss.setStartAndGoalStates(s0, s1)
    planner = og.RRTConnect(si)
    ss.setPlanner(planner)
    try:
        solved = ss.solve(float(time_limit))
        status = str(solved)
        if ss.haveExactSolutionPath():
            path = ss.getSolutionPath()
            if simplify:
                ps = og.PathSimplifier(si)
                ps.simplifyMax(path)
                del ps
            states = path.getStates()
            points = np.array([[st[0], st[1], st[2]] for st in states], dtype=np.float64)
            del states
            del path
            points[0] = a
            points[-1] = b
            length = float(np.linalg.norm(np.diff(points, axis=0), axis=1).sum())
    finally:
        calls = validity.calls
        ss.clear()
        del planner, ss, s0, s1, si, bounds, space
    return LegPlan(points, length, time.perf_counter() - t0, status, calls)

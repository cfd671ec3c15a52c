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
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from gatsbi_cli.motion.grid import CODE_CHECK, CODE_SAFE, SafeGrid

_OMPL_LOG: dict[str, int | None] = {"level": None}
#: RRT-Connect's work budget: ``time_limit`` seconds buy this many planner iterations (a
#: deterministic budget, so the same seed gives the same path on a busy machine too) ...
ITERATIONS_PER_SECOND = 20_000
#: ... and a wall-clock cap of this many times ``time_limit`` guards against a stalled machine
#: (only then can the result depend on the machine's speed; ``LegPlan.wall_capped`` says so).
WALL_FACTOR = 10.0


def ompl_version() -> str:
    """The installed OMPL version string (written into route params)."""
    try:
        from importlib.metadata import version

        return version("ompl")
    except Exception:  # pragma: no cover - metadata missing
        return "unknown"


def configure_logging(verbose: int = 0) -> None:
    """OMPL messages off (``verbose <= 0``), info (1) or debug (2+) while legs are planned."""
    _OMPL_LOG["level"] = verbose


#: The console handler in use (kept referenced while OMPL may call it).
_HANDLER: list[Any] = []


def _output_on(ou: Any) -> None:
    level = _OMPL_LOG["level"] or 0
    if level <= 0:
        ou.noOutputHandler()
        ou.setLogLevel(ou.LOG_NONE)
        return
    if not _HANDLER:
        _HANDLER.append(ou.OutputHandlerSTD())
    ou.useOutputHandler(_HANDLER[0])
    ou.setLogLevel(ou.LOG_INFO if level == 1 else ou.LOG_DEBUG)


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


def make_validity(grid: SafeGrid, ends: NDArray[np.float64]) -> Callable[[Sequence[float]], bool]:
    """The state validity callback: a byte lookup in the safe grid, an exact bound near its
    edge (``CODE_CHECK`` nodes), and the leg's own end points (checked exactly by the caller)."""
    code = grid.code
    parts = [
        (d2.reshape(-1), float(thr)) for d2, thr in zip(grid.d2s, grid.thresholds, strict=True)
    ]
    ox, oy, oz = (float(v) for v in grid.origin)
    inv = 1.0 / grid.h
    h = grid.h
    nx, ny, nz = grid.shape
    e = [(float(p[0]), float(p[1]), float(p[2])) for p in ends]
    safe, check = CODE_SAFE, CODE_CHECK
    sqrt = math.sqrt

    def valid(s: Sequence[float]) -> bool:
        x, y, z = s[0:3]
        i = int((x - ox) * inv + 0.5)
        j = int((y - oy) * inv + 0.5)
        k = int((z - oz) * inv + 0.5)
        if 0 <= i < nx and 0 <= j < ny and 0 <= k < nz:
            f = (i * ny + j) * nz + k
            c = code[f]
            if c == safe:
                return True
            if c == check:
                dx = x - (ox + i * h)
                dy = y - (oy + j * h)
                dz = z - (oz + k * h)
                off = sqrt(dx * dx + dy * dy + dz * dz)
                for d2, thr in parts:
                    if sqrt(d2[f]) * h - off < thr:
                        break
                else:
                    return True
        for ex, ey, ez in e:
            if abs(x - ex) < 1e-9 and abs(y - ey) < 1e-9 and abs(z - ez) < 1e-9:
                return True
        return False

    return valid


def release() -> None:
    """Drop cached callbacks and collect garbage so no OMPL object outlives the route stage."""
    if _HANDLER:
        import ompl.util as ou

        ou.noOutputHandler()
        _HANDLER.clear()
    gc.collect()


@dataclass
class LegPlan:
    """An RRT-Connect result: ``points (P, 3)`` from start to goal (ends included), or None."""

    points: NDArray[np.float64] | None
    length: float
    time_s: float
    status: str
    iterations: int
    wall_capped: bool = False


def plan_leg(
    grid: SafeGrid,
    start: ArrayLike,
    goal: ArrayLike,
    time_limit: float,
    seed: int,
    simplify: bool = True,
    rrt_range: float | None = None,
) -> LegPlan:
    """Plan from ``start`` to ``goal`` (``(3,)``, both already known valid) in ``grid``'s bounds."""
    with _stdout_to_stderr((_OMPL_LOG["level"] or 0) > 0):
        a = np.asarray(start, dtype=np.float64)
        b = np.asarray(goal, dtype=np.float64)
        return _plan_leg(grid, a, b, time_limit, seed, simplify, rrt_range)


def _plan_leg(
    grid: SafeGrid,
    start: NDArray[np.floating[Any]],
    goal: NDArray[np.floating[Any]],
    time_limit: float,
    seed: int,
    simplify: bool,
    rrt_range: float | None,
) -> LegPlan:
    import time

    import ompl.base as ob
    import ompl.geometric as og
    import ompl.util as ou

    t0 = time.perf_counter()
    a = np.asarray(start, dtype=np.float64).reshape(3)
    b = np.asarray(goal, dtype=np.float64).reshape(3)
    # re-seeding after the first use makes OMPL log an error; keep it off the console
    ou.noOutputHandler()
    ou.RNG.setSeed(int(seed))
    _output_on(ou)
    validity = make_validity(grid, np.stack([a, b]))
    iterations = [0]
    max_iter = max(1, int(time_limit * ITERATIONS_PER_SECOND))
    deadline = time.perf_counter() + WALL_FACTOR * time_limit

    capped = [False]

    def stop() -> bool:
        iterations[0] += 1
        if iterations[0] > max_iter:
            return True
        if time.perf_counter() > deadline:
            capped[0] = True
            return True
        return False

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
    if rrt_range is not None:
        planner.setRange(float(rrt_range))
    ss.setPlanner(planner)
    try:
        ptc = ob.PlannerTerminationCondition(stop)
        solved = ss.solve(ptc)
        del ptc
        status = str(solved)
        if ss.haveExactSolutionPath():
            path = ss.getSolutionPath()
            if simplify:
                # OMPL's full simplification (shortcuts, B-spline smoothing) may leave a path
                # that "slightly touches an invalid region"; then keep the planner's own path
                # with only validity-preserving vertex reduction
                raw = og.PathGeometric(path)
                ps = og.PathSimplifier(si)
                ps.simplifyMax(path)
                if not path.check():
                    path = raw
                    ps.reduceVertices(path)
                    ps.collapseCloseVertices(path)
                del ps, raw
            states = path.getStates()
            points = np.array([[st[0], st[1], st[2]] for st in states], dtype=np.float64)
            del states
            del path
            points[0] = a
            points[-1] = b
            length = float(np.linalg.norm(np.diff(points, axis=0), axis=1).sum())
    finally:
        calls = iterations[0]
        ss.clear()
        del planner, ss, s0, s1, si, bounds, space, validity
        ou.noOutputHandler()
    return LegPlan(
        points, length, time.perf_counter() - t0, status, calls, capped[0] and points is None
    )

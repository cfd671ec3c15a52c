"""GTSP solver: adaptive large-neighbourhood search with simulated annealing (GLNS-class).

Each trial removes 1..0.3*m sets (worst / segment / distance removal), re-inserts them (random,
cheapest, nearest or farthest order, with or without noise, at positions near each set's nearest
sets), then runs a local search restricted to the ~10 nearest sets and to the sets whose
neighbours changed (vertex moves, or-opt of 1-3 sets in both orientations with vertex re-choice,
2-opt on symmetric instances), and the layered shortest path that re-chooses every set's vertex
for the fixed set order. Heuristic weights adapt to their success. A search is a sequence of
cold runs (fresh tours) each followed by warm runs (restarting from the best tour at a lower
temperature); in default mode above 150 sets, four cold runs of half the length instead of
two. Budgets are trial counts, so a given seed always yields the same tour; a time limit or
Ctrl-C only cuts the search short and returns the best tour so far. ``jobs`` runs independent
searches (seeds seed, seed+1, ...) in processes and keeps the best.
"""

from __future__ import annotations

import contextlib
import math
import os
import signal
import time
import warnings
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

import numpy as np

from gatsbi_cli.errors import SolverError, UsageError
from gatsbi_cli.gtsp.instance import FORBIDDEN, WEIGHT_CODES, GtspInstance
from gatsbi_cli.gtsp.neighbours import coordinate_neighbours
from gatsbi_cli.gtsp.result import SolveResult

#: Coordinate instances up to this many vertices get a dense int64 matrix (8 n^2 bytes).
DENSE_MAX = 4000
#: Neighbour sets per set for the restricted moves.
NEIGHBOURS = 10


@dataclass(frozen=True)
class ModeConfig:
    """Trial budgets of a mode: cold runs, warm runs after each cold one, trials per run."""

    cold_runs: int
    warm_runs: int
    trials_per_set: float
    min_trials: int
    max_trials: int
    t0_cold: float  # accept a worsening of this fraction of the cost with probability 1/2
    t0_warm: float
    t_end: float
    max_removal: float = 0.3
    local_search: bool = True
    removal_power: float = 2.0
    noise: float = 0.25
    #: instances with at most this many sets remove 1..WIDE_REMOVAL * m sets, the count uniform
    wide_removal_up_to: int = 0
    #: the budget for a cold search on more than ``large_above`` sets (None: this one for all)
    large: ModeConfig | None = None
    large_above: int = 150

    def removal(self, m: int) -> tuple[float, float]:
        """(largest share of the sets removed per trial, power of the removal-size law)."""
        return (WIDE_REMOVAL, 1.0) if m <= self.wide_removal_up_to else (
            self.max_removal, self.removal_power
        )  # fmt: skip

    def for_sets(self, m: int) -> ModeConfig:
        """The budget for a cold search on m sets: :attr:`large` above :attr:`large_above`."""
        return self.large if self.large is not None and m > self.large_above else self


#: The removal share of :attr:`ModeConfig.wide_removal_up_to`.
WIDE_REMOVAL = 0.4


#: default mode above 150 sets (trials per run capped at half the default's: the same in all)
_LARGE = ModeConfig(4, 1, 10.0, 2000, 3000, 0.01, 0.003, 0.00001)

MODES: dict[str, ModeConfig] = {
    "fast": ModeConfig(1, 1, 15.0, 400, 3000, 0.01, 0.003, 0.00002),
    # default, up to 150 sets: remove up to 40 % of the sets, the count uniform (GLNS's balance)
    # instead of up to 30 % skewed to small counts: 89pcb442 went from +0.383 % (seeds 1, 2, 3)
    # to optimal (seeds 1, 2, 3); above 150 sets it cost 1.8x the time for no gain on 217vm1084
    # above 150 sets: four cold runs of half the length, each with its warm run (the same trials
    # per search): more starting points; mean gap per search over seeds 1-12 (212u1060: 1-6)
    # 0.335 % on 157rat783, 0.107 % on 200dsj1000, 0.148 % on 217vm1084, 0.148 % on 212u1060,
    # against 0.360 %, 0.258 %, 0.201 %, 0.164 % (seeds 1-4) with two full-length cold runs
    "default": ModeConfig(
        2, 1, 20.0, 4000, 6000, 0.01, 0.003, 0.00001, wide_removal_up_to=150, large=_LARGE
    ),
    "slow": ModeConfig(4, 2, 80.0, 5000, 30000, 0.01, 0.003, 0.000005),
}

CHUNK = 64

_COMPILED: dict[str, float] = {}


def _kernels() -> Any:
    from gatsbi_cli.gtsp import _kernels

    return _kernels


@contextlib.contextmanager
def _quiet_numba() -> Iterator[None]:
    """Hide numba's pedantic IR warnings (emitted while compiling the inlined distance)."""
    from numba.core.errors import NumbaIRAssumptionWarning

    with warnings.catch_warnings():
        warnings.simplefilter("ignore", NumbaIRAssumptionWarning)
        yield


@dataclass
class Prepared:
    """Arrays the kernels need for one instance."""

    D: Any  # (n, n) int64 matrix, or the formula tuple (see _kernels)
    set_ptr: np.ndarray
    set_vert: np.ndarray
    nbr: np.ndarray
    sym: bool
    m: int
    n: int
    #: the instance's vertex id of each kernel vertex (None: the same ids). A dense matrix is
    #: renumbered so that every set's vertices are consecutive (its row reads share cache lines)
    perm: np.ndarray | None = None

    def to_kernel(self, vertices: np.ndarray) -> np.ndarray:
        """Instance vertex ids to the kernels' ids."""
        if self.perm is None:
            return vertices
        inv = np.empty(self.n, np.int64)
        inv[self.perm] = np.arange(self.n, dtype=np.int64)
        return inv[vertices]

    def to_instance(self, vertices: np.ndarray) -> np.ndarray:
        """The kernels' vertex ids to the instance's."""
        return vertices if self.perm is None else self.perm[vertices]

    @property
    def prob(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, bool]:
        """The instance tuple every kernel takes: (D, set_ptr, set_vert, nbr, sym)."""
        return (self.D, self.set_ptr, self.set_vert, self.nbr, self.sym)


def pack_coords(inst: GtspInstance) -> np.ndarray:
    """Packed (n + K + 1, 4) float64 array for :func:`_kernels.formula_dist`.

    Rows 0..n-1: x, y, z (0 for 2-D), override flag; rows n..n+K-1: i, j, cost, i*n+j sorted
    by key; last row: weight code, n, K, 0.
    """
    n = inst.n
    coords = inst.solver_coords()
    assert coords is not None
    items = sorted((a * n + b, a, b, c) for (a, b), c in inst.overrides.items())
    xw = np.zeros((n + len(items) + 1, 4), dtype=np.float64)
    xw[:n, : coords.shape[1]] = coords
    for r, (key, a, b, c) in enumerate(items):
        xw[n + r] = (a, b, c, key)
        xw[a, 3] = 1.0
    xw[-1] = (WEIGHT_CODES[inst.weight_type], n, len(items), 0)
    return xw


#: Dense matrices whose costs all fit are held as int32: half the memory traffic of int64 (the
#: kernels read every cost as int64, so sums are the same)
INT32_MAX = 2**31 - 1


def _fits_int32(costs: np.ndarray) -> bool:
    """Whether every cost is within +-INT32_MAX (no copy of the matrix)."""
    return not costs.size or (int(costs.max()) <= INT32_MAX and int(costs.min()) >= -INT32_MAX)


def _formula_bound(inst: GtspInstance) -> int:
    """An upper bound of every formula cost of a coordinate instance: its coordinates'
    bounding-box diagonal, rounded up, plus one (ATT: that over sqrt(10); GEO: half the earth's
    circumference in TSPLIB's kilometres)."""
    if inst.weight_type == "GEO":
        return int(6378.388 * math.pi) + 2
    c = inst.solver_coords()
    assert c is not None
    if not len(c):
        return 0
    diag = float(np.linalg.norm(c.max(axis=0) - c.min(axis=0)))
    if inst.weight_type == "ATT":
        diag /= math.sqrt(10.0)
    return math.ceil(diag) + 1


def matrix_kind(inst: GtspInstance, dense_max: int = DENSE_MAX) -> str:
    """Which compiled kernels an instance uses: "matrix" (dense int32), "matrix64" (dense, a
    cost that may not fit int32: an EXPLICIT cost or override beyond it, or coordinates whose
    bounding box is wider than about 2e9 units) or "formula" (coordinates above ``dense_max``
    vertices, on the fly). :func:`prepare` holds the matrix in the type it names."""
    if inst.matrix is None and inst.n > dense_max:
        return "formula"
    costs = [np.fromiter(inst.overrides.values(), np.int64, len(inst.overrides))]
    if inst.matrix is not None:
        costs.append(inst.matrix.ravel())
    elif _formula_bound(inst) > INT32_MAX:
        return "matrix64"
    return "matrix" if all(_fits_int32(c) for c in costs) else "matrix64"


def _distance_tuple(inst: GtspInstance, dense_max: int = DENSE_MAX) -> Any:
    """Dense int64 matrix (EXPLICIT, or coordinates up to dense_max vertices) or packed coords."""
    if inst.matrix is not None:
        mat = np.ascontiguousarray(inst.matrix, dtype=np.int64)
        if inst.overrides:
            mat = mat.copy()
            for (a, b), c in inst.overrides.items():
                mat[a, b] = c
        return mat
    xw = pack_coords(inst)
    if inst.n <= dense_max:
        return _kernels().dense_matrix(xw, inst.n)
    return xw


def prepare(inst: GtspInstance, dense_max: int = DENSE_MAX, kind: str | None = None) -> Prepared:
    """Distances, set arrays (CSR) and neighbour lists for the kernels.

    Coordinate instances with more than ``dense_max`` vertices compute distances on the fly.
    ``kind``: the instance's :func:`matrix_kind`, when the caller has it already.
    """
    set_ptr = np.zeros(inst.m + 1, dtype=np.int64)
    set_ptr[1:] = np.cumsum([s.size for s in inst.sets])
    set_vert = np.concatenate(inst.sets).astype(np.int64)
    D = _distance_tuple(inst, dense_max)
    perm = None
    if D.dtype == np.int64:
        # vertices renumbered set by set, in their order within the set (the search visits
        # them in the same order, so a seed gives the same tour), and int32 costs where they
        # fit: the same search with about a third less time on 1,000-vertex instances
        perm = set_vert
        D = np.ascontiguousarray(D[np.ix_(perm, perm)])
        if (kind or matrix_kind(inst, dense_max)) == "matrix":  # the kernels compiled for it
            D = D.astype(np.int32)
        set_vert = np.arange(inst.n, dtype=np.int64)
    K = NEIGHBOURS
    if inst.m <= 1:
        nbr = np.zeros((inst.m, 0), dtype=np.int64)
    elif D.dtype != np.float64:
        nbr = _kernels().set_neighbours_dense(D, set_ptr, set_vert, inst.m, K)
    else:
        nbr = coordinate_neighbours(inst, inst.set_of, K)
    return Prepared(
        D, set_ptr, set_vert, np.ascontiguousarray(nbr), bool(inst.symmetric), inst.m, inst.n,
        perm,
    )  # fmt: skip


def _work(p: Prepared) -> tuple[np.ndarray, ...]:
    m, n = p.m, p.n
    i64 = np.int64
    return (
        np.zeros(m, i64),  # seq
        np.zeros(m, i64),  # vsel
        np.zeros(m, i64),  # pos
        np.zeros(m, i64),  # nxt
        np.zeros(m, i64),  # prv
        np.zeros(m, np.bool_),  # in_tour
        np.zeros(m, np.bool_),  # is_rem
        np.zeros(m, i64),  # removed
        np.zeros(m, np.bool_),  # active
        np.zeros(m + 8, i64),  # stack
        np.zeros(m + 8, i64),  # tmp
        np.zeros(n, i64),  # dp
        np.zeros(n, i64),  # par
        np.zeros(m, np.float64),  # gains
    )


def ensure_compiled(kind: str = "matrix") -> float:
    """Compile (or load from numba's cache) the kernels for ``kind`` of distances; return seconds.

    kind: "matrix" (dense int32 matrix: every instance up to DENSE_MAX vertices whose costs
    fit), "matrix64" (a dense matrix with a cost beyond int32; compiled on first use) or
    "formula" (coordinates with on-the-fly distances, larger instances). Only the first call
    costs.
    """
    if kind in _COMPILED:
        return 0.0
    t = time.perf_counter()
    with _compile_lock(kind):
        _compile(kind)
    _COMPILED[kind] = time.perf_counter() - t
    return _COMPILED[kind]


@contextlib.contextmanager
def _compile_lock(kind: str) -> Iterator[None]:
    """Held while one process compiles (or loads) the solver kernels of ``kind``: a second
    process starting cold (``gatsbi warm-up``'s lanes, two commands at once) waits and then
    loads them from numba's cache instead of compiling them too. No lock where the cache
    folder cannot be written (numba then falls back to its own cache elsewhere)."""
    try:
        import fcntl

        from numba.core import config

        folder = Path(getattr(config, "CACHE_DIR", "") or Path(__file__).parent / "__pycache__")
        folder.mkdir(parents=True, exist_ok=True)
        fh = open(folder / f"gatsbi-solver-{kind}.lock", "a")  # noqa: SIM115 - held below
    except (ImportError, OSError):
        yield
        return
    try:
        fcntl.flock(fh, fcntl.LOCK_EX)
        yield
    finally:
        fh.close()  # releases the lock


def _compile(kind: str) -> None:
    rng = np.random.default_rng(0)
    xy = rng.uniform(0, 100, size=(12, 3))
    sets = [np.arange(k, 12, 4) for k in range(4)]
    if kind == "formula":
        insts = [GtspInstance("warmup", 12, sets, "EUC_3D", coords=xy)]
        dense_max = 0
    elif kind == "matrix64":
        mat = rng.integers(1, 50, (12, 12))
        mat[0, 1] = 2**40
        insts = [GtspInstance("warmup", 12, sets, "EXPLICIT", matrix=mat, symmetric=False)]
        dense_max = DENSE_MAX
    else:
        mat = rng.integers(1, 50, (12, 12))
        insts = [
            GtspInstance("warmup", 12, sets, "EUC_2D", coords=xy[:, :2]),
            GtspInstance("warmup", 12, sets, "EXPLICIT", matrix=mat, symmetric=False),
        ]
        dense_max = DENSE_MAX
    with _quiet_numba():
        for inst in insts:
            p = prepare(inst, dense_max)
            for init in (None, [int(s[0]) for s in sets]):
                _search(p, MODES["fast"], 1, None, init, max_trials=70)


def _scale(p: Prepared, seq: np.ndarray, vsel: np.ndarray) -> float:
    """Cost scale for the temperature: the tour's cost without forbidden edges."""
    c = _kernels().edge_costs(p.D, seq, vsel)
    return max(float(c[c < FORBIDDEN].sum()), 1.0)


def _rng_state(seed: int) -> np.ndarray:
    """The (1,) uint64 xorshift state for ``seed``."""
    st = np.array(
        # modulo 2**64: the same state as before for every seed below 2**31, no overflow above
        [np.uint64(0x9E3779B97F4A7C15) ^ np.uint64((seed * 2654435761 + 1) % 2**64)],
        dtype=np.uint64,
    )
    if st[0] == 0:
        st[0] = np.uint64(88172645463325252)
    return st


def _trials_per_run(cfg: ModeConfig, m: int, budget_scale: float, max_trials: int | None) -> int:
    """Trials of one annealing run: the mode's budget for m sets, scaled, or ``max_trials``."""
    trials = int(min(cfg.max_trials, max(cfg.min_trials, cfg.trials_per_set * m)) * budget_scale)
    return max(trials, 4) if max_trials is None else max_trials


def _start_tour(
    p: Prepared, init: Sequence[int], work: tuple[np.ndarray, ...]
) -> tuple[np.ndarray, np.ndarray, int]:
    """The polished warm-start tour ``init`` (0-based vertices, one per set)."""
    m = p.m
    vsel0 = np.zeros(m, np.int64)
    seq0 = np.zeros(m, np.int64)
    so = np.empty(p.n, np.int64)
    for s_ in range(m):
        so[p.set_vert[p.set_ptr[s_] : p.set_ptr[s_ + 1]]] = s_
    for q, v in enumerate(p.to_kernel(np.asarray(init, np.int64)).tolist()):
        seq0[q] = so[v]
        vsel0[so[v]] = v
    seq, vsel, cost = _kernels().polish(p.prob, seq0, vsel0, work)
    return seq, vsel, int(cost)


@dataclass
class _Run:
    """What one search carries between its annealing runs."""

    p: Prepared
    cfg: ModeConfig
    st: np.ndarray  # random state
    work: tuple[np.ndarray, ...]
    trials: int  # per annealing run
    total_trials: int
    deadline: float | None
    progress: Callable[[int, int], None] | None
    stats: dict[str, Any]
    wrem: np.ndarray
    wins: np.ndarray
    best: tuple[int, np.ndarray, np.ndarray] | None = None

    def check_time(self) -> None:
        if self.deadline is not None and time.perf_counter() > self.deadline:
            self.stats["stopped_by"] = "time limit"
            raise TimeoutError

    def keep(self, cost: int, seq: np.ndarray, vsel: np.ndarray) -> None:
        if self.best is None or cost < self.best[0]:
            self.best = (int(cost), seq.copy(), vsel.copy())

    def anneal(self, seq: np.ndarray, vsel: np.ndarray, cost: int, t0: float) -> None:
        """One annealing run of ``trials`` LNS trials from (seq, vsel), in chunks."""
        k = _kernels()
        cfg = self.cfg
        ln2 = math.log(2.0)
        scale = _scale(self.p, seq, vsel)
        temp0 = t0 * scale / ln2
        temp_end = cfg.t_end * scale / ln2
        cool = (temp_end / temp0) ** (1.0 / self.trials)
        max_removal, removal_power = cfg.removal(self.p.m)
        fstate = k.lns_state(
            temp0, cool, float(cost), max_removal, cfg.local_search, removal_power, cfg.noise
        )
        state = (fstate, np.zeros(k.N_ISTATE, np.int64), self.wrem, self.wins, self.st)
        tours = (seq.copy(), vsel.copy(), seq.copy(), vsel.copy())  # current, best
        done = 0
        while done < self.trials:
            n_now = min(CHUNK, self.trials - done)
            k.lns_chunk(self.p.prob, tours, state, n_now, self.work)
            done += n_now
            self.stats["trials"] += n_now
            if self.progress is not None:
                self.progress(self.stats["trials"], self.total_trials)
            assert self.best is not None
            if int(fstate[k.F_BEST_COST]) < self.best[0]:
                self.best = (int(fstate[k.F_BEST_COST]), tours[2].copy(), tours[3].copy())
            self.check_time()
        self.stats["runs"] += 1


def _search(
    p: Prepared,
    cfg: ModeConfig,
    seed: int,
    time_limit: float | None,
    init: Sequence[int] | None,
    budget_scale: float = 1.0,
    max_trials: int | None = None,
    progress: Callable[[int, int], None] | None = None,
) -> tuple[int, np.ndarray, np.ndarray, dict[str, Any]]:
    """One seeded search. Returns (cost, seq, vsel, stats); Ctrl-C/time limit end it early.

    A sequence of cold runs (a fresh tour each), each followed by ``cfg.warm_runs`` runs from
    the best tour so far; a warm start (``init``) makes one run from the polished ``init``.
    ``progress(trials_done, trials_total)`` is called after every chunk of trials.
    """
    k = _kernels()
    m = p.m
    t_start = time.perf_counter()
    cpu_start = time.process_time()
    stats: dict[str, Any] = {"trials": 0, "runs": 0, "interrupted": False, "stopped_by": "budget"}
    if m == 1:
        s = p.to_instance(p.set_vert[p.set_ptr[0] : p.set_ptr[1]])
        return 0, np.zeros(1, np.int64), np.array([int(s[0])], np.int64), stats
    if init is None:  # a warm start keeps the mode's own budget at every size
        cfg = cfg.for_sets(m)
    trials = _trials_per_run(cfg, m, budget_scale, max_trials)
    n_runs = 1 if init is not None else cfg.cold_runs
    run = _Run(
        p, cfg, _rng_state(seed), _work(p), trials, n_runs * (cfg.warm_runs + 1) * trials,
        None if time_limit is None else t_start + time_limit, progress, stats,
        np.ones(k.N_REMOVAL), np.ones(k.N_INSERT),
    )  # fmt: skip
    try:
        # a warm start (route-stage re-solve) refines the given tour: no fresh cold restarts
        for r in range(n_runs):
            if r == 0 and init is not None:
                seq, vsel, cost = _start_tour(p, init, run.work)
                t0 = cfg.t0_warm
            else:
                how = int(k.randint(run.st, 4))
                seq, vsel, cost = k.construct(p.prob, how, run.st, run.work)
                t0 = cfg.t0_cold
            run.keep(int(cost), seq, vsel)
            for w in range(cfg.warm_runs + 1):
                run.check_time()
                if w > 0:
                    assert run.best is not None
                    seq, vsel, cost = run.best[1].copy(), run.best[2].copy(), run.best[0]
                    t0 = cfg.t0_warm
                run.anneal(seq, vsel, int(cost), t0)
    except TimeoutError:
        pass
    except KeyboardInterrupt:
        stats["interrupted"] = True
        stats["stopped_by"] = "interrupt"
        if run.best is None:
            raise
    best = run.best
    assert best is not None
    stats["search_s"] = time.perf_counter() - t_start
    stats["cpu_s"] = time.process_time() - cpu_start
    return best[0], best[1], p.to_instance(best[2]), stats


def _tour_from(seq: np.ndarray, vsel: np.ndarray) -> list[int]:
    """0-based vertex tour rotated so that it starts at set 0's vertex."""
    s = seq.tolist()
    r = s.index(0)
    s = s[r:] + s[:r]
    return [int(vsel[x]) for x in s]


#: Largest seed (every command's ``--seed`` is below 2**63); a search's seed is seed + job.
MAX_SEED = 2**63 - 1


def cpus_available() -> int:
    """CPUs this process may run on (its affinity mask, else the machine's count)."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except (AttributeError, OSError):
        return max(1, os.cpu_count() or 1)


@dataclass(frozen=True)
class _Ask:
    """What one solve asks of its search(es)."""

    mode: str
    time_limit: float | None
    seed: int
    init: Sequence[int] | None
    budget_scale: float


def _job(args: tuple[GtspInstance, Prepared, float, _Ask], conn: Any) -> None:
    inst, p, prep_s, ask = args
    try:
        res = _solve_one(inst, p, prep_s, ask, None, time.perf_counter())
        msg: tuple[str, Any] = ("ok", res)
    except KeyboardInterrupt:
        msg = ("err", "interrupted before any tour")
    except Exception as exc:  # noqa: BLE001 - sent to the parent, re-raised there
        msg = ("err", f"{type(exc).__name__}: {exc}")
    with contextlib.suppress(OSError):
        conn.send(msg)
        conn.close()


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
    """Solve a GTSP instance: the best tour found, 0-based, one vertex per set, from set 0.

    Parameters
    ----------
    inst : GtspInstance
        The instance; set 0 holds the start.
    mode : {"fast", "default", "slow"}
        The trial budget (:data:`MODES`).
    time_limit : float, optional
        Seconds per search at most (None: the mode's budget only).
    seed : int
        RNG seed: the same seed gives the same tour unless the time limit or Ctrl-C cut the search.
    jobs : int
        Independent searches in processes (seeds ``seed .. seed + jobs - 1``), the best kept;
        capped at the CPUs available (``stats["jobs_capped_from"]``); a search whose process dies
        is reported in ``stats["dead_jobs"]`` and the others' best tour returned.
    init_tour : sequence of int, optional
        A previous tour to start warm from: polished, then the mode's warm runs only.
    budget_scale : float
        Multiplies the mode's trial budget.
    progress : callable, optional
        ``progress(trials_done, trials_total)`` after every chunk of trials (``jobs=1`` only).

    Returns
    -------
    SolveResult
        Cost, tour, wall time, seed, mode and statistics.

    Raises
    ------
    UsageError
        A bad mode, time limit, job count or seed.
    SolverError
        Every search process died, or an internal cost check failed.
    """
    if mode not in MODES:
        raise UsageError(f"mode {mode!r} unknown; use one of {', '.join(MODES)}")
    if time_limit is not None and not time_limit > 0:
        raise UsageError(f"time limit {time_limit!r} must be positive seconds")
    if isinstance(jobs, bool) or not isinstance(jobs, int) or jobs < 1:
        raise UsageError(f"jobs {jobs!r} must be at least 1")
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)):
        raise UsageError(f"seed {seed!r} must be an integer")
    if not 0 <= int(seed) <= MAX_SEED - jobs + 1:
        raise UsageError(f"seed {seed!r} must be in 0..{MAX_SEED - jobs + 1}")
    seed = int(seed)
    asked = jobs
    jobs = min(jobs, cpus_available())
    init = inst.check_tour(init_tour) if init_tour is not None else None
    kind = matrix_kind(inst)
    compile_s = ensure_compiled(kind)
    t = time.perf_counter()
    # prepared once: forked searches share the distance matrix (one copy in the CPU's cache)
    p = prepare(inst, kind=kind)
    prep_s = time.perf_counter() - t
    ask = _Ask(mode, time_limit, seed, init, budget_scale)
    if jobs > 1:
        res = _solve_parallel(inst, p, prep_s, ask, jobs)
    else:
        res = _solve_one(inst, p, prep_s, ask, progress, t)
    res.stats["compile_s"] = compile_s
    if asked != jobs:
        res.stats["jobs_capped_from"] = asked
    return res


def _solve_one(
    inst: GtspInstance,
    p: Prepared,
    prep_s: float,
    ask: _Ask,
    progress: Callable[[int, int], None] | None,
    t: float,
) -> SolveResult:
    """One seeded search on the prepared instance; ``t`` is when the solve started."""
    mode, seed = ask.mode, ask.seed
    remaining = None if ask.time_limit is None else max(1e-3, ask.time_limit - prep_s)
    cost, seq, vsel, stats = _search(
        p, MODES[mode], seed, remaining, ask.init, ask.budget_scale, progress=progress
    )
    tour = _tour_from(seq, vsel)
    true_cost = inst.tour_cost(tour)
    if true_cost != cost:
        raise SolverError(f"internal cost mismatch {cost} != {true_cost} (please report)")
    stats.update(prepare_s=prep_s, jobs=1, forbidden_edges=_n_forbidden(inst, tour))
    return SolveResult(int(cost), tour, time.perf_counter() - t, seed, mode, stats)


def _n_forbidden(inst: GtspInstance, tour: list[int]) -> int:
    t = np.asarray(tour, dtype=np.int64)
    if t.size < 2:
        return 0
    return int((inst.costs(t, np.roll(t, -1)) >= FORBIDDEN).sum())


def _solve_parallel(
    inst: GtspInstance, p: Prepared, prep_s: float, ask: _Ask, jobs: int
) -> SolveResult:
    import multiprocessing as mp
    from multiprocessing.connection import Connection, wait

    ctx: Any = mp.get_context("fork" if os.name == "posix" else "spawn")
    t = time.perf_counter()
    procs = []
    conns: dict[Connection, int] = {}
    for j in range(jobs):
        # one pipe per search: a killed worker cannot hold a lock the others need (a shared
        # Queue's can), and its pipe reports end-of-file instead of leaving the parent waiting.
        # The parent closes each writing end before the next fork, so only its worker holds it.
        recv, send = ctx.Pipe(duplex=False)
        pr = ctx.Process(
            target=_job,
            args=((inst, p, prep_s, replace(ask, seed=ask.seed + j)), send),
            daemon=True,
        )
        pr.start()
        send.close()
        procs.append(pr)
        conns[recv] = j
    results: list[SolveResult] = []
    errors: list[str] = []
    dead: list[dict[str, Any]] = []
    interrupted = False
    while conns:
        try:
            ready = wait(list(conns))
        except KeyboardInterrupt:
            if not interrupted:  # a terminal's Ctrl-C reaches the children too; a kill may not
                interrupted = True
                for pr in procs:
                    if pr.is_alive() and pr.pid is not None:
                        with contextlib.suppress(OSError):
                            os.kill(pr.pid, signal.SIGINT)
            continue
        for c in ready:
            assert isinstance(c, Connection)
            j = conns.pop(c)
            try:
                kind, val = c.recv()
            except (EOFError, OSError):
                procs[j].join(5.0)
                code = procs[j].exitcode
                why = (
                    f"killed by signal {-code}"
                    if code is not None and code < 0
                    else f"exit status {code}"
                )
                dead.append({"seed": ask.seed + j, "why": why})
                errors.append(f"the search with seed {ask.seed + j} died ({why}; out of memory?)")
                continue
            finally:
                c.close()
            if kind == "ok":
                results.append(val)
            else:
                errors.append(val)
    for pr in procs:
        pr.join(10.0)
        if pr.is_alive():
            pr.terminate()
    if not results:
        if interrupted:
            raise KeyboardInterrupt
        raise SolverError(f"every search failed: {errors[0]}")
    best = min(results, key=lambda r: (r.cost, r.seed))
    stats = dict(best.stats)
    stats.update(
        jobs=jobs,
        costs_by_seed={r.seed: r.cost for r in results},
        trials=sum(int(r.stats.get("trials", 0)) for r in results),
        cpu_s=max(float(r.stats.get("cpu_s", 0.0)) for r in results),
        interrupted=interrupted or any(r.stats.get("interrupted") for r in results),
    )
    if dead:
        stats["dead_jobs"] = dead
    if stats["interrupted"]:
        stats["stopped_by"] = "interrupt"
    return SolveResult(
        best.cost, best.tour, prep_s + time.perf_counter() - t, best.seed, ask.mode, stats
    )

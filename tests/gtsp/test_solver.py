"""The GTSP solver: proven optima on tiny instances, feasibility on GTSPLIB, determinism,
overrides/warm start, time limit, Ctrl-C, parallel jobs."""

from __future__ import annotations

import itertools
import json
import math
import os
import signal
import threading
from pathlib import Path

import numpy as np
import pytest

from gatsbi_cli.gtsp import FORBIDDEN, GtspInstance, read_gtsplib, read_tour, solve
from tests.conftest import run_cli


def random_instance(seed: int, m: int, kind: str) -> GtspInstance:
    rng = np.random.default_rng(seed)
    sizes = rng.integers(1, 4, m)
    n = int(sizes.sum())
    perm = rng.permutation(n)
    sets = np.split(perm, np.cumsum(sizes)[:-1])
    if kind == "asym":
        mat = rng.integers(1, 100, (n, n))
        return GtspInstance(f"r{seed}", n, list(sets), "EXPLICIT", matrix=mat, symmetric=False)
    return GtspInstance(f"r{seed}", n, list(sets), "EUC_2D", coords=rng.uniform(0, 1000, (n, 2)))


def brute_force(inst: GtspInstance) -> int:
    """Proven optimum: every order of sets 1..m-1 after set 0, every vertex choice."""
    d = inst.dense_matrix()
    best = math.inf
    m = inst.m
    for order in itertools.permutations(range(1, m)):
        seq = (0, *order)
        for choice in itertools.product(*(inst.sets[s].tolist() for s in seq)):
            c = sum(int(d[choice[k], choice[(k + 1) % m]]) for k in range(m))
            best = min(best, c)
    return int(best)


@pytest.mark.parametrize("seed", range(6))
@pytest.mark.parametrize("kind", ["euc", "asym"])
def test_tiny_instances_reach_proven_optimum(seed: int, kind: str) -> None:
    inst = random_instance(100 + seed, 6, kind)
    res = solve(inst, mode="fast", seed=seed)
    assert res.cost == brute_force(inst)
    assert sorted(inst.set_of[res.tour].tolist()) == list(range(inst.m))
    assert res.tour[0] in inst.sets[0].tolist()  # tours start at set 0


def independent_cost(path: Path, tour: list[int]) -> int:
    """Re-read the GTSPLIB file here (not through gatsbi) and evaluate the 0-based tour."""
    lines = path.read_text().splitlines()
    head = {}
    k = 0
    while ":" in lines[k] and not lines[k].strip().endswith("SECTION"):
        key, _, val = lines[k].partition(":")
        head[key.strip()] = val.strip()
        k += 1
    n = int(head["DIMENSION"])
    wt = head["EDGE_WEIGHT_TYPE"]
    toks: list[str] = []
    k += 1
    while not lines[k].startswith("GTSP_SET_SECTION"):
        toks += lines[k].split()
        k += 1
    if wt == "EXPLICIT":
        w = [int(t) for t in toks]
        fmt = head["EDGE_WEIGHT_FORMAT"]
        full = [[0] * n for _ in range(n)]
        it = iter(w)
        for i in range(n):
            if fmt == "FULL_MATRIX":
                cols = range(n)
            elif fmt == "UPPER_ROW":
                cols = range(i + 1, n)
            elif fmt == "UPPER_DIAG_ROW":
                cols = range(i, n)
            else:
                raise AssertionError(fmt)
            for j in cols:
                full[i][j] = next(it)
                if fmt != "FULL_MATRIX":
                    full[j][i] = full[i][j]

        def d(i: int, j: int) -> int:
            return full[i][j]
    else:
        xy = {
            int(toks[q]) - 1: (float(toks[q + 1]), float(toks[q + 2]))
            for q in range(0, len(toks), 3)
        }

        def geo(x: float) -> float:
            deg = int(x)
            return 3.141592 * (deg + 5.0 * (x - deg) / 3.0) / 180.0

        def d(i: int, j: int) -> int:
            (x1, y1), (x2, y2) = xy[i], xy[j]
            if wt == "GEO":
                q1 = math.cos(geo(y1) - geo(y2))
                q2 = math.cos(geo(x1) - geo(x2))
                q3 = math.cos(geo(x1) + geo(x2))
                return int(6378.388 * math.acos(0.5 * ((1 + q1) * q2 - (1 - q1) * q3)) + 1.0)
            r2 = (x1 - x2) ** 2 + (y1 - y2) ** 2
            if wt == "ATT":
                r = math.sqrt(r2 / 10.0)
                t = int(r + 0.5)
                return t + 1 if t < r else t
            if wt == "CEIL_2D":
                return math.ceil(math.sqrt(r2))
            return int(math.sqrt(r2) + 0.5)

    return sum(d(tour[q], tour[(q + 1) % len(tour)]) for q in range(len(tour)))


def test_every_gtsplib_instance_feasible(shared_dir: Path) -> None:
    rows = (shared_dir / "gtsplib" / "best_known.tsv").read_text().splitlines()[1:]
    for row in rows:
        name, _, _, best, status = row.split("\t")
        path = shared_dir / "gtsplib" / f"{name}.gtsp"
        inst = read_gtsplib(path)
        res = solve(inst, mode="fast", seed=1, budget_scale=0.01)
        owners = inst.set_of[res.tour]
        assert sorted(owners.tolist()) == list(range(inst.m)), name  # one vertex per set
        cost = independent_cost(path, res.tour)
        assert cost == res.cost, name
        if status.strip() == "optimal":
            assert cost >= int(best), name  # nobody beats a proven optimum


def test_small_gtsplib_optimal_in_fast_mode(shared_dir: Path) -> None:
    for name, best in (("11eil51", 174), ("20kroA100", 9711), ("41gr202", 23301)):
        res = solve(read_gtsplib(shared_dir / "gtsplib" / f"{name}.gtsp"), mode="fast")
        assert res.cost == best, name


def test_same_seed_same_tour() -> None:
    inst = random_instance(7, 40, "euc")
    a = solve(inst, mode="fast", seed=5)
    b = solve(inst, mode="fast", seed=5)
    assert a.tour == b.tour and a.cost == b.cost
    asym = random_instance(8, 30, "asym")
    assert solve(asym, mode="fast", seed=2).tour == solve(asym, mode="fast", seed=2).tour


def test_forbidding_an_edge_changes_the_tour() -> None:
    inst = random_instance(11, 12, "euc")
    res = solve(inst, mode="fast", seed=1)
    edges = {(res.tour[k], res.tour[(k + 1) % len(res.tour)]) for k in range(len(res.tour))}
    a, b = sorted(edges)[0]
    forb = inst.with_overrides({(a, b): None})
    res2 = solve(forb, mode="fast", seed=1, init_tour=res.tour)
    t2 = res2.tour
    used = {(t2[k], t2[(k + 1) % len(t2)]) for k in range(len(t2))}
    assert (a, b) not in used and (b, a) not in used
    assert res2.cost < FORBIDDEN and res2.cost >= res.cost
    assert res2.cost == forb.tour_cost(t2)
    assert res2.stats["forbidden_edges"] == 0


def test_override_on_coordinate_instance_is_honoured() -> None:
    inst = random_instance(12, 10, "euc")
    res = solve(inst, mode="fast", seed=1)
    a, b = res.tour[0], res.tour[1]
    cheap = inst.with_overrides({(a, b): 10 * inst.cost(a, b) + 1000})
    res2 = solve(cheap, mode="fast", seed=1, init_tour=res.tour)
    assert res2.cost == cheap.tour_cost(res2.tour)


def test_time_limit_returns_best_so_far(shared_dir: Path) -> None:
    inst = read_gtsplib(shared_dir / "gtsplib" / "200dsj1000.gtsp")
    res = solve(inst, mode="slow", time_limit=1.0, seed=1)
    assert res.stats["stopped_by"] == "time limit"
    assert res.time_s < 6.0
    assert res.cost == inst.tour_cost(res.tour)


def test_ctrl_c_returns_best_so_far(shared_dir: Path) -> None:
    inst = read_gtsplib(shared_dir / "gtsplib" / "200dsj1000.gtsp")
    solve(random_instance(1, 5, "euc"), mode="fast")  # compile outside the timer
    # a runner that starts the tests as a background job hands them SIGINT ignored: restore
    # Python's own handler for this test, as a terminal's process has it
    old = signal.signal(signal.SIGINT, signal.default_int_handler)
    timer = threading.Timer(1.5, lambda: os.kill(os.getpid(), signal.SIGINT))
    timer.start()
    try:
        res = solve(inst, mode="slow", seed=1)
    finally:
        timer.cancel()
        signal.signal(signal.SIGINT, old)
    assert res.stats["interrupted"] is True
    assert res.cost == inst.tour_cost(res.tour)


def test_jobs_keep_the_best_of_independent_seeds() -> None:
    inst = random_instance(21, 30, "euc")
    res = solve(inst, mode="fast", seed=3, jobs=2)
    by_seed = res.stats["costs_by_seed"]
    assert set(by_seed) == {3, 4}
    assert res.cost == min(by_seed.values()) and res.seed in (3, 4)
    assert res.cost == solve(inst, mode="fast", seed=res.seed).cost


def test_cli_writes_glns_tour_file(tmp_path: Path, shared_dir: Path) -> None:
    inst_path = shared_dir / "gtsplib" / "16pr76.gtsp"
    out = tmp_path / "t.tour"
    code, stdout, err = run_cli(
        ["solve", str(inst_path), "-o", str(out), "--mode", "fast", "--seed", "4", "--json"]
    )
    assert code == 0, err
    doc = json.loads(stdout)
    assert doc["cost"] == 64925 and doc["seed"] == 4 and doc["mode"] == "fast"
    tf = read_tour(out)
    assert tf.cost == 64925
    assert [v + 1 for v in tf.tour] == doc["tour"]
    assert tf.instance_path is not None and tf.instance_path.resolve() == inst_path.resolve()
    assert "tour cost 64925" in err


def test_cli_bad_option_values(shared_dir: Path) -> None:
    p = str(shared_dir / "gtsplib" / "11eil51.gtsp")
    assert run_cli(["solve", p, "--time-limit", "0"])[0] == 2
    assert run_cli(["solve", p, "--mode", "turbo"])[0] == 2
    assert run_cli(["solve", p, "--jobs", "0"])[0] == 2


def test_large_coordinate_instance_needs_no_dense_matrix() -> None:
    from gatsbi_cli.gtsp.solver import prepare

    rng = np.random.default_rng(2)
    n = 50_000
    xyz = rng.uniform(0, 1e5, (n, 3))
    sets = list(np.array_split(rng.permutation(n), 12_500))
    inst = GtspInstance("big", n, sets, "EUC_3D", coords=xyz)
    p = prepare(inst.with_overrides({(0, 1): None}))
    assert p.D.dtype == np.float64 and p.D.shape == (n + 2 + 1, 4)  # packed coords, 2 overrides
    assert p.nbr.shape == (12_500, 10)
    # neighbour sets are really near: the nearest set of set 0 holds a vertex close to set 0
    near = inst.sets[int(p.nbr[0, 0])]
    dmin = np.linalg.norm(xyz[sets[0]][:, None] - xyz[near][None], axis=2).min()
    assert dmin < 5e3


@pytest.mark.skipif(
    not os.environ.get("GATSBI_FULL_TESTS"),
    reason="compiles the on-the-fly-distance kernels (~75 CPU-s cold); set GATSBI_FULL_TESTS=1",
)
def test_formula_path_matches_dense_path() -> None:
    from gatsbi_cli.gtsp.solver import MODES, _search, prepare

    inst = random_instance(31, 25, "euc").with_overrides({(0, 1): 5})
    dense = prepare(inst)
    formula = prepare(inst, dense_max=0)
    a = _search(dense, MODES["fast"], 3, None, None)
    b = _search(formula, MODES["fast"], 3, None, None)
    assert a[0] == b[0] and np.array_equal(a[2], b[2])


def test_cli_interrupt_with_jobs_writes_best_tour(tmp_path: Path, shared_dir: Path) -> None:
    import subprocess
    import sys
    import time

    from tests.conftest import ROOT

    out = tmp_path / "i.tour"
    inst = shared_dir / "gtsplib" / "200dsj1000.gtsp"
    args = [sys.executable, "-m", "gatsbi_cli", "solve", str(inst), "--mode", "slow", "--jobs", "2"]
    p = subprocess.Popen(
        [*args, "-o", str(out)],
        cwd=ROOT,
        stderr=subprocess.PIPE,
        text=True,
        # as from a terminal, even when the test runner itself runs with SIGINT ignored
        preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL),
    )
    children = Path(f"/proc/{p.pid}/task/{p.pid}/children")
    deadline = time.monotonic() + 120  # a loaded machine loads the kernels slowly
    while time.monotonic() < deadline and p.poll() is None:
        if children.exists() and len(children.read_text().split()) >= 2:
            break
        time.sleep(0.05)
    time.sleep(2.0)  # the searches have a tour by now
    p.send_signal(signal.SIGINT)  # the parent alone: it must stop its searches itself
    _, err = p.communicate(timeout=60)
    assert p.returncode == 0, err
    assert "(interrupted)" in err
    tf = read_tour(out)
    assert tf.cost == read_gtsplib(inst).tour_cost(tf.tour)


def test_default_mode_above_150_sets_keeps_the_trial_budget() -> None:
    """Instances of at most 150 sets run the default budget as it was; above, four cold runs of
    half the trials each: the same trials per search at every size up to 3,000 sets."""
    from gatsbi_cli.gtsp.solver import MODES, _trials_per_run

    d = MODES["default"]
    assert d.for_sets(150) is d and d.for_sets(151) is d.large
    assert d.large is not None and d.large.cold_runs == 2 * d.cold_runs
    for m in range(151, 3001, 7):
        big = d.for_sets(m)
        old = d.cold_runs * (d.warm_runs + 1) * _trials_per_run(d, m, 1.0, None)
        assert big.cold_runs * (big.warm_runs + 1) * _trials_per_run(big, m, 1.0, None) == old


@pytest.mark.parametrize("kind", ["euc", "asym"])
def test_renumbered_matrix_gives_the_same_search(kind: str) -> None:
    """The dense matrix is renumbered set by set and held as int32; a search on it returns,
    seed for seed, the tour of the same search on the instance's own numbering."""
    from gatsbi_cli.gtsp.solver import MODES, Prepared, _search, prepare

    inst = random_instance(40 + len(kind), 30, kind)
    p = prepare(inst)
    assert p.D.dtype == np.int32 and p.perm is not None
    assert np.array_equal(p.set_vert, np.arange(inst.n))
    # every set's vertices are consecutive, in their order within the set
    assert np.array_equal(p.perm, np.concatenate(inst.sets))
    d = inst.dense_matrix()
    assert np.array_equal(p.D, d[np.ix_(p.perm, p.perm)])
    own = Prepared(d.astype(np.int32), p.set_ptr, np.concatenate(inst.sets), p.nbr, p.sym, p.m, p.n)
    a = _search(p, MODES["fast"], 5, None, None)
    b = _search(own, MODES["fast"], 5, None, None)
    assert a[0] == b[0] and np.array_equal(a[1], b[1]) and np.array_equal(a[2], b[2])
    assert inst.tour_cost(a[2][a[1]].tolist()) == a[0]  # instance ids, in set order


def test_costs_beyond_int32_keep_an_int64_matrix() -> None:
    from gatsbi_cli.gtsp.solver import matrix_kind, prepare

    inst = random_instance(7, 12, "asym")
    assert matrix_kind(inst) == "matrix" and prepare(inst).D.dtype == np.int32
    mat = inst.matrix.copy()
    mat[0, 1] = 3 * 2**31
    big = GtspInstance("big", inst.n, inst.sets, "EXPLICIT", matrix=mat, symmetric=False)
    assert matrix_kind(big) == "matrix64" and prepare(big).D.dtype == np.int64
    assert matrix_kind(inst.with_overrides({(0, 1): 2**40})) == "matrix64"


def test_coordinates_wider_than_int32_keep_an_int64_matrix() -> None:
    """A coordinate instance whose costs may pass int32 (a bounding box 3e9 units wide) gets
    the int64 kernels and matrix, and its tour costs are exact; an ordinary one int32."""
    from gatsbi_cli.gtsp.solver import _formula_bound, matrix_kind, prepare

    xy = np.array([[0.0, 0.0], [3e9, 0.0], [3e9, 1.0], [0.0, 1.0]])
    sets = [np.array([0]), np.array([1, 2]), np.array([3])]
    wide = GtspInstance("wide", 4, sets, "EUC_2D", coords=xy)
    assert _formula_bound(wide) >= 3e9 and matrix_kind(wide) == "matrix64"
    p = prepare(wide)
    assert p.D.dtype == np.int64 and int(p.D.max()) == 3_000_000_000
    small = GtspInstance("small", 4, sets, "EUC_2D", coords=xy / 1e6)
    assert matrix_kind(small) == "matrix" and prepare(small).D.dtype == np.int32
    geo = GtspInstance(
        "geo", 4, sets, "GEO", coords=np.array([[0, 0], [10, 10], [20, 5], [3, 3.0]])
    )
    assert matrix_kind(geo) == "matrix"
    att = GtspInstance("att", 4, sets, "ATT", coords=xy)
    assert _formula_bound(att) < _formula_bound(wide) and matrix_kind(att) == "matrix"


def test_wrap_is_the_modulo_on_its_domain() -> None:
    """The local search's index wrap (a compare instead of a division) is ``x % m`` for every
    x in [-m, 2m), the range its callers pass."""
    from gatsbi_cli.gtsp._klocal import _wrap

    for m in (1, 2, 3, 7, 217):
        for x in range(-m, 2 * m):
            assert _wrap(x, m) == x % m, (x, m)

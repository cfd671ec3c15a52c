"""GTSPLIB benchmark: gatsbi's GTSP solver against LKH-3 (elkai) and OR-Tools, side by side.

Runs the proven-optimal instances of ``../shared/gtsplib`` (28 of them, listed in
``best_known.tsv``) and prints, per instance, the gap to the best-known cost and the wall time of
each solver, then the mean gap. Peers:

- ``lkh``: LKH-3 (bundled in pip ``elkai``) on the Noon-Bean GTSP -> ATSP transformation
  (each cluster a zero-cost cycle, inter-cluster arcs shifted by one vertex plus a constant M).
- ``ortools``: OR-Tools routing, one mandatory disjunction per cluster, guided local search;
  the depot is a vertex of the smallest cluster (each of its vertices in turn, time split).

Example::

    python bench/gtsplib.py --mode default --peers none
    python bench/gtsplib.py --mode fast --peers lkh,ortools --instances 40d198 89pcb442 --time-limit 10

Solver kernels are compiled (or loaded from numba's cache) before timing; the compile time is
printed separately.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import sys
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
# the script's own folder holds bench/coverage.py, which would shadow the ``coverage`` package
# numba imports while compiling: import from the repository root instead
sys.path[:] = [p for p in sys.path if Path(p or ".").resolve() != ROOT / "bench"]
sys.path.insert(0, str(ROOT))

from gatsbi_cli.gtsp import GtspInstance, read_gtsplib, solve  # noqa: E402

DEFAULT_DIR = Path(os.environ.get("GATSBI_SHARED", ROOT.parent / "shared")) / "gtsplib"


def best_known(d: Path) -> dict[str, tuple[int, str]]:
    """{instance: (best-known cost, status)} from best_known.tsv."""
    out: dict[str, tuple[int, str]] = {}
    for line in (d / "best_known.tsv").read_text().splitlines()[1:]:
        parts = line.split("\t")
        if len(parts) >= 5:
            out[parts[0]] = (int(parts[3]), parts[4].strip())
    return out


def check_tour(inst: GtspInstance, tour: list[int]) -> int:
    """Independent feasibility check and cost of a 0-based tour."""
    inst.check_tour(tour)
    return inst.tour_cost(tour)


# ---- LKH-3 through elkai on the Noon-Bean transformation -----------------------------------
def noon_bean(inst: GtspInstance) -> tuple[np.ndarray, np.ndarray, int]:
    """ATSP matrix (n, n) for ``inst``, the cluster-cycle successor of each vertex, and M."""
    d = inst.dense_matrix()
    n = inst.n
    succ = np.empty(n, dtype=np.int64)
    for s in inst.sets:
        succ[s] = np.roll(s, -1)
    max_d = int(d.max())
    M = 2 * max_d + 1
    big = 4 * M
    atsp = d[succ, :] + M  # leaving cluster from v costs d(succ(v), w) + M
    so = inst.set_of
    same = so[:, None] == so[None, :]
    atsp[same] = big
    atsp[np.arange(n), succ] = 0
    for s in inst.sets:
        if s.size == 1:
            atsp[s[0], s[0]] = 0
    np.fill_diagonal(atsp, 0)
    return atsp, succ, M


def run_lkh(inst: GtspInstance, time_limit: float, seed: int) -> tuple[list[int], float]:
    """LKH-3 on the ATSP transformation; returns (0-based GTSP tour, seconds)."""
    from elkai import _elkai  # type: ignore[attr-defined]

    t = time.perf_counter()
    atsp, succ, _ = noon_bean(inst)
    n = inst.n
    # LKH scales costs by PRECISION (default 100) for its pi-values; PRECISION = 1 measured
    # +3.8 % instead of +0.17 % on 89pcb442. Keep the scaled costs inside LKH's int range.
    precision = int(max(1, min(100, (2**31 - 1) // (4 * int(atsp.max())))))
    params = (
        f"RUNS = 1\nMAX_TRIALS = 1000\nTIME_LIMIT = {time_limit}\nSEED = {seed}\n"
        f"PRECISION = {precision}\nPROBLEM_FILE = :stdin:\n"
    )
    buf = [
        f"TYPE : ATSP\nDIMENSION : {n}\nEDGE_WEIGHT_TYPE : EXPLICIT\n"
        "EDGE_WEIGHT_FORMAT : FULL_MATRIX\nEDGE_WEIGHT_SECTION\n"
    ]
    buf.extend(" ".join(map(str, row.tolist())) + "\n" for row in atsp)
    order = [v - 1 for v in _elkai.solve_problem(params, "".join(buf))]
    # GTSP tour: the vertex through which each cluster is entered
    so = inst.set_of
    tour: list[int] = []
    seen: set[int] = set()
    for k, v in enumerate(order):
        prev = order[k - 1]
        if so[prev] != so[v] and int(so[v]) not in seen:
            seen.add(int(so[v]))
            tour.append(v)
    if len(tour) != inst.m:  # degenerate (one cluster per tour etc.): first vertex per cluster
        tour = []
        seen = set()
        for v in order:
            if int(so[v]) not in seen:
                seen.add(int(so[v]))
                tour.append(v)
    return tour, time.perf_counter() - t


# ---- OR-Tools routing with one disjunction per cluster -------------------------------------
def run_ortools(inst: GtspInstance, time_limit: float, seed: int) -> tuple[list[int], float]:
    """OR-Tools routing (guided local search), depot in the smallest cluster."""
    from ortools.constraint_solver import pywrapcp, routing_enums_pb2

    t = time.perf_counter()
    d = inst.dense_matrix()
    smallest = min(range(inst.m), key=lambda k: inst.sets[k].size)
    depots = inst.sets[smallest].tolist()
    best: tuple[int, list[int]] | None = None
    per = max(1.0, time_limit / len(depots))
    for depot in depots:
        nodes = [depot] + [v for k, s in enumerate(inst.sets) if k != smallest for v in s.tolist()]
        sub = d[np.ix_(nodes, nodes)]
        mgr = pywrapcp.RoutingIndexManager(len(nodes), 1, 0)
        routing = pywrapcp.RoutingModel(mgr)

        def cost_cb(i: int, j: int, sub: np.ndarray = sub, mgr: object = mgr) -> int:
            return int(sub[mgr.IndexToNode(i), mgr.IndexToNode(j)])  # type: ignore[attr-defined]

        cb = routing.RegisterTransitCallback(cost_cb)
        routing.SetArcCostEvaluatorOfAllVehicles(cb)
        local = {v: k for k, v in enumerate(nodes)}
        for k, s in enumerate(inst.sets):
            if k != smallest:
                routing.AddDisjunction([mgr.NodeToIndex(local[v]) for v in s.tolist()])
        prm = pywrapcp.DefaultRoutingSearchParameters()
        prm.first_solution_strategy = routing_enums_pb2.FirstSolutionStrategy.PATH_CHEAPEST_ARC
        prm.local_search_metaheuristic = (
            routing_enums_pb2.LocalSearchMetaheuristic.GUIDED_LOCAL_SEARCH
        )
        prm.time_limit.FromMilliseconds(int(per * 1000))
        sol = routing.SolveWithParameters(prm)
        if sol is None:
            continue
        idx = routing.Start(0)
        tour = []
        while not routing.IsEnd(idx):
            tour.append(nodes[mgr.IndexToNode(idx)])
            idx = sol.Value(routing.NextVar(idx))
        c = inst.tour_cost(tour)
        if best is None or c < best[0]:
            best = (c, tour)
    if best is None:
        raise RuntimeError("OR-Tools found no solution")
    return best[1], time.perf_counter() - t


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    ap.add_argument("--dir", type=Path, default=DEFAULT_DIR, help="GTSPLIB folder")
    ap.add_argument("--mode", default="default", help="gatsbi mode(s), comma-separated")
    ap.add_argument("--peers", default="lkh,ortools", help="lkh,ortools or none")
    ap.add_argument("--instances", nargs="*", default=None, help="names (default: 28 optimal)")
    ap.add_argument(
        "--time-limit", type=float, default=None, help="cap per run, seconds (peers: default 10)"
    )
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--jobs", type=int, default=1, help="gatsbi --jobs")
    ap.add_argument(
        "--json", type=Path, default=None, help="also write the rows (costs, times, tours) as JSON"
    )
    a = ap.parse_args(argv)

    bk = best_known(a.dir)
    names = a.instances or [k for k, (_, st) in bk.items() if st == "optimal"]
    modes = [m for m in a.mode.split(",") if m and m != "none"]
    peers = [] if a.peers in ("", "none") else a.peers.split(",")
    runners: dict[str, Callable[[GtspInstance, float, int], tuple[list[int], float]]] = {
        "lkh": run_lkh,
        "ortools": run_ortools,
    }
    for p in peers:
        if p not in runners:
            ap.error(f"unknown peer {p!r}; use lkh, ortools or none")
    peer_limit = a.time_limit if a.time_limit is not None else 10.0

    if modes:
        from gatsbi_cli.gtsp.solver import ensure_compiled

        t = time.perf_counter()
        ensure_compiled()
        print(f"# gatsbi kernels compiled/loaded in {time.perf_counter() - t:.1f} s (not counted)")
    load = os.getloadavg()[0] if hasattr(os, "getloadavg") else float("nan")
    print(f"# {os.cpu_count()} cores, load average {load:.2f} at start; jobs={a.jobs}")
    cols = [f"gatsbi-{m}" for m in modes] + peers
    head = f"{'instance':<12}{'n':>6}{'m':>5}{'best':>10} | " + " | ".join(f"{c:>22}" for c in cols)
    print(head)
    print("-" * len(head))
    rows = []
    gaps: dict[str, list[float]] = {c: [] for c in cols}
    times: dict[str, list[float]] = {c: [] for c in cols}
    cpus: dict[str, list[float]] = {}
    for name in names:
        inst = read_gtsplib(a.dir / f"{name}.gtsp")
        best = bk[name][0]
        row: dict[str, object] = {"instance": name, "n": inst.n, "m": inst.m, "best": best}
        cells = []
        for c in cols:
            try:
                if c.startswith("gatsbi-"):
                    r = solve(inst, mode=c[7:], time_limit=a.time_limit, seed=a.seed, jobs=a.jobs)
                    tour, secs = r.tour, r.time_s
                    cpu = float(r.stats.get("cpu_s", float("nan")))
                else:
                    tour, secs = runners[c](inst, peer_limit, a.seed)
                    cpu = float("nan")
                cost = check_tour(inst, tour)
                gap = 100.0 * (cost - best) / best
                gaps[c].append(gap)
                times[c].append(secs)
                row[c] = {
                    "cost": cost,
                    "gap_pct": round(gap, 4),
                    "time_s": round(secs, 3),
                    "cpu_s_per_job": round(cpu, 3),
                    "tour": [int(v) for v in tour],  # two runs' JSON compare tour for tour
                }
                cpus.setdefault(c, []).append(cpu)
                cells.append(
                    f"{cost:>10} {gap:6.3f}% {secs:5.1f}s"
                    + (f" ({cpu:4.1f} cpu)" if cpu == cpu else "")
                )
            except Exception as exc:  # noqa: BLE001 - a peer failing must not stop the table
                row[c] = {"error": str(exc)}
                cells.append(f"{'error: ' + str(exc)[:15]:>22}")
        rows.append(row)
        print(f"{name:<12}{inst.n:>6}{inst.m:>5}{best:>10} | " + " | ".join(cells), flush=True)
    print("-" * len(head))
    summary = []
    for c in cols:
        if gaps[c]:
            s = (
                f"{c}: mean gap {statistics.mean(gaps[c]):.4f} %, max {max(gaps[c]):.3f} %, "
                f"optimal {sum(g <= 0 for g in gaps[c])}/{len(gaps[c])}, "
                f"mean time {statistics.mean(times[c]):.2f} s, max {max(times[c]):.1f} s"
            )
            cc = [x for x in cpus.get(c, []) if x == x]
            if cc:
                s += f"; CPU per search mean {statistics.mean(cc):.2f} s, max {max(cc):.1f} s"
            summary.append(s)
            print(s)
    load = os.getloadavg()[0] if hasattr(os, "getloadavg") else float("nan")
    print(f"# load average {load:.2f} at end")
    if a.json:
        a.json.write_text(json.dumps({"rows": rows, "summary": summary}, indent=1))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

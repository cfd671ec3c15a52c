"""Stage time of ``gatsbi route`` on the sample flights, the real OctoMap ``geb079.bt`` and
``gatsbi run`` on every ``gatsbi sim`` bridge type.

For each sample log the upstream artifacts (map, segmented map, plan, tour) are made once with
the real CLI into a work folder (kept between runs; ``--fresh`` rebuilds them), then the route
stage is timed twice: in-process (``route_tour``, the stage alone) and as a ``gatsbi route``
subprocess (wall time including interpreter start and imports). Target: <= 10 s per flight.

    python bench/route.py                       # both sample flights
    python bench/route.py --only arch --repeat 3
    python bench/route.py --plan-opts "--view 2:10"   # the plan's defaults (large instance)
    python bench/route.py --real                # geb079.bt: segment, plan, solve, then route
    python bench/route.py --sims [--baseline REF]   # gatsbi run on every sim bridge type

``--real`` runs the issue's commands on ``../shared/real-logs/geb079.bt`` (``segment --box
-5,-5,0:5,5,2``, ``plan --model paper --view 0.5:3 --clearance 0.3 --start 0,0,1 --inspect-res
1``, ``solve``) and times ``gatsbi route --clearance 0.3`` (target <= 60 s). ``--sims`` builds
each bridge with ``gatsbi sim`` (seed 0, with its truth file) and times ``gatsbi run`` with the
defaults (target <= 120 s), quoting coverage against the true mesh from ``report.json`` and the
smallest leg distance to the true mesh (``bench/safety.py``'s scoring of the written mission).
``--baseline REF`` runs the same commands side by side with the code of git revision REF
(exported with ``git archive`` into the work folder), in the same session.
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
# bench/ holds a coverage.py: off the path, so numba's optional ``import coverage`` finds the
# real package (or none), not the benchmark script
sys.path[0] = str(ROOT)
SAMPLES = {
    "arch": (
        "arch.bag",
        ["--cloud-topic", "/lidar/points", "--bridge-topic", "/lidar/bridge_points"],
    ),
    "box_girder": ("box_girder.mcap", ["--bridge-label-field", "label", "--bridge-label", "1"]),
}


REAL = ROOT.parent / "shared" / "real-logs" / "geb079.bt"
BRIDGES = ("arch", "box_girder", "covered", "iron_truss", "steel")
LABELS = ["--bridge-label-field", "label", "--bridge-label", "1"]


def gatsbi(*args: str, cwd: Path = ROOT) -> subprocess.CompletedProcess[str]:
    r = subprocess.run(
        [sys.executable, "-m", "gatsbi_cli", *args], capture_output=True, text=True, cwd=cwd
    )
    if r.returncode != 0:
        raise SystemExit(f"gatsbi {' '.join(args)} failed ({r.returncode}):\n{r.stderr}")
    return r


def prepare(
    name: str, work: Path, fresh: bool, plan_opts: list[str], solve_mode: str
) -> dict[str, Path]:
    log, map_opts = SAMPLES[name]
    d = work / name
    d.mkdir(parents=True, exist_ok=True)
    files = {k: d / f"site.{k}" for k in ("gmap", "gtsp", "tour")}
    steps = [
        ("gmap", ["map", str(ROOT / "sample_data" / log), *map_opts, "-o", str(files["gmap"])]),
        ("gmap", ["segment", str(files["gmap"]), "-o", str(files["gmap"])]),
        ("gtsp", ["plan", str(files["gmap"]), *plan_opts, "-o", str(files["gtsp"])]),
        ("tour", ["solve", str(files["gtsp"]), "--mode", solve_mode, "-o", str(files["tour"])]),
    ]
    if fresh or not files["tour"].is_file():
        for _, args in steps:
            t = time.perf_counter()
            gatsbi(*args)
            print(f"  [{name}] gatsbi {args[0]}: {time.perf_counter() - t:.1f} s", file=sys.stderr)
    return files


def bench_one(name: str, files: dict[str, Path], repeat: int, seed: int) -> dict[str, object]:
    from gatsbi_cli.gtsp import read_tour
    from gatsbi_cli.inspect import read_plan
    from gatsbi_cli.motion import RouteConfig, route_tour
    from gatsbi_cli.sitemap import SiteMap

    t = time.perf_counter()
    sm = SiteMap.load(files["gmap"])
    plan = read_plan(files["gtsp"])
    tour = read_tour(files["tour"]).tour
    load_s = time.perf_counter() - t
    times = []
    route = None
    for _ in range(repeat):
        t = time.perf_counter()
        route = route_tour(sm, plan, tour, RouteConfig(seed=seed))
        times.append(time.perf_counter() - t)
    assert route is not None
    t = time.perf_counter()
    out = files["tour"].with_suffix(".route")
    r = gatsbi(
        "route",
        str(files["tour"]),
        "--map",
        str(files["gmap"]),
        "-o",
        str(out),
        "--json",
        "--seed",
        str(seed),
    )
    cli_s = time.perf_counter() - t
    s = route.summary
    return {
        "flight": name,
        "vertices": plan.instance.n,
        "clusters": plan.instance.m,
        "photos": s["photos"],
        "legs_planned": s["legs_planned"],
        "legs_rrt": s["legs_replanned"],
        "legs_over_dd": s["legs_over_dd"],
        "resolves": s["resolves"],
        "dropped": len(s["dropped"]),
        "tour_m": s["tour_length_m"],
        "flown_m": s["flown_length_m"],
        "stage_s": round(min(times), 2),
        "grid_s": s["time_grid_s"],
        "legs_s": s["time_planning_s"],
        "solve_s": s["time_solve_s"],
        "check_s": s["time_check_s"],
        "load_s": round(load_s, 2),
        "cli_wall_s": round(cli_s, 2),
        "cli_leaked": "leaked" in r.stderr,
    }


def export_ref(ref: str, work: Path) -> Path:
    """The tree of git revision ``ref`` under ``work`` (``git archive``), for side-by-side runs;
    ``ref`` may also be a folder holding such a tree."""
    if (Path(ref) / "gatsbi_cli").is_dir():
        return Path(ref).resolve()
    sha = subprocess.run(
        ["git", "-C", str(ROOT), "rev-parse", "--short", ref], capture_output=True, text=True
    ).stdout.strip()
    if not sha:
        raise SystemExit(f"--baseline {ref!r}: no such git revision")
    d = work / f"tree-{sha}"
    if not (d / "gatsbi_cli").is_dir():
        d.mkdir(parents=True, exist_ok=True)
        arc = subprocess.run(["git", "-C", str(ROOT), "archive", sha], capture_output=True)
        subprocess.run(["tar", "-x", "-C", str(d)], input=arc.stdout, check=True)
    return d


def _load() -> str:
    return os.getloadavg().__repr__()


def bench_real(work: Path, trees: list[tuple[str, Path]]) -> list[dict[str, object]]:
    """The issue's geb079.bt commands per code tree; the route stage timed as a subprocess."""
    rows = []
    for label, tree in trees:
        d = work / "geb079" / label
        d.mkdir(parents=True, exist_ok=True)
        f = {k: d / f"site.{k}" for k in ("gmap", "gtsp", "tour", "route")}
        steps = [
            ["segment", str(REAL), "--box", "-5,-5,0:5,5,2", "-o", str(f["gmap"])],
            ["plan", str(f["gmap"]), "--model", "paper", "--view", "0.5:3", "--clearance", "0.3"]
            + ["--start", "0,0,1", "--inspect-res", "1", "-o", str(f["gtsp"])],
            ["solve", str(f["gtsp"]), "-o", str(f["tour"])],
        ]
        times = {}
        for args in steps:
            t = time.perf_counter()
            gatsbi(*args, cwd=tree)
            times[args[0] + "_s"] = round(time.perf_counter() - t, 1)
        load = _load()
        t = time.perf_counter()
        r = gatsbi(
            "route", str(f["tour"]), "--map", str(f["gmap"]), "--clearance", "0.3", "-o",
            str(f["route"]), "--json", cwd=tree,
        )  # fmt: skip
        wall = time.perf_counter() - t
        s = json.loads(r.stdout)
        plan = json.loads((d / "site.gtsp.json").read_text())["counts"]
        rows.append(
            {
                "code": label,
                "inspectable": plan["inspectable"],
                "vertices": plan["vertices"],
                **times,
                "route_s": round(wall, 1),
                "legs": s["legs_planned"],
                "legs_none": s["legs_forbidden"],
                "legs_proved": s.get("legs_no_path_proved", "-"),
                "resolves": s["resolves"],
                "dropped": len(s["dropped"]),
                "photos": s["photos"],
                "load": load,
            }
        )
    return rows


def _min_leg_clearance(mission: Path, truth: Path) -> float:
    """Smallest distance from the written mission's legs to the true bridge and obstacles."""
    sys.path.append(str(ROOT / "bench"))
    import safety  # bench/safety.py

    from gatsbi_cli.sim import World

    world = World.load(truth)
    pos = safety.mission_positions(mission, world)
    return float(safety.leg_clearances(world, pos, (0, 1)).min())


def bench_sims(
    work: Path, trees: list[tuple[str, Path]], bridges: list[str]
) -> list[dict[str, object]]:
    """``gatsbi sim`` per bridge type, then ``gatsbi run`` (defaults) per code tree, in turn."""
    rows = []
    for b in bridges:
        log, truth = work / "sims" / f"{b}.mcap", work / "sims" / f"{b}_truth.npz"
        if not truth.is_file():
            log.parent.mkdir(parents=True, exist_ok=True)
            gatsbi("sim", "--bridge", b, "-o", str(log), "--truth", str(truth))
        for label, tree in trees:
            out = work / "runs" / label / b
            if out.exists():
                shutil.rmtree(out)
            load = _load()
            t = time.perf_counter()
            gatsbi("run", str(log), *LABELS, "--truth", str(truth), "-o", str(out), cwd=tree)
            wall = time.perf_counter() - t
            rep = json.loads((out / "report.json").read_text())
            cov = rep["coverage"]["truth"]
            rows.append(
                {
                    "bridge": b,
                    "code": label,
                    "run_s": round(wall, 1),
                    "route_s": rep["stages_s"].get("route"),
                    "plan_s": rep["stages_s"].get("plan"),
                    "coverage": round(100 * float(cov["fraction"]), 2),
                    "photos": rep["route"]["photos"],
                    "min_leg_m": round(_min_leg_clearance(out / "mission.plan", truth), 3),
                    "load": load,
                }
            )
            print(json.dumps(rows[-1]), file=sys.stderr)
    return rows


def print_rows(rows: list[dict[str, object]]) -> None:
    cols = list(rows[0]) if rows else []
    print("  ".join(f"{c:>12}" for c in cols))
    for row in rows:
        print("  ".join(f"{str(row[c]):>12}" for c in cols))


def main() -> None:
    ap = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    ap.add_argument("--work", type=Path, default=Path("/tmp/gatsbi-bench-route"))
    ap.add_argument("--only", choices=sorted(SAMPLES), action="append")
    ap.add_argument("--fresh", action="store_true", help="rebuild map/plan/tour")
    ap.add_argument("--repeat", type=int, default=1)
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument(
        "--plan-opts",
        default="--view 2:10 --inspect-res 2",
        help="options of 'gatsbi plan' (default: 2 m inspection cells, so 'gatsbi solve' stays short)",
    )
    ap.add_argument("--solve-mode", default="fast")
    ap.add_argument("--real", action="store_true", help="the geb079.bt case instead")
    ap.add_argument("--sims", action="store_true", help="gatsbi run on every sim bridge instead")
    ap.add_argument("--bridges", default=",".join(BRIDGES), help="with --sims: which types")
    ap.add_argument("--baseline", metavar="REF", help="also run git revision REF, side by side")
    ap.add_argument("--json", action="store_true")
    a = ap.parse_args()
    if a.real or a.sims:
        trees = [("this", ROOT)]
        if a.baseline:
            tree = export_ref(a.baseline, a.work)
            trees.insert(0, (tree.name if Path(a.baseline).is_dir() else a.baseline, tree))
        rows = (
            bench_real(a.work, trees) if a.real else bench_sims(a.work, trees, a.bridges.split(","))
        )
        if a.json:
            print(json.dumps(rows, indent=1))
            return
        print_rows(rows)
        key, limit = ("route_s", 60.0) if a.real else ("run_s", 120.0)
        for row in rows:
            verdict = "OK" if float(row[key]) <= limit else "OVER"  # type: ignore[arg-type]
            what = row.get("bridge", "geb079")
            print(f"{what} [{row['code']}]: {key} {row[key]} s (target <= {limit:g} s: {verdict})")
        return
    rows = []
    for name in a.only or sorted(SAMPLES):
        if not (ROOT / "sample_data" / SAMPLES[name][0]).is_file():
            print(f"skip {name}: sample_data/{SAMPLES[name][0]} absent", file=sys.stderr)
            continue
        files = prepare(name, a.work, a.fresh, a.plan_opts.split(), a.solve_mode)
        rows.append(bench_one(name, files, a.repeat, a.seed))
    if a.json:
        print(json.dumps(rows, indent=1))
        return
    print_rows(rows)
    for row in rows:
        verdict = "OK" if float(row["stage_s"]) <= 10.0 else "OVER"  # type: ignore[arg-type]
        print(f"{row['flight']}: route stage {row['stage_s']} s (target <= 10 s: {verdict})")


if __name__ == "__main__":
    main()

"""Stage time of ``gatsbi route`` on the sample flights.

For each sample log the upstream artifacts (map, segmented map, plan, tour) are made once with
the real CLI into a work folder (kept between runs; ``--fresh`` rebuilds them), then the route
stage is timed twice: in-process (``route_tour``, the stage alone) and as a ``gatsbi route``
subprocess (wall time including interpreter start and imports). Target: <= 10 s per flight.

    python bench/route.py                       # both sample flights
    python bench/route.py --only arch --repeat 3
    python bench/route.py --plan-opts "--view 2:10"   # the plan's defaults (large instance)
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
SAMPLES = {
    "arch": (
        "arch.bag",
        ["--cloud-topic", "/lidar/points", "--bridge-topic", "/lidar/bridge_points"],
    ),
    "box_girder": ("box_girder.mcap", ["--bridge-label-field", "label", "--bridge-label", "1"]),
}


def gatsbi(*args: str) -> subprocess.CompletedProcess[str]:
    r = subprocess.run(
        [sys.executable, "-m", "gatsbi_cli", *args], capture_output=True, text=True, cwd=ROOT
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
    ap.add_argument("--json", action="store_true")
    a = ap.parse_args()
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
    cols = list(rows[0]) if rows else []
    print("  ".join(f"{c:>12}" for c in cols))
    for row in rows:
        print("  ".join(f"{str(row[c]):>12}" for c in cols))
    for row in rows:
        verdict = "OK" if float(row["stage_s"]) <= 10.0 else "OVER"  # type: ignore[arg-type]
        print(f"{row['flight']}: route stage {row['stage_s']} s (target <= 10 s: {verdict})")


if __name__ == "__main__":
    main()

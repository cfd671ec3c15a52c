"""The GATSBI paper's studies on the five sim bridges, through ``gatsbi_cli.sim.online``.

    python bench/paper.py run    --bridge box_girder --planner gatsbi [--front] [--rpt 60]
    python bench/paper.py table  [--bridges arch,box_girder,...] [--budget-min 30]
    python bench/paper.py rpt    [--bridges box_girder] [--rpts 15,30,60,120]
    python bench/paper.py cracks [--bridges ...] [--trials 10000] [--cached]
    python bench/paper.py all    (table, rpt and cracks; each simulation flown once)

Every simulation writes ``OUT/<bridge>_<planner>[_front][_rpt<R>]/`` (the whole
``gatsbi simulate`` output plus ``summary.json`` and ``inspected_keys.npy``); a study reuses a
run whose ``summary.json`` exists, so runs can be flown one by one (``run``) and the tables made
afterwards. ``table``: both planners per bridge: inspected share of the inspectable voxels (the
paper's metric), share of their true surface seen through the camera model, flight distance and
time, wall time, median and slowest replanning round (wall and CPU seconds), the closest
approach to the true mesh and the flown legs under 1 m. ``rpt``: flight distance and wall time
per replanning time. ``cracks``: cracks on 10 % of the true bridge-surface voxels, ``--trials``
trials, each at a random point of the true surface in its voxel, found = a photo of the flight's
``flown.plan`` (read back: position, heading, gimbal pitch) sees that point through the judge's
camera (70 x 55 deg, 2-10 m, incidence under 60 deg, first ray hit), on all of the true bridge
surface, on its exposed part (not covered by other geometry) and on its inspectable part (seen
within the band and incidence limit from a known free voxel of the final map at least 1 m from
the mesh); beside them two map models: true-surface voxels by map key (found = the map voxel
of the same key was inspected) and the paper's, read literally (cracks on the final map's bridge
voxels, found = the voxel is in V_BI: the planner's own bookkeeping); GATSBI with the gimbal and with the paper's fixed front
camera (gimbal pitch 0:0), and the frontier explorer (its camera faces the travel direction,
level). The tables are printed as Markdown, with the load average before and after.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

# the repository root, not bench/ (whose coverage.py would shadow the coverage package numba imports)
sys.path[0] = str(Path(__file__).resolve().parents[1])

KINDS = ("arch", "box_girder", "covered", "iron_truss", "steel")


def tag(kind: str, planner: str, front: bool, rpt: float) -> str:
    return f"{kind}_{planner}" + ("_front" if front else "") + ("" if rpt == 60 else f"_rpt{rpt:g}")


def run_one(
    out: Path, kind: str, planner: str, front: bool, rpt: float, budget_min: float
) -> dict[str, object]:
    """One simulation (cached under ``out/<tag>``); returns its summary."""
    d = out / tag(kind, planner, front, rpt)
    if (d / "summary.json").exists():
        return json.loads((d / "summary.json").read_text())
    from gatsbi_cli.sim import make_world
    from gatsbi_cli.sim.online import OnlineConfig, simulate_online, write_outputs

    world = make_world(kind, seed=0)
    kw: dict[str, object] = {"planner": planner, "rpt": rpt, "budget_s": budget_min * 60.0}
    if front:
        kw["gimbal_pitch"] = (0.0, 0.0)
    cfg = OnlineConfig(**kw)  # type: ignore[arg-type]
    t0 = time.perf_counter()
    name = d.name
    res = simulate_online(world, cfg, say=lambda m: print(f"  [{name}] {m}", file=sys.stderr))
    write_outputs(res, world, str(d), score_truth=True)
    s = res.summary()
    s["bench_wall_s"] = round(time.perf_counter() - t0, 1)
    s["load_avg_end"] = os.getloadavg()[0]
    np.save(d / "inspected_keys.npy", res.inspected_keys)
    (d / "summary.json").write_text(json.dumps(s, indent=1) + "\n")
    return s


def _row(cells: list[object]) -> str:
    return "| " + " | ".join(str(c) for c in cells) + " |"


def _f(s: dict[str, object], key: str, scale: float = 1.0, fmt: str = ".1f") -> str:
    v = s.get(key)
    return "n/a" if not isinstance(v, (int, float)) else format(scale * float(v), fmt)


#: flight minutes at which the exploration curves are compared
CURVE_MIN = (5.0, 10.0, 20.0)


def known_at(d: Path, minutes: tuple[float, ...] = CURVE_MIN, key: str = "env_known") -> str:
    """Environment voxels known (millions) after each of ``minutes`` of flight, from the run's
    ``report.json`` curve ('-' past the end of the flight); ``key="site_known"``: those in the
    site box (the bridge's box plus the explorer's margin)."""
    try:
        curve = json.loads((d / "report.json").read_text())["curve"]
    except (OSError, KeyError, ValueError):
        return "n/a"
    t = np.array([c["t"] for c in curve], dtype=np.float64)
    if any(key not in c for c in curve):
        return "n/a"
    k = np.array([c[key] for c in curve], dtype=np.float64)
    out = []
    for m in minutes:
        i = np.searchsorted(t, 60.0 * m, side="right") - 1
        out.append("-" if 60.0 * m > t[-1] or i < 0 else f"{k[i] / 1e6:.2f}")
    return " / ".join(out)


def table(args: argparse.Namespace) -> None:
    head = ["bridge", "planner", "inspected (% inspectable voxels)", "true surface seen (%)"]
    head += ["safe true surface seen (%)", "known voxels (M) at " + " / ".join(
        f"{m:g}" for m in CURVE_MIN) + " min"]  # fmt: skip
    head += ["known in the site box (M) at the same times"]
    head += ["flight (m)", "flight (min)", "rounds", "replan median / max (s)"]
    head += ["max replan CPU (s)", "wall (min)", "closest (m)", "legs < 1 m", "stop"]
    print(_row(head))
    print(_row(["---"] * len(head)))
    for kind in args.bridges.split(","):
        for planner in ("gatsbi", "frontier"):
            d = Path(args.out) / tag(kind, planner, False, args.rpt)
            if args.cached and not (d / "summary.json").exists():
                continue
            s = run_one(Path(args.out), kind, planner, False, args.rpt, args.budget_min)
            print(
                _row(
                    [
                        kind,
                        planner,
                        _f(s, "inspected_fraction", 100),
                        _f(s, "true_inspectable_surface_fraction", 100),
                        _f(s, "true_safe_surface_seen_fraction", 100),
                        known_at(d),
                        known_at(d, key="site_known"),
                        _f(s, "flown_m", fmt=".0f"),
                        _f(s, "flight_s", 1 / 60),
                        s["rounds"],
                        _f(s, "median_replan_s") + " / " + _f(s, "max_replan_s"),
                        _f(s, "max_replan_cpu_s"),
                        _f(s, "wall_s", 1 / 60),
                        _f(s, "min_true_clearance_m", fmt=".2f"),
                        s["legs_below_1m"],
                        str(s["stop_reason"]).split(";")[0].split(" (")[0],
                    ]
                ),
                flush=True,
            )
    keep_up(args)


def _curve(d: Path, key: str) -> tuple[NDArray[np.float64], NDArray[np.float64]] | None:
    try:
        curve = json.loads((d / "report.json").read_text())["curve"]
    except (OSError, KeyError, ValueError):
        return None
    if not curve or any(key not in c for c in curve):
        return None
    t = np.array([c["t"] for c in curve], dtype=np.float64)
    return t, np.array([c[key] for c in curve], dtype=np.float64)


def _at(c: tuple[NDArray[np.float64], NDArray[np.float64]], minutes: float) -> float:
    """The curve's value after ``minutes`` of flight (its last value past the end: a flight that
    ended keeps what it knew)."""
    t, k = c
    i = np.searchsorted(t, 60.0 * minutes, side="right") - 1
    return float(k[max(i, 0)])


def keep_up(args: argparse.Namespace) -> None:
    """The frontier explorer's known voxels as a share of GATSBI's after the same flight time,
    in the whole map and in the site box (the paper's exploration curve: does it keep up?)."""
    head = ["bridge"] + [f"frontier / gatsbi, whole map, {m:g} min" for m in CURVE_MIN]
    head += [f"in the site box, {m:g} min" for m in CURVE_MIN]
    rows = []
    for kind in args.bridges.split(","):
        ds = [Path(args.out) / tag(kind, p, False, args.rpt) for p in ("gatsbi", "frontier")]
        cells = [kind]
        for key in ("env_known", "site_known"):
            g, f = (_curve(d, key) for d in ds)
            for m in CURVE_MIN:
                cells.append("n/a" if g is None or f is None else f"{_at(f, m) / _at(g, m):.2f}")
        rows.append(cells)
    if all(set(r[1:]) == {"n/a"} for r in rows):
        return
    print()
    print(_row(head))
    print(_row(["---"] * len(head)))
    for r in rows:
        print(_row(r))


def rpt(args: argparse.Namespace) -> None:
    head = ["bridge", "RPT (s)", "inspected (%)", "flight (m)", "flight (min)", "rounds"]
    head += ["wall (min)"]
    print(_row(head))
    print(_row(["---"] * len(head)))
    for kind in args.bridges.split(","):
        for r in (float(v) for v in args.rpts.split(",")):
            s = run_one(Path(args.out), kind, "gatsbi", False, r, args.budget_min)
            print(
                _row(
                    [
                        kind,
                        f"{r:g}",
                        _f(s, "inspected_fraction", 100),
                        _f(s, "flown_m", fmt=".0f"),
                        _f(s, "flight_s", 1 / 60),
                        s["rounds"],
                        _f(s, "wall_s", 1 / 60),
                    ]
                ),
                flush=True,
            )


def cracks(args: argparse.Namespace) -> None:
    from gatsbi_cli.mission.score import MissionPhotos, mission_photos, world_geo
    from gatsbi_cli.sim import World, make_world
    from gatsbi_cli.sim.online import (
        OnlineConfig,
        crack_study,
        crack_study_map,
        crack_study_surface,
    )
    from gatsbi_cli.sitemap import SiteMap

    head = ["bridge", "planner / camera", "photos", "true surface seen (%)"]
    head += ["cracks found: all true surface (mean +- std %)", "exposed surface"]
    head += ["inspectable surface (1 m rule)", "true-surface voxels by map key"]
    head += ["the map's bridge voxels (the paper's)", "study (s)"]
    print(_row(head))
    print(_row(["---"] * len(head)))
    runs = (
        ("gatsbi, gimbal", "gatsbi", False),
        ("gatsbi, front camera", "gatsbi", True),
        ("frontier, front camera", "frontier", False),
    )
    for kind in args.bridges.split(","):
        world = make_world(kind, seed=0)
        for name, planner, front in runs:
            d = Path(args.out) / tag(kind, planner, front, args.rpt)
            if args.cached and not (d / "summary.json").exists():
                continue
            run_one(Path(args.out), kind, planner, front, args.rpt, args.budget_min)
            keys = np.load(d / "inspected_keys.npy")
            res = OnlineConfig().res
            t0 = time.perf_counter()
            # the photos as written in the flight's mission file, read back (heading, gimbal)
            flown = World.load(d / "world.npz")
            geo = world_geo(flown)
            assert geo is not None
            if (d / "flown.plan").exists():
                photos = mission_photos(d / "flown.plan", geo)
            else:  # a flight without photos writes no mission
                photos = MissionPhotos(np.zeros((0, 3)), np.zeros(0), np.zeros(0), np.zeros((0, 3)))
            sm = SiteMap.load(d / "site.gmap")
            c = crack_study_surface(world, photos, res, trials=args.trials, sm=sm, spacing=res / 2)
            dt = time.perf_counter() - t0
            k = crack_study(world, keys, res, trials=args.trials)
            km = crack_study_map(sm, keys, trials=args.trials)

            def pm(doc: dict[str, float | int], pre: str = "") -> str:
                return _f(doc, pre + "found_mean", 100) + " +- " + _f(doc, pre + "found_std", 100)

            cells = [kind, name, c["photos"], _f(c, "seen_surface_fraction", 100)]
            cells += [pm(c), pm(c, "exposed_"), pm(c, "inspectable_"), pm(k), pm(km), f"{dt:.1f}"]
            print(_row(cells), flush=True)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    ap.add_argument("study", choices=("run", "table", "rpt", "cracks", "all"))
    ap.add_argument("--bridges", default=",".join(KINDS))
    ap.add_argument("--bridge", default="box_girder", help="run: the bridge")
    ap.add_argument("--planner", default="gatsbi", help="run: gatsbi | frontier")
    ap.add_argument("--front", action="store_true", help="run: the fixed front camera (0:0)")
    ap.add_argument("--rpts", default="15,30,60,120")
    ap.add_argument("--rpt", type=float, default=60.0)
    ap.add_argument("--budget-min", type=float, default=30.0)
    ap.add_argument("--trials", type=int, default=10000)
    ap.add_argument("-o", "--out", default="bench/out/paper")
    ap.add_argument(
        "--cached", action="store_true", help="table, cracks: only the runs already flown"
    )
    args = ap.parse_args()
    Path(args.out).mkdir(parents=True, exist_ok=True)
    print(f"load average at start: {os.getloadavg()[0]:.2f}", file=sys.stderr)
    if args.study == "run":
        s = run_one(
            Path(args.out), args.bridge, args.planner, args.front, args.rpt, args.budget_min
        )
        print(json.dumps(s))
    elif args.study == "all":
        table(args)
        rpt(args)
        cracks(args)
    else:
        {"table": table, "rpt": rpt, "cracks": cracks}[args.study](args)
    print(f"load average at end: {os.getloadavg()[0]:.2f}", file=sys.stderr)


if __name__ == "__main__":
    main()

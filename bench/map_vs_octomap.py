"""Benchmark: gatsbi's occupancy grid against the real OctoMap library on the same scans.

    python bench/map_vs_octomap.py [--log sample_data/box_girder.mcap] [--quick]

The log's scans are placed in the map frame once (gatsbi.logs) and saved; then each mapper runs
in its own child process (clean peak RSS) and inserts every scan: ours through
``OccupancyGrid.insert_scan``, OctoMap through octomap-python's ``insertPointCloud(points,
origin, maxrange)`` (single-threaded C++; its Python loop copying points into a Pointcloud is
part of its cost, as it is for any Python caller). Reported per configuration: points/s of
both and the ratio; peak RSS growth while mapping (the high-water mark is reset after set-up,
so imports, the scans and numba's compiled code are not counted) and the map structure's own
size (our blocks + hash, OctoMap's ``memoryUsage()``); and the agreement: the same known
voxels, the same free/occupied state and bit-identical log-odds. Compile time is measured in
fresh processes with an empty numba cache (cold) and again with the cache filled.

End to end: the whole ``gatsbi map LOG --res R --max-range M`` command (interpreter start,
imports, cached kernels, reading and placing every scan, mapping, writing the ``.gmap``) runs as
a child too, after one untimed run that fills the numba cache, and its points per CPU-second are
set beside OctoMap's insertion alone (``e2e`` columns; targets: 5x at 0.2 m / 30 m, 10x at 0.5 m
/ 40 m). Every round runs each mapper and then the command, one after the other, so both sides
of a ratio meet the machine in the same minute; the best round of each side makes the headline
ratio, and each round's own ratio is printed too. With ``--quick`` OctoMap sees every 4th scan
and the command all of them, so the ratio is of points per second, not of times.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
# this checkout's gatsbi_cli, not bench/ siblings (bench/coverage.py would shadow numba's import)
if sys.path and Path(sys.path[0]).resolve() == ROOT / "bench":
    sys.path[0] = str(ROOT)
CONFIGS = [(0.2, 30.0), (0.5, 40.0)]


# -- child processes ---------------------------------------------------------------------------
def _status() -> dict[str, int]:
    out = {}
    with open("/proc/self/status") as fh:
        for line in fh:
            k, _, v = line.partition(":")
            if k in ("VmRSS", "VmHWM"):
                out[k] = int(v.split()[0]) * 1024
    return out


def _reset_peak() -> bool:
    try:
        with open("/proc/self/clear_refs", "w") as fh:
            fh.write("5")
        return True
    except OSError:
        return False


def _load_scans(path: str) -> list[tuple[np.ndarray, np.ndarray]]:
    z = np.load(path)
    pts, off, origins = z["points"], z["offsets"], z["origins"]
    return [(pts[off[i] : off[i + 1]], origins[i]) for i in range(len(origins))]


def worker(kind: str, scans_path: str, res: float, max_range: float, dump: str) -> None:
    scans = _load_scans(scans_path)
    n_points = sum(len(p) for p, _ in scans)
    if kind in ("ours", "ours2"):
        from gatsbi_cli.grid.occupancy import OccupancyGrid

        threads = 2 if kind == "ours2" else 1
        OccupancyGrid(res, max_range=max_range, threads=threads).insert_scan(
            scans[0][0][:10], scans[0][1]
        )  # load kernels
        base = _status()["VmRSS"]
        reset = _reset_peak()
        g = OccupancyGrid(res, max_range=max_range, threads=threads)
        t0, c0 = time.perf_counter(), time.process_time()
        for p, o in scans:
            g.insert_scan(p, o)
        dt, cpu = time.perf_counter() - t0, time.process_time() - c0
        peak = _status()["VmHWM"]
        keys, vals = g.to_arrays()
        structure = g.nbytes
    else:
        import octomap

        base = _status()["VmRSS"]
        reset = _reset_peak()
        t = octomap.OcTree(res)
        t0, c0 = time.perf_counter(), time.process_time()
        for p, o in scans:
            t.insertPointCloud(p, o, maxrange=max_range)
        dt, cpu = time.perf_counter() - t0, time.process_time() - c0
        peak = _status()["VmHWM"]
        structure = int(t.memoryUsage())
        keys, vals = _octomap_voxels(t, res)
    np.savez(dump, keys=keys, vals=vals)
    print(
        json.dumps(
            {
                "kind": kind,
                "points": n_points,
                "scans": len(scans),
                "time_s": dt,
                "cpu_s": cpu,
                "pts_per_s": n_points / dt,
                "pts_per_cpu_s": n_points / cpu,
                "rss_growth": peak - base if reset else None,
                "rss_peak": peak,
                "structure_bytes": structure,
                "known": len(keys),
            }
        )
    )


def _octomap_voxels(tree: Any, res: float) -> tuple[np.ndarray, np.ndarray]:
    rows = [
        (*leaf.getCoordinate(), leaf.getDepth(), leaf.getValue()) for leaf in tree.begin_leafs()
    ]
    a = np.asarray(rows, dtype=np.float64).reshape(-1, 5)
    ks, vs = [], []
    for depth in np.unique(a[:, 3]):
        sel = a[:, 3] == depth
        n = 1 << (16 - int(depth))
        base = np.floor((a[sel, :3] - n * res / 2) / res + 0.5).astype(np.int64)
        g = np.arange(n)
        off = np.stack(np.meshgrid(g, g, g, indexing="ij"), axis=-1).reshape(-1, 3)
        ks.append((base[:, None, :] + off[None]).reshape(-1, 3))
        vs.append(np.repeat(a[sel, 4].astype(np.float32), len(off)))
    keys = np.concatenate(ks)
    vals = np.concatenate(vs)
    order = np.lexsort((keys[:, 2], keys[:, 1], keys[:, 0]))
    return keys[order].astype(np.int32), vals[order]


def compile_worker() -> None:
    t0 = time.perf_counter()
    from gatsbi_cli.grid.occupancy import OccupancyGrid

    g = OccupancyGrid(0.5, max_range=10.0)
    g.insert_scan(np.array([[1.0, 2.0, 3.0]]), np.zeros(3))
    g.logodds_at(np.zeros((1, 3)))
    print(json.dumps({"first_call_s": time.perf_counter() - t0}))


# -- parent ----------------------------------------------------------------------------------
def _child(args: list[str], env: dict[str, str] | None = None) -> dict[str, Any]:
    r = subprocess.run(
        [sys.executable, __file__, *args], capture_output=True, text=True, cwd=ROOT, env=env
    )
    if r.returncode != 0:
        sys.exit(f"child {args[:2]} failed:\n{r.stderr}")
    return json.loads(r.stdout.strip().splitlines()[-1])


def end_to_end(
    log: Path, cloud_topic: str | None, res: float, max_range: float, out: Path, env: dict[str, str]
) -> dict[str, Any]:
    """The whole ``gatsbi map`` command in a child: wall and CPU seconds (user + system)."""
    import resource

    cmd = [sys.executable, "-m", "gatsbi_cli", "-q", "map", str(log), "--res", str(res)]
    cmd += ["--max-range", str(max_range), "-o", str(out), "--json"]
    if cloud_topic:
        cmd += ["--cloud-topic", cloud_topic]
    # as a user's install runs it: Python's bytecode cache written and used (a shell with
    # PYTHONDONTWRITEBYTECODE would recompile gatsbi's modules on every run)
    env = {k: v for k, v in env.items() if k != "PYTHONDONTWRITEBYTECODE"}
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    t0 = time.perf_counter()
    r = subprocess.run(cmd, capture_output=True, text=True, cwd=ROOT, env=env)
    wall = time.perf_counter() - t0
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    if r.returncode != 0:
        sys.exit(f"gatsbi map failed:\n{r.stderr}")
    doc = json.loads(r.stdout)
    cpu = (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)
    return {
        "wall_s": wall,
        "cpu_s": cpu,
        "points": int(doc["points"]),
        "known": int(doc["known"]),
        "pts_per_s": doc["points"] / wall,
        "pts_per_cpu_s": doc["points"] / cpu,
        "gmap_bytes": out.stat().st_size,
    }


def extract_scans(log: Path, cloud_topic: str | None, every: int, out: Path) -> dict[str, Any]:
    from gatsbi_cli.logs import open_log

    pts, origins = [], []
    with open_log(log) as src:
        if cloud_topic is None:
            clouds = [t["name"] for t in src.describe()["topics"] if "PointCloud2" in t["type"]]
            cloud_topic = next((t for t in clouds if "bridge" not in t), None)
        for i, s in enumerate(src.iter_scans(cloud_topic=cloud_topic)):
            if i % every == 0:
                p = np.asarray(s.points, dtype=np.float64)
                pts.append(p[np.isfinite(p).all(axis=1)])
                origins.append(np.asarray(s.origin, dtype=np.float64))
    off = np.concatenate([[0], np.cumsum([len(p) for p in pts])])
    np.savez(out, points=np.concatenate(pts), offsets=off, origins=np.asarray(origins))
    return {
        "log": str(log),
        "cloud_topic": cloud_topic,
        "scans": len(origins),
        "points": int(off[-1]),
    }


def _pack(k: np.ndarray) -> np.ndarray:
    u = k.astype(np.int64) + 32768
    return u[:, 0] | (u[:, 1] << 16) | (u[:, 2] << 32)


def agreement(a: Path, b: Path) -> dict[str, Any]:
    za, zb = np.load(a), np.load(b)
    ka, va, kb, vb = za["keys"], za["vals"], zb["keys"], zb["vals"]
    pa, pb = _pack(ka), _pack(kb)
    common, ia, ib = np.intersect1d(pa, pb, assume_unique=True, return_indices=True)
    same_state = int(((va[ia] >= 0) == (vb[ib] >= 0)).sum())
    same_lo = int((va[ia] == vb[ib]).sum())
    union = len(pa) + len(pb) - len(common)
    return {
        "ours_known": len(pa),
        "octomap_known": len(pb),
        "only_ours": len(pa) - len(common),
        "only_octomap": len(pb) - len(common),
        "state_agreement": same_state / union if union else 1.0,
        "logodds_identical": same_lo / union if union else 1.0,
    }


def _backend(env: dict[str, str]) -> str:
    code = "from gatsbi_cli.grid.occupancy import kernel_paths; print(kernel_paths())"
    r = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, cwd=ROOT, env=env
    )
    return r.stdout.strip() or "?"


def _mb(b: float | None) -> str:
    return f"{b / 1e6:7.1f}MB" if b is not None else "      n/a"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument(
        "--log",
        type=Path,
        default=None,
        help="Log to take the scans from [default: the first sample log].",
    )
    ap.add_argument("--cloud-topic", default=None)
    ap.add_argument("--quick", action="store_true", help="Every 4th scan only.")
    ap.add_argument(
        "--repeat",
        type=int,
        default=1,
        help="Runs per mapper and configuration; the fastest counts.",
    )
    ap.add_argument(
        "--threads",
        type=int,
        choices=(1, 2),
        default=1,
        help="2: also run the two-thread variant (OccupancyGrid(threads=2)); compared on wall time.",
    )
    ap.add_argument(
        "--configs",
        default=",".join(f"{r:g}:{m:g}" for r, m in CONFIGS),
        help="Resolutions and max ranges, RES:RANGE,... [default: %(default)s].",
    )
    ap.add_argument("--json", action="store_true", help="Also print all figures as JSON.")
    ns = ap.parse_args()
    try:
        configs = [tuple(float(x) for x in c.split(":")) for c in ns.configs.split(",")]
        assert configs and all(len(c) == 2 and c[0] > 0 and c[1] > 0 for c in configs)
    except (ValueError, AssertionError):
        sys.exit(f"--configs {ns.configs!r}: expected RES:RANGE,... such as 0.5:40")
    log = ns.log or next(
        iter(
            sorted((ROOT / "sample_data").glob("*.mcap"))
            + sorted((ROOT / "sample_data").glob("*.bag"))
        ),
        None,
    )
    if log is None or not Path(log).exists():
        sys.exit("no log: pass --log PATH (sample_data/ has none)")
    log = Path(log).resolve()  # the children run in the checkout
    with tempfile.TemporaryDirectory(prefix="gatsbi-bench-") as tmp:
        t = Path(tmp)
        scans = t / "scans.npz"
        info = extract_scans(Path(log), ns.cloud_topic, 4 if ns.quick else 1, scans)
        print(
            f"log {info['log']} ({info['cloud_topic']}): {info['scans']} scans, {info['points']} points; load {os.getloadavg()[0]:.1f} on {os.cpu_count()} cores",
            flush=True,
        )
        env = dict(os.environ, NUMBA_CACHE_DIR=str(t / "numba-cache"))
        cold = _child(["--compile-worker"], env)["first_call_s"]
        cached = _child(["--compile-worker"], env)["first_call_s"]
        rows: list[dict[str, Any]] = []
        for res, mr in configs:
            r: dict[str, Any] = {"res": res, "max_range": mr}
            kinds = ("ours", "octomap", *(("ours2",) if ns.threads == 2 else ()))
            if not rows:  # fill the numba cache for the command (untimed)
                end_to_end(Path(log), info["cloud_topic"], res, mr, t / "warm.gmap", env)
            # rounds side by side in time: each round runs every mapper and then the command, so
            # a slower or faster minute of the machine reaches both sides of a ratio alike
            runs: dict[str, list[dict[str, Any]]] = {k: [] for k in (*kinds, "e2e")}
            for _ in range(ns.repeat):
                for kind in kinds:
                    args = ["--worker", kind, str(scans), str(res), str(mr)]
                    runs[kind].append(_child([*args, str(t / f"{kind}-{res}.npz")]))
                runs["e2e"].append(
                    end_to_end(Path(log), info["cloud_topic"], res, mr, t / "e2e.gmap", env)
                )
            for kind in kinds:
                r[kind] = max(runs[kind], key=lambda d: d["pts_per_cpu_s"])
                print(
                    f"  {kind:8s} {res} m / {mr:g} m: {r[kind]['pts_per_cpu_s']:,.0f} points per CPU-second"
                    f" ({r[kind]['pts_per_s']:,.0f} per wall-second)",
                    flush=True,
                )
            r["e2e"] = max(runs["e2e"], key=lambda d: d["pts_per_cpu_s"])
            r["e2e_rounds"] = [
                e["pts_per_cpu_s"] / c["pts_per_cpu_s"]
                for e, c in zip(runs["e2e"], runs["octomap"], strict=True)
            ]
            print(
                f"  gatsbi map {res} m / {mr:g} m (whole command): {r['e2e']['cpu_s']:.2f} CPU-s, "
                f"{r['e2e']['wall_s']:.2f} s wall, {r['e2e']['pts_per_cpu_s']:,.0f} points per CPU-second",
                flush=True,
            )
            r["agreement"] = agreement(t / f"ours-{res}.npz", t / f"octomap-{res}.npz")
            if ns.threads == 2:
                r["agreement_2t"] = agreement(t / f"ours2-{res}.npz", t / f"octomap-{res}.npz")
            rows.append(r)
    print(
        f"grid kernels ({_backend(env)}): import + first insert in a fresh process {cold:.2f} s "
        f"on an empty numba cache, {cached:.2f} s after"
    )
    hdr = f"{'res':>5} {'range':>5} | {'ours pts/s':>11} {'octomap pts/s':>13} {'ratio':>6} {'wall':>5} | {'ours RSS+':>9} {'oct RSS+':>9} {'mem':>5} | {'ours map':>9} {'oct tree':>9} | {'known':>9} {'state':>7} {'logodds':>7}"
    print(hdr)
    print("-" * len(hdr))
    for r in rows:
        o, c, a = r["ours"], r["octomap"], r["agreement"]
        mem = (
            o["rss_growth"] / c["rss_growth"]
            if o["rss_growth"] and c["rss_growth"]
            else float("nan")
        )
        print(
            f"{r['res']:>5} {r['max_range']:>5.0f} | {o['pts_per_cpu_s']:>11,.0f} {c['pts_per_cpu_s']:>13,.0f} {o['pts_per_cpu_s'] / c['pts_per_cpu_s']:>5.1f}x {o['pts_per_s'] / c['pts_per_s']:>4.1f}x | "
            f"{_mb(o['rss_growth'])} {_mb(c['rss_growth'])} {mem:>5.2f} | {_mb(o['structure_bytes'])} {_mb(c['structure_bytes'])} | "
            f"{a['ours_known']:>9,} {100 * a['state_agreement']:>6.2f}% {100 * a['logodds_identical']:>6.2f}%"
        )
    print()
    print(
        f"{'res':>5} {'range':>5} | {'gatsbi map, whole command':>27} | {'OctoMap insertion alone':>25} | {'e2e ratio':>9} {'target':>6} {'wall':>6} | {'.gmap':>8}"
    )
    for r in rows:
        e, c = r["e2e"], r["octomap"]
        target = 5.0 if r["res"] <= 0.2 else 10.0
        ratio = e["pts_per_cpu_s"] / c["pts_per_cpu_s"]
        print(
            f"{r['res']:>5} {r['max_range']:>5.0f} | {e['cpu_s']:>8.2f} CPU-s {e['pts_per_cpu_s']:>10,.0f} pts/s | "
            f"{c['cpu_s']:>7.2f} CPU-s {c['pts_per_cpu_s']:>9,.0f} pts/s | {ratio:>8.1f}x {target:>5.0f}x "
            f"{e['pts_per_s'] / c['pts_per_s']:>5.1f}x | {_mb(e['gmap_bytes'])}"
        )
        rounds = ", ".join(f"{x:.1f}x" for x in r["e2e_rounds"])
        print(
            f"{'':>11} | e2e ratio of each round (command and OctoMap run one after the other): {rounds}"
        )
    print(f"load average at the end: {os.getloadavg()[0]:.1f}")
    print(
        "pts/s = points per CPU-second of the mapping process (robust to other load; the ratio uses it), "
        "wall = the ratio on wall-clock time"
    )
    print(
        "ratio = our points/s over OctoMap's; mem = our peak RSS growth over OctoMap's; state/logodds = share of all known voxels (union) that agree"
    )
    for r in rows:
        if "ours2" in r:
            o2, o, c, a2 = r["ours2"], r["ours"], r["octomap"], r["agreement_2t"]
            print(
                f"two threads, {r['res']} m: {o2['pts_per_s']:,.0f} points per wall-second = "
                f"{o2['pts_per_s'] / o['pts_per_s']:.2f}x one thread, {o2['pts_per_s'] / c['pts_per_s']:.1f}x OctoMap "
                f"(wall); state agreement {100 * a2['state_agreement']:.2f}%, log-odds {100 * a2['logodds_identical']:.2f}%"
            )
    if ns.json:
        print(
            json.dumps(
                {"log": info, "compile": {"cold_s": cold, "cached_s": cached}, "rows": rows},
                indent=1,
            )
        )


if __name__ == "__main__":
    if len(sys.argv) > 1 and sys.argv[1] == "--worker":
        worker(sys.argv[2], sys.argv[3], float(sys.argv[4]), float(sys.argv[5]), sys.argv[6])
    elif len(sys.argv) > 1 and sys.argv[1] == "--compile-worker":
        compile_worker()
    else:
        main()

"""Benchmark of ``gatsbi plan`` (viewpoints + GTSP instance): time per stage and counts.

Cases:
- ``synthetic``: a deck-and-piers bridge of about 2,000 voxels at 0.5 m built directly as a
  SiteMap (known free space around it, a ground plane), at map resolution and --inspect-res 1.0;
- ``sample``: the sample logs in sample_data/ mapped with ``gatsbi map`` (bridge topic) and
  planned with --inspect-res 1.0 (skipped when sample_data/ or the mapper is absent);
- ``world``: when no sample log exists, helper worlds of gatsbi_cli.sim voxelized directly.

Usage: ``python bench/plan.py [--case synthetic|sample|world|all] [--repeat 2]``. Targets: <= 1 s
per sample bridge, <= 10 s for the 2,000-voxel bridge (warm: numba kernels cached on disk).
"""

from __future__ import annotations

import argparse
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from gatsbi_cli.inspect import ViewConfig, plan_viewpoints, write_plan  # noqa: E402
from gatsbi_cli.sitemap import (  # noqa: E402
    CLASS_BRIDGE,
    CLASS_FREE,
    CLASS_OBSTACLE,
    SiteMap,
    keys_of,
)


def box_map(
    bridge: np.ndarray,
    obstacle: np.ndarray,
    lo: np.ndarray,
    hi: np.ndarray,
    res: float,
    takeoff: tuple[float, float, float],
) -> SiteMap:
    """SiteMap: keys ``lo..hi`` known, ``bridge``/``obstacle`` keys ``(N, 3)`` occupied, rest free."""
    ax = [np.arange(a, b + 1) for a, b in zip(lo, hi, strict=True)]
    g = np.stack(np.meshgrid(*ax, indexing="ij"), axis=-1).reshape(-1, 3)
    lin = lambda k: np.ravel_multi_index(tuple((k - lo).T), tuple(hi - lo + 1))  # noqa: E731
    cls = np.full(len(g), CLASS_FREE, np.int8)
    lo_odds = np.full(len(g), -2.0, np.float32)
    ob = obstacle[np.all((obstacle >= lo) & (obstacle <= hi), axis=1)]
    br = bridge[np.all((bridge >= lo) & (bridge <= hi), axis=1)]
    cls[lin(ob)] = CLASS_OBSTACLE
    cls[lin(br)] = CLASS_BRIDGE
    lo_odds[cls != CLASS_FREE] = 2.0
    return SiteMap(
        res,
        g.astype(np.int32),
        lo_odds,
        classes=cls,
        segmented=True,
        takeoff=takeoff,
        source="synthetic",
    )


def synthetic_bridge(res: float = 0.5) -> SiteMap:
    """Deck 40 x 5 x 1 m at 8 m, railings, four piers, ground: 2,000 bridge voxels at 0.5 m."""
    s = round(1 / res)
    deck = [(i, j, k) for i in range(40 * s) for j in range(5 * s) for k in range(16, 16 + s)]
    rail = [(i, j, 16 + s) for i in range(0, 40 * s) for j in (0, 5 * s - 1)]
    piers = [
        (i, j, k)
        for c in (8, 16, 24, 32)
        for i in range(c * s, c * s + s)
        for j in range(2 * s, 3 * s)
        for k in range(0, 16)
    ]
    bridge = np.array(deck + rail + piers, dtype=np.int64)[:2000]
    lo = np.array([-12 * s, -12 * s, -1])
    hi = np.array([52 * s, 17 * s, 22 * s])
    ground = np.array(
        [(i, j, -1) for i in range(lo[0], hi[0] + 1) for j in range(lo[1], hi[1] + 1)]
    )
    return box_map(bridge, ground, lo, hi, res, takeoff=(-8.0, -8.0, 0.2))


def world_map(kind: str, res: float = 0.5) -> SiteMap:
    """A gatsbi_cli.sim world voxelized directly (surface samples; everything else known free)."""
    from gatsbi_cli.sim import LABEL_BRIDGE, make_world

    w = make_world(kind, seed=1)
    v, t, lab = np.asarray(w.vertices), np.asarray(w.triangles), np.asarray(w.labels)
    rng = np.random.default_rng(1)
    pts, is_bridge = [], []
    a, b, c = v[t[:, 0]], v[t[:, 1]], v[t[:, 2]]
    area = 0.5 * np.linalg.norm(np.cross(b - a, c - a), axis=1)
    for i in range(len(t)):
        k = int(np.ceil(area[i] / (res * res) * 8)) + 3
        u = rng.random((k, 2))
        flip = u.sum(1) > 1
        u[flip] = 1 - u[flip]
        pts.append(a[i] + u[:, :1] * (b[i] - a[i]) + u[:, 1:] * (c[i] - a[i]))
        is_bridge.append(np.full(k, lab[i] == LABEL_BRIDGE))
    p = np.concatenate(pts)
    br = np.concatenate(is_bridge)
    keys = keys_of(p, res)
    bk = np.unique(keys[br], axis=0)
    ok = np.unique(keys[~br], axis=0)
    span = np.ptp(bk, axis=0)
    lo = bk.min(0) - np.array([30, 30, 4]) - 0 * span
    hi = bk.max(0) + np.array([30, 30, 30])
    lo[2] = max(lo[2], ok[:, 2].min() if len(ok) else lo[2])
    takeoff_key = np.array([lo[0] + 4, lo[1] + 4, 0])
    col = ok[(ok[:, 0] == takeoff_key[0]) & (ok[:, 1] == takeoff_key[1])]
    z = (col[:, 2].max() + 1.2) * res if len(col) else (lo[2] + 2) * res
    return box_map(
        bk,
        ok,
        lo,
        hi,
        res,
        takeoff=((takeoff_key[0] + 0.5) * res, (takeoff_key[1] + 0.5) * res, float(z)),
    )


def sample_maps(tmp: Path) -> list[tuple[str, SiteMap, float]]:
    """Maps of the sample logs (mapped here; mapping time is reported, not counted)."""
    logs = sorted(
        p for p in (ROOT / "sample_data").glob("*") if p.suffix in (".bag", ".mcap") or p.is_dir()
    )
    if not logs:
        return []
    try:
        from gatsbi_cli.grid.mapping import MapConfig, build_map
    except ImportError as exc:
        print(f"sample: mapper unavailable ({exc}); skipped")
        return []
    out = []
    for log in logs:
        t0 = time.perf_counter()
        try:
            from gatsbi_cli.segment import SegmentConfig, segment_map

            cfg = MapConfig(
                res=0.5, cloud_topic="/lidar/points", bridge_label_field="label", bridge_labels=(1,)
            )
            sm = segment_map(build_map(log, cfg), SegmentConfig())
        except Exception as exc:  # a bench reports and goes on
            print(f"sample {log.name}: could not map/segment ({type(exc).__name__}: {exc})")
            continue
        out.append((log.name, sm, time.perf_counter() - t0))
    return out


def run(name: str, sm: SiteMap, cfg: ViewConfig, repeat: int, tmp: Path) -> None:
    best = None
    for _ in range(repeat):
        t0, c0 = time.perf_counter(), time.process_time()
        plan = plan_viewpoints(sm, cfg)
        t1, c1 = time.perf_counter(), time.process_time()
        write_plan(plan, tmp / "bench.gtsp")
        t2 = time.perf_counter()
        if best is None or t1 - t0 < best[0]:
            best = (t1 - t0, t2 - t1, plan, c1 - c0)
    assert best is not None
    total, wtime, plan, cpu = best
    c = plan.counts
    stages = " ".join(f"{k[:-2]}={v:.3f}" for k, v in c["time_s"].items() if k != "total_s")
    print(
        f"{name:<34} plan {total:6.3f} s wall, {cpu:6.3f} s cpu (write {wtime:5.2f} s) | bridge voxels {c['bridge_voxels']}, "
        f"clusters {c['clusters_to_inspect']}, inspectable {c['inspectable']}, uninspectable "
        f"{c['uninspectable']} {c['uninspectable_by_reason']}, candidates found {c['candidates_found']}, sight lines {c['sight_lines']}, "
        f"vertices {c['vertices']} ({c['weight_type']})\n{'':<34} stages: {stages}"
    )


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--case", default="all", choices=["synthetic", "sample", "world", "all"])
    ap.add_argument("--repeat", type=int, default=2)
    args = ap.parse_args()
    with tempfile.TemporaryDirectory() as d:
        tmp = Path(d)
        t0 = time.perf_counter()
        plan_viewpoints(synthetic_bridge(1.0), ViewConfig())  # warm the numba cache
        print(f"warm-up (kernel load/compile): {time.perf_counter() - t0:.2f} s")
        if args.case in ("synthetic", "all"):
            sm = synthetic_bridge()
            run("synthetic 2000 vox @0.5", sm, ViewConfig(), args.repeat, tmp)
            run(
                "synthetic 2000 vox @0.5 insp 1.0",
                sm,
                ViewConfig(inspect_res=1.0),
                args.repeat,
                tmp,
            )
        samples = sample_maps(tmp) if args.case in ("sample", "all") else []
        for name, sm, tmap in samples:
            print(f"sample {name}: mapped in {tmap:.1f} s (not counted)")
            run(f"sample {name} insp 1.0", sm, ViewConfig(inspect_res=1.0), args.repeat, tmp)
        if args.case == "world" or (args.case == "all" and not samples):
            for kind in ("arch", "box_girder"):
                try:
                    sm = world_map(kind)
                except ImportError as exc:
                    print(f"world {kind}: gatsbi_cli.sim unavailable ({exc})")
                    continue
                run(f"world {kind} insp 1.0", sm, ViewConfig(inspect_res=1.0), args.repeat, tmp)


if __name__ == "__main__":
    main()

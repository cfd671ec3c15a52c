"""Round by round diagnosis of ``gatsbi simulate`` on a sim bridge.

    python bench/online_rounds.py [--bridge box_girder] [--budget-min 60] [-o OUTDIR]

Flies exactly what ``bench/paper.py run`` flies (GATSBI, default options, seed 0) but drives
:class:`gatsbi_cli.sim.online.OnlineLoop` one round at a time and prints a JSON line per round:
flight seconds and metres, photos, new and total V_BI voxels, V_BN voxels left, the covering
plan's inspectable faces, the wall seconds of plan / solve / route / map update, the horizon's
legs (visited, failed, grid or RRT-planned), and for the round's photos: the voxels the
covering planner's own visibility test (planning margins) says they see on the planning map
(``planned_vox``), how many of those the loop's photo bookkeeping counted on that map
(``planned_not_counted``) and how many did not end up in V_BI (``planned_not_in_VBI``). At the
end it lands, scores against the true mesh and writes the ``gatsbi simulate`` outputs to OUTDIR
(with ``inspected_keys.npy``) and a summary line.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
from pathlib import Path

import numpy as np

# the repository root, not bench/ (whose coverage.py would shadow the coverage package numba imports)
sys.path[0] = str(Path(__file__).resolve().parents[1])

from gatsbi_cli.sim import make_world  # noqa: E402
from gatsbi_cli.sim import online_horizon as H  # noqa: E402
from gatsbi_cli.sim.online import OnlineConfig, OnlineLoop, write_outputs  # noqa: E402
from gatsbi_cli.sim.online_map import bridge_voxel_keys, photo_inspects  # noqa: E402
from gatsbi_cli.sim.online_types import pack_keys  # noqa: E402

WALK: dict[str, object] = {}
_walk = H._walk


def _counting_walk(loop, tour, horizon_s, speed, stop_s):  # type: ignore[no-untyped-def]
    n0 = len(loop.legs)
    out = _walk(loop, tour, horizon_s, speed, stop_s)
    new = list(loop.legs.values())[n0:]
    WALK.update(
        tour=len(tour),
        visited=len(out),
        legs=len(new),
        failed=sum(leg.points is None for leg in new),
        planned_legs=sum(leg.how not in ("straight", "none") for leg in new),
    )
    return out


def planned_voxels(sm, photos, cfg):  # type: ignore[no-untyped-def]
    """Packed keys of the voxels the covering planner's visibility test says ``photos`` see."""
    from gatsbi_cli.inspect import ViewConfig
    from gatsbi_cli.inspect.cover import Limits
    from gatsbi_cli.inspect.surface import bridge_surface, faces_seen

    view = ViewConfig(
        view_min=cfg.view_min,
        view_max=cfg.view_max,
        max_incidence=cfg.max_incidence,
        clearance=cfg.clearance_m,
        gimbal_pitch=cfg.gimbal_pitch,
    )
    lim = Limits.of(view, sm.res)
    surf = bridge_surface(sm, lim.far + view.clearance_for(sm.res))
    seen, _ = faces_seen(
        surf,
        np.array([p.position for p in photos]),
        np.array([p.yaw for p in photos]),
        np.array([p.pitch for p in photos]),
        lim.hfov_deg,
        lim.vfov_deg,
        lim.near_v * sm.res,
        lim.far_v * sm.res,
        lim.incidence_deg,
    )
    return np.unique(pack_keys(surf.fvox[seen] + surf.grid.origin_key))


def counted_voxels(sm, photos, cfg):  # type: ignore[no-untyped-def]
    """Packed keys of the V_BN voxels the loop's bookkeeping says ``photos`` inspect on ``sm``."""
    bk = bridge_voxel_keys(sm)
    m = int(math.ceil(cfg.view_max / sm.res)) + 2
    dense = sm.dense(lo_key=bk.min(axis=0) - m, hi_key=bk.max(axis=0) + m)
    seen = np.zeros(len(bk), bool)
    for p in photos:
        seen |= photo_inspects(dense, bk, p.position, p.yaw, p.pitch, cfg)
    return pack_keys(bk[seen])


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    ap.add_argument("--bridge", default="box_girder")
    ap.add_argument("--budget-min", type=float, default=60.0)
    ap.add_argument("-o", "--out", default="bench/out/online_rounds")
    args = ap.parse_args()
    H._walk = _counting_walk
    cfg = OnlineConfig(planner="gatsbi", budget_s=args.budget_min * 60, seed=0)
    world = make_world(args.bridge, seed=0)
    loop = OnlineLoop(world, cfg, say=lambda m: print("  ", m, file=sys.stderr, flush=True))
    loop.take_off()
    stop = ""
    for r in range(cfg.round_cap):
        sm_plan, n_ph = loop.sm, len(loop.photos)
        WALK.clear()
        t0 = time.perf_counter()
        stop = loop.step(r)
        rec = loop.rounds[-1]
        info: dict[str, object] = {
            "round": r, "t": round(loop.drone.now, 1), "fly_s": round(rec.fly_s, 1),
            "flown_m": round(rec.flown_m), "photos": rec.photos, "new": rec.new_inspected,
            "inspected": len(loop.inspected), "v_bn_left": len(bridge_voxel_keys(loop.sm)),
            "inspectable_faces": rec.inspectable_left, "plan_s": round(rec.plan_s, 1),
            "solve_s": round(rec.solve_s, 1), "route_s": round(rec.route_s, 1),
            "map_s": round(rec.map_s, 1), "replan_cpu_s": round(rec.replan_cpu_s, 1),
            "wall_s": round(time.perf_counter() - t0, 1), "note": rec.note, **WALK,
        }  # fmt: skip
        shots = [p for p in loop.photos[n_ph:] if p.target_voxel is not None]
        if shots:
            vp = planned_voxels(sm_plan, shots, cfg)
            info["planned_vox"] = len(vp)
            info["planned_not_counted"] = len(np.setdiff1d(vp, counted_voxels(sm_plan, shots, cfg)))
            info["planned_not_in_VBI"] = len(np.setdiff1d(vp, loop.inspected))
        print(json.dumps(info), flush=True)
        if stop:
            break
    loop.stop = stop or f"round cap {cfg.round_cap} reached"
    res = loop.land()
    write_outputs(res, world, args.out, score_truth=True)
    np.save(Path(args.out) / "inspected_keys.npy", res.inspected_keys)
    print(json.dumps({"summary": res.summary()}), flush=True)


if __name__ == "__main__":
    main()

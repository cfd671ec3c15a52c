"""What ``gatsbi simulate`` writes: the flight log, ``flown.plan``, the map, CSV tables, the report
and the paper's two curves."""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from gatsbi_cli.sim.online_drone import acc_of
from gatsbi_cli.sim.online_types import OnlineResult
from gatsbi_cli.sim.world import World

if TYPE_CHECKING:
    from gatsbi_cli.mission.route_io import RouteData
    from gatsbi_cli.mission.score import MissionPhotos
    from gatsbi_cli.sim.flight import Flight


def flight_of(result: OnlineResult, world: World) -> Flight:
    """The flown trajectory and its sweeps as a :class:`gatsbi_cli.sim.flight.Flight` (the layout
    ``gatsbi sim`` writes)."""
    from gatsbi_cli.sim.flight import Flight, FlightConfig, Trajectory, attitude, matrix_to_quat

    cfg = result.config
    acc = acc_of(result.t, result.p)
    traj = Trajectory(result.t, result.p, result.yaw, acc, (float(result.start[2]),))
    pose_t = np.arange(0.0, float(result.t[-1]) + 1e-9, 1.0 / 20.0)
    pp = np.column_stack([np.interp(pose_t, result.t, result.p[:, i]) for i in range(3)])
    yy = np.interp(pose_t, result.t, result.yaw)
    aa = np.column_stack([np.interp(pose_t, result.t, acc[:, i]) for i in range(3)])
    fix_t = np.arange(0.0, float(result.t[-1]) + 1e-9, 1.0 / 5.0)
    fp = np.column_stack([np.interp(fix_t, result.t, result.p[:, i]) for i in range(3)])
    fc = FlightConfig(
        speed=cfg.speed,
        seed=cfg.seed,
        start_time=cfg.start_time,
        home=cfg.home,
        decimate=cfg.decimate,
        lidar=cfg.lidar,
        rest_height=0.3,
    )
    return Flight(
        scans=result.scans,
        pose_t=pose_t + cfg.start_time,
        pose_p=pp,
        pose_q=matrix_to_quat(attitude(yy, aa)),
        fix_t=fix_t + cfg.start_time,
        fix_lla=result.home.map_to_geodetic(fp),
        T_base_lidar=cfg.lidar.T_base_lidar(),
        home=result.home,
        trajectory=traj,
        config=fc,
        world_meta=dict(world.meta),
        min_clearance=result.min_true_clearance_m,
    )


def flown_route(result: OnlineResult) -> RouteData:
    """The flight as actually flown as a RouteData: every passed waypoint, every photo."""
    from gatsbi_cli.mission.route_io import RouteData

    wps = result.passed
    pos = np.array([w["position"] for w in wps], dtype=np.float64)
    kinds = [str(w["kind"]) for w in wps]
    yaw = np.array([float(w["yaw"]) if w.get("yaw") is not None else np.nan for w in wps])
    pitch = np.array([float(w["pitch"]) if w.get("pitch") is not None else np.nan for w in wps])
    if result.config.planner == "frontier":
        # the explorer shoots on the move: each photo becomes a photo waypoint where it was taken
        rows = [(w.get("t", 0.0), w["position"], w["kind"], np.nan, np.nan) for w in wps]
        rows = [r for r in rows if r[2] != "photo"]
        rows += [(ph.t, ph.position.tolist(), "photo", ph.yaw, ph.pitch) for ph in result.photos]
        rows.sort(key=lambda r: (r[0], r[2] == "land"))
        pos = np.array([r[1] for r in rows], dtype=np.float64)
        kinds = [str(r[2]) for r in rows]
        yaw = np.array([r[3] for r in rows], dtype=np.float64)
        pitch = np.array([r[4] for r in rows], dtype=np.float64)
    g = result.ground
    return RouteData(
        positions=pos,
        kinds=kinds,
        yaw=yaw,
        pitch=pitch,
        vertex=[None] * len(kinds),
        targets=[None] * len(kinds),
        home=result.home,
        takeoff_ground=(float(g[0]), float(g[1]), float(g[2])),
        params={"planner": result.config.planner, "flown": True},
        source="gatsbi simulate",
    )


ROUND_COLUMNS = (
    "index",
    "t_start",
    "t_end",
    "map_s",
    "plan_s",
    "solve_s",
    "route_s",
    "replan_s",
    "replan_cpu_s",
    "sim_s",
    "fly_s",
    "photos",
    "new_inspected",
    "inspected",
    "remaining",
    "inspectable_left",
    "env_known",
    "flown_m",
    "unfree_samples",
)


def write_outputs(
    result: OnlineResult,
    world: World,
    outdir: str,
    log_name: str = "flight.mcap",
    params: dict[str, object] | None = None,
    score_truth: bool = False,
    seed: int = 0,
    round_dir: Path | None = None,
) -> list[str]:
    """Write the flight log, ``flown.plan``, ``site.gmap``, ``world.npz``, ``photos.csv``,
    ``rounds.csv``, ``report.json``, ``inspection.png`` and ``exploration.png`` into ``outdir``.

    ``score_truth``: before the report is written, score the photos of ``flown.plan`` *as read
    back from the file* (position, heading, gimbal pitch) against the true mesh
    (:func:`gatsbi_cli.sim.online_score.true_scores`) into ``result.scores``, so the report's
    true-surface figures are those of the mission a ground station would fly.

    ``round_dir``: the per-round folder :func:`gatsbi_cli.sim.online.simulate_online` wrote
    (``rNNN/`` each); it becomes ``outdir/rounds`` (an earlier ``rounds`` there is replaced)."""
    import csv
    import io
    import json
    from pathlib import Path

    from gatsbi_cli.fileio import atomic_write, json_default
    from gatsbi_cli.mission import build_mission, write_mission
    from gatsbi_cli.mission.build import MissionConfig
    from gatsbi_cli.sim.rosio import write_log

    out = Path(outdir)
    out.mkdir(parents=True, exist_ok=True)
    files = []
    summary = write_log(flight_of(result, world), out / log_name)
    files.append(str(out / log_name))
    if result.photos:  # a mission needs photo points; a flight without photos has none
        mission = build_mission(
            flown_route(result),
            MissionConfig(speed=result.config.speed, home=result.home, end="land"),
        )
        write_mission(mission, out / "flown.plan", "plan")
        files.append(str(out / "flown.plan"))
    result.sitemap.save(out / "site.gmap")
    files.append(str(out / "site.gmap"))
    w = World(world.vertices, world.triangles, world.labels, dict(world.meta))
    w.meta["home"] = list(result.config.home)
    w.meta["home_p_map"] = list(result.home.p_map)
    w.save(out / "world.npz")
    files.append(str(out / "world.npz"))
    if score_truth:
        from gatsbi_cli.sim.online_score import true_scores

        result.scores.update(true_scores(world, result, seed, photos=_read_back(out, w)))

    buf = io.StringIO()
    wr = csv.writer(buf)
    wr.writerow(["t", "x", "y", "z", "yaw_rad", "pitch_deg", "round", "new_voxels"])
    for ph in result.photos:
        wr.writerow(
            [f"{ph.t:.2f}", *(f"{v:.3f}" for v in ph.position), f"{ph.yaw:.5f}", f"{ph.pitch:.2f}"]
            + [ph.round, ph.new_voxels]
        )
    with atomic_write(out / "photos.csv", "w") as fh:
        fh.write(buf.getvalue())
    files.append(str(out / "photos.csv"))
    buf = io.StringIO()
    wr = csv.writer(buf)
    wr.writerow(ROUND_COLUMNS)
    for r in result.rounds:
        d = r.to_json()
        wr.writerow([d[c] for c in ROUND_COLUMNS])
    with atomic_write(out / "rounds.csv", "w") as fh:
        fh.write(buf.getvalue())
    files.append(str(out / "rounds.csv"))
    files += plot_curves(result, out)
    if round_dir is not None and Path(round_dir).is_dir():
        import shutil

        dest = out / "rounds"
        if Path(round_dir).resolve() != dest.resolve():
            if dest.exists():
                shutil.rmtree(dest)
            Path(round_dir).rename(dest)
        files.append(str(dest))
    doc = {
        "kind": "gatsbi-simulate",
        "version": 1,
        "summary": result.summary(),
        "log": {k: summary[k] for k in ("path", "format", "scans", "points")},
        "rounds": [r.to_json() for r in result.rounds],
        "curve": result.curve,
        "photos": [ph.to_json() for ph in result.photos],
        "params": params or {"simulate": result.config.to_json()},
        "files": [Path(f).name + ("/" if Path(f).is_dir() else "") for f in files]
        + ["report.json"],
    }
    with atomic_write(out / "report.json", "w") as fh:
        json.dump(doc, fh, indent=1, allow_nan=False, default=json_default)
        fh.write("\n")
    files.append(str(out / "report.json"))
    return files


def _read_back(out: Path, w: World) -> MissionPhotos:
    """The photos of ``out/flown.plan`` read back into the map frame (none without the file: a
    flight without photos writes no mission)."""
    from gatsbi_cli.mission.score import MissionPhotos, mission_photos, world_geo

    geo = world_geo(w)
    if geo is None or not (out / "flown.plan").exists():
        z = np.zeros((0, 3))
        return MissionPhotos(z, np.zeros(0), np.zeros(0), z, source="no flown.plan")
    ph = mission_photos(out / "flown.plan", geo)
    ph.source = "flown.plan"
    return ph


def plot_curves(result: OnlineResult, out: Path) -> list[str]:
    """The paper's two curves: inspected share of the inspectable voxels over time, and
    environment voxels discovered over time."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from gatsbi_cli.fileio import atomic_write

    t = np.array([c["t"] for c in result.curve]) / 60.0
    n = max(1, len(result.inspectable_keys))
    insp = 100.0 * np.minimum(np.array([c["inspected"] for c in result.curve]) / n, 1.0)
    env = np.array([c["env_known"] for c in result.curve])
    site = np.array([c.get("site_known", 0) for c in result.curve])
    name = result.world_meta.get("kind", "mesh")
    files = []
    for fname, ys, label in (
        ("inspection.png", [(insp, result.config.planner)], "inspected (% of inspectable voxels)"),
        (
            "exploration.png",
            [(env, "whole map"), (site, "in the site box")],
            "environment voxels discovered",
        ),
    ):
        fig, ax = plt.subplots(figsize=(6, 3.6), dpi=100)
        for y, what in ys:
            ax.step(t, y, where="post", label=what)
        if len(ys) > 1:
            ax.legend(loc="lower right")
        ax.set_xlabel("flight time (min)")
        ax.set_ylabel(label)
        ax.set_title(f"{name}: {result.config.planner}, RPT {result.config.rpt:g} s")
        ax.grid(alpha=0.3)
        fig.tight_layout()
        path = out / fname
        with atomic_write(path, "wb") as fh:
            fig.savefig(fh, format="png")
        plt.close(fig)
        files.append(str(path))
    return files

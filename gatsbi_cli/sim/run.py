"""``gatsbi sim`` as one library call: world, flight, log and truth file."""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any

from gatsbi_cli.errors import SimError
from gatsbi_cli.sim.flight import FlightConfig, SweepProgress, simulate_flight
from gatsbi_cli.sim.rosio import resolve_output, write_log
from gatsbi_cli.sim.world import make_world


def simulate_to_log(
    kind: str,
    out: str | os.PathLike[str],
    world_args: dict[str, Any],
    flight: FlightConfig,
    truth: str | os.PathLike[str] | None = None,
    fmt: str | None = None,
    bridge_topic: bool = False,
    compression: str = "auto",
    progress: SweepProgress | None = None,
) -> dict[str, Any]:
    """Build world ``kind`` (``world_args`` for :func:`make_world`), fly ``flight``, write the log to
    ``out`` and the truth world (with home and flight parameters in its meta) to ``truth``.

    Every parameter is checked before anything is written; returns the write summary.
    """
    resolve_output(out, fmt, compression)
    flight.validate()
    if truth is not None:
        tp = Path(truth)
        if tp.resolve() == Path(out).resolve():
            raise SimError(f"--truth {str(truth)!r} is the same path as --out")
        if tp.suffix.lower() != ".npz":
            raise SimError(f"--truth {str(truth)!r} must end in .npz")
        parent = tp.parent if str(tp.parent) else Path(".")
        if not parent.is_dir():
            raise SimError(
                f"output directory {str(parent)!r} of --truth does not exist; create it first"
            )
    world = make_world(kind, **world_args)
    result = simulate_flight(world, flight, progress=progress)
    summary = write_log(result, out, fmt=fmt, bridge_topic=bridge_topic, compression=compression)
    if truth is not None:
        cfg = flight
        world.meta["home"] = list(cfg.home)
        world.meta["home_p_map"] = list(result.home.p_map)
        world.meta["flight"] = {
            "seed": cfg.seed,
            "speed": cfg.speed,
            "standoff": cfg.standoff,
            "heights": list(result.trajectory.heights),
            "laps": cfg.laps,
            "duration": cfg.duration,
            "decimate": cfg.decimate,
            "motion_distortion": cfg.motion_distortion,
            "start_time": cfg.start_time,
            "lidar": {
                "beams": cfg.lidar.beams,
                "fov_deg": list(cfg.lidar.fov_deg),
                "azimuth_step_deg": cfg.lidar.azimuth_step_deg,
                "rate_hz": cfg.lidar.rate_hz,
                "max_range": cfg.lidar.max_range,
                "noise": cfg.lidar.noise,
                "dropout": cfg.lidar.dropout,
                "extrinsic": list(cfg.lidar.extrinsic),
            },
        }
        world.meta["log"] = {
            "path": Path(out).name,
            **{k: summary[k] for k in ("format", "scans", "points")},
        }
        world.save(truth)
        summary["truth"] = str(truth)
    summary["world"] = {"kind": kind, "triangles": len(world.triangles), **world.counts()}
    return summary

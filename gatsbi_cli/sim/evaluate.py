"""Score a log and its map against the truth world of a simulated flight.

``python -m gatsbi_cli.sim.evaluate LOG TRUTH [--cloud-topic T]`` prints, as JSON: how far the
points placed by :mod:`gatsbi_cli.logs` lie from the truth mesh, and what fraction of the space
around the bridge the mapping stage (0.5 m voxels, 40 m range) knows to be free, in distance
bands from the bridge, below and above the bridge's top.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import NDArray

from gatsbi_cli.sim.world import World

if TYPE_CHECKING:
    from gatsbi_cli.sitemap import SiteMap

BANDS = ((1.0, 4.0), (4.0, 7.0), (7.0, 10.0))


def bridge_only(world: World) -> World:
    """The bridge triangles (label 1) of ``world`` as a world of their own."""
    sel = world.labels == 1
    return World(world.vertices, world.triangles[sel], world.labels[sel], dict(world.meta))


def point_errors(points_map: NDArray[np.float64], world: World) -> dict[str, float]:
    """Distance statistics (m) of finite points ``(N, 3)`` to the world mesh."""
    p = points_map[np.isfinite(points_map).all(axis=1)]
    d = world.distance(p)
    return {
        "points": len(p),
        "median_m": float(np.median(d)),
        "p95_m": float(np.percentile(d, 95)),
        "p99_m": float(np.percentile(d, 99)),
    }


def free_space_coverage(
    sitemap: SiteMap, world: World, step: float = 0.5, margin: float = 12.0
) -> dict[str, Any]:
    """Known-free fraction of sample points in distance bands from the bridge.

    Points on a ``step`` grid in the bridge's bounding box grown by ``margin`` (up to 10 m above
    its top), keeping those more than 1 m from any geometry; ``sitemap`` is a
    :class:`gatsbi_cli.sitemap.SiteMap`.
    """
    lo, hi = world.bridge_bounds()
    z0 = max(float(lo[2]), 0.0) + step
    g = (
        np.mgrid[
            lo[0] - margin : hi[0] + margin : step,
            lo[1] - margin : hi[1] + margin : step,
            z0 : hi[2] + 10.0 : step,
        ]
        .reshape(3, -1)
        .T
    )
    d_bridge = bridge_only(world).distance(g)
    clear = world.distance(g) > 1.0
    dense = sitemap.dense(pad=2)
    out: dict[str, Any] = {}
    for name, part in (("below_top", g[:, 2] < hi[2] - 1.0), ("above_top", g[:, 2] >= hi[2] - 1.0)):
        rows = []
        for a, b in BANDS:
            m = part & clear & (d_bridge >= a) & (d_bridge < b)
            st = dense.state_at(g[m])
            rows.append(
                {
                    "band_m": [a, b],
                    "samples": int(m.sum()),
                    "free": float((st == 0).mean()),
                    "unknown": float((st == -1).mean()),
                }
            )
        out[name] = rows
    return out


def evaluate(
    log: str | os.PathLike[str], truth: str | os.PathLike[str], cloud_topic: str | None = None
) -> dict[str, Any]:
    """Point-to-mesh errors of the placed scans and the map's free-space coverage around the bridge."""
    from gatsbi_cli.grid.mapping import MapConfig, build_map
    from gatsbi_cli.logs import open_log

    world = World.load(truth)
    with open_log(log) as src:
        pts = [s.points for s in src.iter_scans(cloud_topic=cloud_topic)]
    sm = build_map(log, MapConfig(cloud_topic=cloud_topic))
    return {
        "log": str(log),
        "truth": str(truth),
        "placed_points": point_errors(np.vstack(pts), world),
        "map": {"known_voxels": len(sm.keys), "occupied": int(sm.occupied.sum())},
        "free_space": free_space_coverage(sm, world),
    }


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(
        prog="python -m gatsbi_cli.sim.evaluate", description=__doc__.splitlines()[0]
    )
    ap.add_argument("log")
    ap.add_argument("truth")
    ap.add_argument("--cloud-topic", default=None)
    args = ap.parse_args(argv)
    from gatsbi_cli.errors import GatsbiError

    try:
        doc = evaluate(args.log, args.truth, args.cloud_topic)
    except GatsbiError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return exc.exit_code
    print(json.dumps(doc, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())

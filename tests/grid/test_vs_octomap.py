"""Our grid against the real OctoMap library (octomap-python): same scans, same voxels, same log-odds."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import octomap
import pytest

from gatsbi_cli.grid.occupancy import OccupancyGrid
from tests.conftest import SAMPLE_DATA
from tests.grid.helpers import assert_same_voxels, octomap_voxels, random_scans, scene_scans


def both(scans, res: float, max_range: float | None):  # type: ignore[no-untyped-def]
    g = OccupancyGrid(res, max_range=max_range)
    t = octomap.OcTree(res)
    for pts, o in scans:
        g.insert_scan(pts, o)
        t.insertPointCloud(
            np.ascontiguousarray(pts, dtype=np.float64),
            np.asarray(o, dtype=np.float64),
            maxrange=-1.0 if max_range is None else max_range,
        )
    return g.to_arrays(), octomap_voxels(t)


@pytest.mark.parametrize(("res", "max_range"), [(0.2, 6.0), (0.5, None), (0.1, 3.0)])
def test_random_rays_bit_identical(res: float, max_range: float | None) -> None:
    scans = random_scans(seed=7, n_scans=6, n_points=1500, reach=9.0, res=res)
    ours, theirs = both(scans, res, max_range)
    assert len(ours[0]) > 5000
    assert_same_voxels(ours, theirs)


def test_simulated_scene_bit_identical() -> None:
    """A ground plane, a deck slab and piers scanned from a passing sensor."""
    res = 0.25
    scans = scene_scans(seed=3, res=res)
    ours, theirs = both(scans, res, 15.0)
    assert len(ours[0]) > 20000 and (ours[1] >= 0).sum() > 1000
    assert_same_voxels(ours, theirs)


def test_sample_log_scans_bit_identical() -> None:
    """The first scans of a committed sample log, in the map frame as gatsbi.logs places them."""
    logs = sorted(Path(SAMPLE_DATA).glob("*.bag")) + sorted(Path(SAMPLE_DATA).glob("*.mcap"))
    if not logs:
        pytest.skip("no sample logs in sample_data/")
    from gatsbi_cli.logs import open_log

    scans = []
    with open_log(logs[0]) as src:
        topics = [t["name"] for t in src.describe()["topics"] if "PointCloud2" in t["type"]]
        topic = next((t for t in topics if "bridge" not in t), topics[0])
        for i, s in enumerate(src.iter_scans(cloud_topic=topic)):
            if i % 10 == 0:
                scans.append((s.points, s.origin))
            if len(scans) == 4:
                break
    ours, theirs = both(scans, 0.5, 40.0)
    assert len(ours[0]) > 10000
    assert_same_voxels(ours, theirs)


@pytest.mark.parametrize("threads", [1, 2])
def test_rays_without_return_clear_like_points_beyond_max_range(threads: int) -> None:
    """``insert_scan(returns)`` then ``clear_rays(no-returns, reach)`` is OctoMap's one
    ``insertPointCloud(returns + far points, maxrange=reach)``: the rays that returned nothing
    are cleared to ``reach`` and mark no voxel occupied, in the same scan as the returns."""
    res, reach = 0.25, 6.0
    rng = np.random.default_rng(11)
    g = OccupancyGrid(res, max_range=40.0, threads=threads)
    t = octomap.OcTree(res)
    for _ in range(4):
        o = rng.uniform(-1.0, 1.0, 3)
        d = rng.normal(size=(900, 3))
        d /= np.linalg.norm(d, axis=1, keepdims=True)
        r = rng.uniform(1.0, reach - 0.5, len(d))
        ret = rng.random(len(d)) < 0.6
        pts = o + d * r[:, None]
        far = o + d * rng.uniform(reach + 0.5, 30.0, len(d))[:, None]
        g.insert_scan(pts[ret], o)
        g.clear_rays(far[~ret], o, reach)
        cloud = np.vstack([pts[ret], far[~ret]])
        t.insertPointCloud(
            np.ascontiguousarray(cloud, np.float64), o.astype(np.float64), maxrange=reach
        )
    ours = g.to_arrays()
    assert (ours[1] > 0).sum() > 500 and (ours[1] < 0).sum() > 5000
    assert_same_voxels(ours, octomap_voxels(t))

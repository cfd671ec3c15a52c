"""Occupancy grid on known geometry: OctoMap's sensor model and ray semantics, sparse storage."""

from __future__ import annotations

import tracemalloc

import numpy as np
import pytest

from gatsbi_cli.errors import MapError
from gatsbi_cli.grid.mapping import MapConfig
from gatsbi_cli.grid.occupancy import OccupancyGrid, SensorModel, logodds

HIT = np.float32(logodds(0.7))
MISS = np.float32(logodds(0.4))


def known(g: OccupancyGrid) -> dict[tuple[int, int, int], float]:
    keys, vals = g.to_arrays()
    return {tuple(k): float(v) for k, v in zip(keys.tolist(), vals.tolist(), strict=True)}


def test_sensor_model_logodds_are_octomaps() -> None:
    s = SensorModel()
    assert s.hit_log == pytest.approx(0.8472978, abs=1e-6)
    assert s.miss_log == pytest.approx(-0.4054651, abs=1e-6)
    assert s.clamp_min_log == pytest.approx(-2.0000279, abs=1e-6)
    assert s.clamp_max_log == pytest.approx(3.5110307, abs=1e-6)
    assert s.threshold_log == 0.0


def test_single_ray_along_x() -> None:
    g = OccupancyGrid(0.1)
    g.insert_scan(np.array([[1.05, 0.05, 0.05]]), np.array([0.05, 0.05, 0.05]))
    k = known(g)
    assert set(k) == {(i, 0, 0) for i in range(11)}
    assert all(k[(i, 0, 0)] == MISS for i in range(10))  # origin voxel included
    assert k[(10, 0, 0)] == HIT
    assert g.stats()["occupied"] == 1


def test_ray_along_negative_axes_and_negative_keys() -> None:
    g = OccupancyGrid(0.5)
    g.insert_scan(
        np.array([[0.25, -3.25, 0.25], [0.25, 0.25, -2.25]]), np.array([0.25, 0.25, 0.25])
    )
    k = known(g)
    occ = {key for key, v in k.items() if v > 0}
    assert occ == {(0, -7, 0), (0, 0, -5)}
    assert {key for key, v in k.items() if v < 0} == {(0, -j, 0) for j in range(7)} | {
        (0, 0, -j) for j in range(1, 5)
    }


def crossed_voxels(o: np.ndarray, p: np.ndarray, res: float) -> list[tuple[int, int, int]]:
    """Voxels the segment o->p passes through, from its plane crossings (independent of the
    traversal): a point between consecutive crossings lies inside one voxel."""
    ts = [0.0, 1.0]
    d = p - o
    for ax in range(3):
        if d[ax] == 0:
            continue
        a, b = sorted((o[ax], p[ax]))
        for plane in np.arange(np.ceil(a / res), np.floor(b / res) + 1) * res:
            ts.append((plane - o[ax]) / d[ax])
    ts = sorted(t for t in set(ts) if 0.0 <= t <= 1.0)
    out = []
    for t0, t1 in zip(ts[:-1], ts[1:], strict=True):
        q = o + d * (t0 + t1) / 2
        key = tuple(int(v) for v in np.floor(q / res))
        if not out or out[-1] != key:
            out.append(key)
    return out


@pytest.mark.parametrize("seed", [1, 2, 3])
def test_diagonal_rays_cross_exactly_the_voxels_of_the_segment(seed: int) -> None:
    rng = np.random.default_rng(seed)
    res = 0.2
    checked = 0
    for _ in range(40):
        # float32-exact inputs so the geometry is the grid's geometry
        o = rng.uniform(-3, 3, 3).astype(np.float32).astype(np.float64)
        p = (o + rng.normal(size=3) * 4).astype(np.float32).astype(np.float64)
        g = OccupancyGrid(res)
        g.insert_scan(p[None], o)
        expect = crossed_voxels(o, p, res)
        k = known(g)
        free = {key for key, v in k.items() if v < 0}
        occ = {key for key, v in k.items() if v > 0}
        end = tuple(int(v) for v in np.floor(p.astype(np.float32) * np.float64(1 / res)))
        assert occ == {end}
        assert expect[-1] == end
        assert free == set(expect[:-1])
        assert all(v == MISS for key, v in k.items() if key in free)
        checked += len(expect)
    assert checked > 500


def test_endpoint_in_origin_voxel_marks_nothing_free() -> None:
    g = OccupancyGrid(0.1)
    g.insert_scan(np.array([[0.09, 0.05, 0.02]]), np.array([0.01, 0.01, 0.01]))
    assert known(g) == {(0, 0, 0): HIT}


def test_beyond_max_range_clears_up_to_max_range_only() -> None:
    g = OccupancyGrid(0.1, max_range=5.0)
    g.insert_scan(np.array([[10.05, 0.05, 0.05]]), np.array([0.05, 0.05, 0.05]))
    k = known(g)
    assert set(k) == {(i, 0, 0) for i in range(50)}  # the clipped end voxel (50) is not marked
    assert all(v == MISS for v in k.values())
    assert int(g.counts[2]) == 1


def test_min_range_drops_close_points() -> None:
    g = OccupancyGrid(0.1, min_range=1.0)
    g.insert_scan(np.array([[0.55, 0.05, 0.05], [0.05, 2.05, 0.05]]), np.array([0.05, 0.05, 0.05]))
    k = known(g)
    assert (5, 0, 0) not in k and (4, 0, 0) not in k
    assert k[(0, 20, 0)] == HIT
    assert int(g.counts[3]) == 1


def test_each_voxel_updated_once_per_scan_and_occupied_wins() -> None:
    g = OccupancyGrid(0.1)
    o = np.array([0.05, 0.05, 0.05])
    scan = np.array([[1.05, 0.05, 0.05], [1.05, 0.05, 0.05], [0.55, 0.05, 0.05]])
    g.insert_scan(scan, o)
    k = known(g)
    assert k[(10, 0, 0)] == HIT  # two hits in one scan count once
    assert k[(5, 0, 0)] == HIT  # free for the long ray, occupied for the short: occupied wins
    assert k[(0, 0, 0)] == MISS  # three rays leave the origin voxel: one miss
    g.insert_scan(scan, o)
    k = known(g)
    assert k[(10, 0, 0)] == np.float32(HIT + HIT)
    assert k[(3, 0, 0)] == np.float32(MISS + MISS)


def test_clamping() -> None:
    g = OccupancyGrid(0.1)
    for _ in range(30):
        g.insert_scan(np.array([[1.05, 0.05, 0.05]]), np.array([0.05, 0.05, 0.05]))
    k = known(g)
    assert k[(10, 0, 0)] == np.float32(SensorModel().clamp_max_log)
    assert k[(4, 0, 0)] == np.float32(SensorModel().clamp_min_log)


def test_configurable_sensor_model() -> None:
    s = SensorModel(prob_hit=0.9, prob_miss=0.2, clamp_min=0.05, clamp_max=0.99, threshold=0.6)
    g = OccupancyGrid(0.1, sensor=s)
    g.insert_scan(np.array([[0.35, 0.05, 0.05]]), np.array([0.05, 0.05, 0.05]))
    k = known(g)
    assert k[(3, 0, 0)] == np.float32(np.log(9.0)) and k[(0, 0, 0)] == np.float32(np.log(0.25))
    assert g.stats()["occupied"] == 1  # log(9) >= logodds(0.6)


def test_growth_from_one_block_gives_the_same_map() -> None:
    rng = np.random.default_rng(5)
    small = OccupancyGrid(0.2, max_range=12.0, initial_blocks=1)
    big = OccupancyGrid(0.2, max_range=12.0, initial_blocks=4096)
    for _ in range(4):
        o = rng.uniform(-1, 1, 3)
        pts = o + rng.normal(size=(2000, 3)) * 6
        small.insert_scan(pts, o)
        big.insert_scan(pts, o)
    a, b = small.to_arrays(), big.to_arrays()
    assert small.n_blocks == big.n_blocks > 100
    assert np.array_equal(a[0], b[0]) and np.array_equal(a[1], b[1])


def test_large_site_is_sparse() -> None:
    """500 m x 500 m x 100 m at 0.2 m would be 3.1e9 voxels dense (12.5 GB of float32)."""
    tracemalloc.start()
    g = OccupancyGrid(0.2, max_range=None)
    o = np.array([0.1, 0.1, 50.1])
    corners = np.array(
        [[-250, -250, 0.05], [249.9, 249.9, 99.9], [249.9, -250, 0.05], [-250, 249.9, 99.9]]
    )
    g.insert_scan(corners, o)
    peak = tracemalloc.get_traced_memory()[1]
    tracemalloc.stop()
    keys, vals = g.to_arrays()
    assert (vals > 0).sum() == 4
    assert keys[:, 0].min() == -1250 and keys[:, 0].max() == 1249
    assert len(keys) < 4 * 3 * 1800  # a few thousand voxels per ray
    assert g.reserved_bytes < 60e6 and peak < 120e6


def test_non_finite_points_ignored() -> None:
    g = OccupancyGrid(0.5)
    g.insert_scan(
        np.array([[np.nan, 0, 0], [np.inf, 1, 1], [2.25, 0.25, 0.25]]), np.array([0.25, 0.25, 0.25])
    )
    assert set(known(g)) == {(i, 0, 0) for i in range(5)}


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"res": 0.0}, "resolution 0.0"),
        ({"res": -0.5}, "resolution -0.5"),
        (
            {"max_range": 1.0, "min_range": 2.0},
            "max range 1.0 must be greater than the min range 2.0",
        ),
        ({"min_range": -1.0}, "min range -1.0"),
        ({"prob_hit": 0.4}, "prob_hit 0.4"),
        ({"clamp_min": 0.6}, "must enclose"),
        ({"bridge_label_field": "label"}, "needs the bridge label values"),
        ({"bridge_topic": "/b", "bridge_label_field": "label", "bridge_labels": (1,)}, "not both"),
        ({"start": 5.0, "end": 2.0}, "--end 2.0 must be after --start 5.0"),
    ],
)
def test_bad_config(kwargs: dict, match: str) -> None:
    with pytest.raises(MapError, match=match):
        MapConfig(**kwargs)


def test_bad_grid_arguments() -> None:
    with pytest.raises(MapError, match="resolution"):
        OccupancyGrid(float("nan"))
    g = OccupancyGrid(0.5)
    with pytest.raises(MapError, match="shape"):
        g.insert_scan(np.zeros((3, 2)), np.zeros(3))
    with pytest.raises(MapError, match="origin"):
        g.insert_scan(np.zeros((3, 3)), np.array([np.nan, 0, 0]))


def test_counts_survive_growth() -> None:
    """Rays resumed after the grid grows are counted once."""
    rng = np.random.default_rng(8)
    o = np.zeros(3)
    pts = rng.normal(size=(3000, 3)) * 8
    clipped = int((np.linalg.norm(pts.astype(np.float32), axis=1) > 5.0).sum())
    for blocks in (1, 100000):
        g = OccupancyGrid(0.2, max_range=5.0, initial_blocks=blocks)
        g.insert_scan(pts, o)
        assert g.counts.tolist() == [3000 - clipped, 3000, clipped, 0]


def test_two_threads_bit_identical() -> None:
    rng = np.random.default_rng(9)
    one = OccupancyGrid(0.2, max_range=8.0)
    two = OccupancyGrid(0.2, max_range=8.0, threads=2, initial_blocks=1)
    for _ in range(3):
        o = rng.uniform(-1, 1, 3)
        pts = o + rng.normal(size=(3000, 3)) * 5
        one.insert_scan(pts, o)
        two.insert_scan(pts, o)
    a, b = one.to_arrays(), two.to_arrays()
    assert len(a[0]) > 50000
    assert np.array_equal(a[0], b[0]) and np.array_equal(a[1], b[1])
    assert one.counts.tolist() == two.counts.tolist()
    assert min(st.n_blocks for st in two._stores) > 0.4 * one.n_blocks
    probe = np.concatenate(
        [a[0][::97].astype(np.float64) * 0.2 + 0.1, rng.uniform(-20, 20, (200, 3))]
    )
    assert np.array_equal(one.logodds_at(probe), two.logodds_at(probe), equal_nan=True)


def test_clear_rays_needs_its_scan_and_a_reach() -> None:
    g = OccupancyGrid(0.5, max_range=40.0)
    with pytest.raises(MapError, match="call insert_scan first"):
        g.clear_rays(np.array([[5.0, 0.0, 0.0]]), np.zeros(3), 3.0)
    g.insert_scan(np.array([[5.2, 0.1, 0.1]]), np.zeros(3))
    with pytest.raises(MapError, match="reach"):
        g.clear_rays(np.array([[5.0, 0.0, 0.0]]), np.zeros(3), float("nan"))
    g.clear_rays(np.array([[0.1, 5.2, 0.1]]), np.zeros(3), 3.0)
    keys, lo = g.to_arrays()
    assert keys[lo > 0].tolist() == [[10, 0, 0]]  # the return; the cleared ray marked nothing
    assert keys[:, 1].max() == 4  # cleared to 3 m (its end voxel excluded, as OctoMap does)

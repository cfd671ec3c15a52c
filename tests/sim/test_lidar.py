"""Analytic LiDAR cases: a wall at a known range, rays that miss, labels of the object hit."""

from __future__ import annotations

import math

import numpy as np
import pytest

from gatsbi_cli.errors import SimError
from gatsbi_cli.sim import LidarConfig, MeshBuilder, World, cast_rays
from gatsbi_cli.sim.lidar import sweep


def _world(*boxes: tuple[tuple[float, float, float], tuple[float, float, float], int]) -> World:
    m = MeshBuilder()
    for lo, hi, label in boxes:
        m.box(lo, hi, label)
    return World(*m.arrays())


WALL = _world(((10.0, -200.0, -200.0), (11.0, 200.0, 200.0), 1))


def test_wall_at_ten_metres_gives_ten_metres_within_noise() -> None:
    cfg = LidarConfig(azimuth_step_deg=1.0, noise=0.02, dropout=0.0, extrinsic=(0, 0, 0, 0, 0, 0))
    C = cfg.columns
    sw = sweep(
        WALL, cfg, np.zeros((C, 3)), np.repeat(np.eye(3)[None], C, axis=0), np.random.default_rng(1)
    )
    d = cfg.directions().reshape(-1, 3)
    hit = (d[:, 0] > 1e-6) & (10.0 / np.maximum(d[:, 0], 1e-9) <= cfg.max_range)
    assert sw.hit[hit].all()
    err = sw.range[hit] - 10.0 / d[hit, 0]
    assert len(err) > 2000
    assert abs(err.mean()) < 0.003
    assert 0.017 < err.std() < 0.023
    assert np.abs(err).max() < 5 * 0.02
    # the horizontal beam straight ahead: x of the point is the range, 10 m
    ahead = (d[:, 0] > 0) & (np.abs(d[:, 1]) < 1e-9) & (np.abs(d[:, 2]) < 0.02)
    assert ahead.sum() >= 1
    np.testing.assert_allclose(sw.points_lidar[ahead, 0], 10.0, atol=0.1)


def test_noise_free_wall_is_exact_and_rays_away_miss_as_nan() -> None:
    cfg = LidarConfig(azimuth_step_deg=5.0, noise=0.0, dropout=0.0, extrinsic=(0, 0, 0, 0, 0, 0))
    C = cfg.columns
    sw = sweep(
        WALL, cfg, np.zeros((C, 3)), np.repeat(np.eye(3)[None], C, axis=0), np.random.default_rng(0)
    )
    d = cfg.directions().reshape(-1, 3)
    facing = d[:, 0] > 0.2
    np.testing.assert_allclose(sw.range[facing], 10.0 / d[facing, 0], rtol=1e-5)
    away = d[:, 0] < 0
    assert away.sum() > 100
    assert not sw.hit[away].any()
    assert np.isnan(sw.range[away]).all() and np.isnan(sw.points_lidar[away]).all()
    assert (sw.label[away] == 0).all()


def test_a_beam_that_misses_everything_is_nan() -> None:
    hits = cast_rays(WALL, np.zeros((2, 3)), np.array([[-1.0, 0.0, 0.0], [0.0, 0.0, 1.0]]))
    assert not hits.hit.any()
    assert np.isnan(hits.range).all()


def test_beyond_max_range_is_no_return() -> None:
    far = _world(((150.0, -10.0, -10.0), (151.0, 10.0, 10.0), 1))
    hits = cast_rays(far, np.zeros((1, 3)), np.array([[1.0, 0.0, 0.0]]), max_range=100.0)
    assert not hits.hit[0] and math.isnan(hits.range[0])
    hits = cast_rays(far, np.zeros((1, 3)), np.array([[1.0, 0.0, 0.0]]), max_range=200.0)
    assert hits.hit[0] and hits.range[0] == pytest.approx(150.0, abs=1e-4)


def test_labels_on_a_two_object_scene() -> None:
    scene = _world(
        ((8.0, -2.0, -2.0), (9.0, 2.0, 2.0), 1), ((-6.0, -2.0, -2.0), (-5.0, 2.0, 2.0), 0)
    )
    dirs = np.array([[1.0, 0, 0], [-1.0, 0, 0], [0, 1.0, 0], [0.99, 0.1, 0], [-0.99, -0.1, 0]])
    dirs /= np.linalg.norm(dirs, axis=1, keepdims=True)
    hits = cast_rays(scene, np.zeros((5, 3)), dirs)
    assert hits.hit.tolist() == [True, True, False, True, True]
    assert hits.label.tolist() == [1, 0, 0, 1, 0]
    np.testing.assert_allclose(hits.range[[0, 1]], [8.0, 5.0], atol=1e-4)
    # a ground label (2) comes through too
    ground = _world(((-50.0, -50.0, -1.0), (50.0, 50.0, 0.0), 2))
    h = cast_rays(ground, np.array([[0.0, 0.0, 5.0]]), np.array([[0.0, 0.0, -1.0]]))
    assert h.label.tolist() == [2] and h.range[0] == pytest.approx(5.0, abs=1e-4)


def test_dropouts_are_nan_rows_at_the_configured_rate() -> None:
    cfg = LidarConfig(azimuth_step_deg=0.5, noise=0.0, dropout=0.1, extrinsic=(0, 0, 0, 0, 0, 0))
    C = cfg.columns
    sw = sweep(
        WALL, cfg, np.zeros((C, 3)), np.repeat(np.eye(3)[None], C, axis=0), np.random.default_rng(4)
    )
    n_hit = int(sw.hit.sum())
    rate = sw.dropped.sum() / n_hit
    assert 0.085 < rate < 0.115
    assert np.isnan(sw.points_lidar[sw.dropped]).all()
    assert np.isfinite(sw.points_lidar[sw.hit & ~sw.dropped]).all()


def test_extrinsic_roll_makes_the_spin_plane_vertical() -> None:
    cfg = LidarConfig(extrinsic=(0, 0, 0, 90.0, 0, 0))
    R = cfg.T_base_lidar()[:3, :3]
    # the lidar spin axis (z) lies horizontal in the body frame, the fan's azimuth 90 deg points down/up
    np.testing.assert_allclose(R @ [0, 0, 1.0], [0, -1.0, 0], atol=1e-12)
    np.testing.assert_allclose(R @ [0, 1.0, 0], [0, 0, 1.0], atol=1e-12)


def test_ring_and_time_fields() -> None:
    cfg = LidarConfig(azimuth_step_deg=10.0, noise=0.0, dropout=0.0, rate_hz=10.0)
    C = cfg.columns
    sw = sweep(
        WALL, cfg, np.zeros((C, 3)), np.repeat(np.eye(3)[None], C, axis=0), np.random.default_rng(0)
    )
    assert sw.ring.tolist()[:16] == list(range(16))
    assert sw.time.min() == 0.0 and 0.09 < sw.time.max() < 0.1
    np.testing.assert_allclose(np.degrees(cfg.elevations()[[0, -1]]), [-15.0, 15.0])


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"azimuth_step_deg": 0.0}, "--azimuth-step"),
        ({"noise": -1.0}, "--noise"),
        ({"dropout": 1.0}, "--dropout"),
        ({"fov_deg": (10.0, -10.0)}, "field of view"),
    ],
)
def test_bad_lidar_parameters(kwargs: dict[str, object], match: str) -> None:
    with pytest.raises(SimError, match=match):
        LidarConfig(**kwargs).validate()  # type: ignore[arg-type]

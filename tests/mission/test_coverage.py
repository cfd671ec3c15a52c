"""The simulated camera and clearance evaluator against analytic scenes (open3d raycasting)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from gatsbi_cli.mission.coverage import CameraModel, camera_axes, evaluate, sample_surface


def plate(x: float, y0: float, y1: float, z0: float, z1: float) -> tuple[np.ndarray, np.ndarray]:
    """A vertical square plate at ``x`` (two triangles, normal -x towards the origin)."""
    v = np.array([[x, y0, z0], [x, y1, z0], [x, y1, z1], [x, y0, z1]], dtype=np.float64)
    t = np.array([[0, 2, 1], [0, 3, 2]], dtype=np.int32)
    return v, t


def scene() -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """A front plate at x = 5 (y -2..2) and a hidden plate behind it at x = 7, both bridge."""
    v1, t1 = plate(5.0, -2.0, 2.0, 0.0, 4.0)
    v2, t2 = plate(7.0, -1.0, 1.0, 1.0, 3.0)
    v = np.vstack([v1, v2])
    t = np.vstack([t1, t2 + 4])
    return v, t, np.ones(len(t), dtype=np.uint8)


def cells(x: float, ys: range, zs: range) -> np.ndarray:
    return np.array([[x, y + 0.5, z + 0.5] for y in ys for z in zs], dtype=np.float64)


def test_camera_axes() -> None:
    f, r, u = camera_axes(0.0, 0.0)
    assert np.allclose(f, [1, 0, 0]) and np.allclose(r, [0, -1, 0]) and np.allclose(u, [0, 0, 1])
    f, _, _ = camera_axes(math.pi / 2, -90.0)
    assert np.allclose(f, [0, 0, -1], atol=1e-12)


def test_surface_sampling_density() -> None:
    v, t = plate(0.0, 0.0, 4.0, 0.0, 4.0)
    pts, nrm = sample_surface(v, t, 0.1, seed=3)
    assert abs(len(pts) - 1600) < 40
    assert np.allclose(pts[:, 0], 0.0) and pts[:, 1].min() >= 0 and pts[:, 2].max() <= 4
    assert np.allclose(np.abs(nrm[:, 0]), 1.0)


def test_front_plate_seen_hidden_plate_not() -> None:
    v, t, lab = scene()
    front = cells(5.5, range(-2, 2), range(0, 4))  # 16 cells holding the front plate
    back = cells(7.5, range(-1, 1), range(1, 3))  # 4 cells of the hidden plate
    allc = np.vstack([front, back])
    photo = (np.array([0.0, 0.0, 2.0]), 0.0, 0.0)
    r = evaluate(v, t, lab, [photo], allc, 1.0, np.zeros((0, 3), np.int64), 0.5, spacing=0.1)
    assert r.cells_total == 20 and r.cells_without_surface == 0
    assert r.cells_covered == 16  # the back plate is occluded
    assert r.fraction == pytest.approx(0.8)
    # looking away: nothing; too far: nothing; pitched down 60 deg: only the lower cells
    away = evaluate(
        v,
        t,
        lab,
        [(photo[0], math.pi, 0.0)],
        allc,
        1.0,
        np.zeros((0, 3), np.int64),
        0.5,
        spacing=0.1,
    )
    assert away.cells_covered == 0
    far = evaluate(
        v,
        t,
        lab,
        [(np.array([-6.0, 0.0, 2.0]), 0.0, 0.0)],
        allc,
        1.0,
        np.zeros((0, 3), np.int64),
        0.5,
        spacing=0.1,
    )
    assert far.cells_covered == 0  # 11 m > 10 m range
    down = evaluate(
        v,
        t,
        lab,
        [(np.array([3.0, 0.0, 4.0]), 0.0, -60.0)],
        front,
        1.0,
        np.zeros((0, 3), np.int64),
        0.5,
        spacing=0.1,
        model=CameraModel(near=0.5),
    )
    assert 0 < down.cells_covered < 16
    # seen from behind the plate (back face): not seen
    behind = evaluate(
        v,
        t,
        lab,
        [(np.array([6.0, 0.0, 2.0]), math.pi, 0.0)],
        front,
        1.0,
        np.zeros((0, 3), np.int64),
        0.5,
        spacing=0.1,
        model=CameraModel(near=0.5),
    )
    assert behind.cells_covered == 0


def test_clearance_of_legs() -> None:
    v, t, lab = scene()
    route = np.array([[0.0, 0.0, 2.0], [3.0, 0.0, 2.0], [3.0, 5.0, 2.0]])
    r = evaluate(
        v,
        t,
        lab,
        [],
        cells(5.5, range(0, 1), range(0, 1)),
        1.0,
        np.zeros((0, 3), np.int64),
        0.5,
        route_positions=route,
        spacing=0.2,
    )
    assert r.leg_clearance_m[0] == pytest.approx(2.0, abs=1e-3)  # (3, 0, 2) is 2 m from the plate
    assert r.min_clearance_m == pytest.approx(2.0, abs=1e-3)
    assert r.cells_covered == 0 and r.fraction == 0.0

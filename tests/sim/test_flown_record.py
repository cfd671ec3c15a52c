"""The passed waypoints of a simulated flight replay it: straight lines between them stay within a
centimetre of every flown sample, bends below the stop angle included."""

from __future__ import annotations

import numpy as np

from gatsbi_cli.sim.legs import Leg
from gatsbi_cli.sim.online_drone import Drone, backtrack, corner_indices, fly_leg
from gatsbi_cli.sim.online_types import OnlineConfig, PassedPoint, Photo


def polyline_distance(q: np.ndarray, poly: np.ndarray) -> np.ndarray:
    """Distance of each point ``q (N, 3)`` to the polyline ``poly (K, 3)``."""
    a, b = poly[:-1], poly[1:]
    d = b - a
    ln2 = np.maximum((d * d).sum(axis=1), 1e-18)
    t = np.clip(np.einsum("nkj,kj->nk", q[:, None, :] - a[None], d) / ln2, 0.0, 1.0)
    near = a[None] + t[..., None] * d[None]
    return np.linalg.norm(q[:, None, :] - near, axis=2).min(axis=1)


def test_corner_indices_keep_bends_and_drop_collinear_points() -> None:
    line = np.array([[0, 0, 0], [1, 0, 0], [2, 0, 0], [3, 0, 0.005]], dtype=float)
    assert corner_indices(line).tolist() == [0, 3]
    ell = np.array([[0, 0, 0], [1, 0, 0], [2, 0, 0], [2, 1, 0], [2, 2, 0]], dtype=float)
    assert corner_indices(ell).tolist() == [0, 2, 4]
    assert corner_indices(ell[:2]).tolist() == [0, 1]


def test_the_passed_points_replay_a_leg_with_gentle_bends() -> None:
    cfg = OnlineConfig()
    drone = Drone(cfg, np.array([0.0, 0.0, 10.0]))
    # a path around an obstacle in 10 deg bends (below the 15 deg stop angle), then a photo
    ang = np.radians(np.arange(1, 10) * 10.0)
    bend = np.stack([10 * np.sin(ang), 10 * (1 - np.cos(ang)), np.full(len(ang), 10.0)], axis=1)
    pts = np.vstack([bend, [[bend[-1, 0], bend[-1, 1] + 3.0, 10.0]]])
    kinds = ["path"] * len(bend) + ["photo"]
    yaw = np.full(len(pts), np.nan)
    yaw[-1] = 0.5
    leg = Leg(pts, kinds, yaw, np.full(len(pts), -30.0), [None] * len(pts))
    passed: list[PassedPoint] = [{"position": [0.0, 0.0, 10.0], "kind": "takeoff", "t": 0.0}]
    photos: list[Photo] = []
    fly_leg(drone, leg, cfg, photos, passed, 0, t_limit=1e9)
    assert len(photos) == 1 and passed[-1]["kind"] == "photo"
    poly = np.array([w["position"] for w in passed])
    assert len(poly) >= len(pts)  # every bend is a waypoint of the replay
    flown = np.asarray(drone.p).reshape(-1, 3)
    assert polyline_distance(flown, poly).max() < 0.011
    times = [w["t"] for w in passed]
    assert times == sorted(times)
    # the way back along the flown path is recorded the same way
    n = len(passed)
    backtrack(drone, passed, None)
    back = np.array([w["position"] for w in passed[n - 1 :]])
    assert len(back) > 2
    assert polyline_distance(np.asarray(drone.p).reshape(-1, 3)[len(flown) :], back).max() < 0.011


def test_an_explorer_leg_faces_its_travel_shoots_on_the_interval_and_turns_to_its_frontier() -> (
    None
):
    """The frontier explorer's leg: camera level along the direction of travel (+x here), a photo
    every ``photo_interval`` seconds on the way, then a turn to the frontier (+y) and one photo."""
    import math

    cfg = OnlineConfig(planner="frontier")
    drone = Drone(cfg, np.array([0.0, 0.0, 10.0]), 0.0)
    pts = np.array([[5.0, 0.0, 10.0], [15.0, 0.0, 10.0]])
    yaw = np.array([np.nan, math.pi / 2])
    leg = Leg(pts, ["path", "photo"], yaw, np.zeros(2), [None, None], explore=True)
    passed: list[PassedPoint] = [{"position": [0.0, 0.0, 10.0], "kind": "takeoff", "t": 0.0}]
    photos: list[Photo] = []
    fly_leg(drone, leg, cfg, photos, passed, 0, t_limit=1e9)
    on_way, last = photos[:-1], photos[-1]
    assert len(on_way) >= 4  # 15 m at up to 3 m/s: more than 5 s of flight
    assert all(abs(p.yaw) < 1e-6 and p.pitch == 0.0 for p in on_way)
    gaps = np.diff([p.t for p in on_way])
    assert np.allclose(gaps, cfg.photo_interval, atol=0.06)  # on the 0.05 s sample grid
    assert abs(last.yaw - math.pi / 2) < 1e-6
    assert np.allclose(last.position, pts[-1], atol=1e-6)
    assert passed[-1]["kind"] == "photo" and abs(passed[-1]["yaw"] - math.pi / 2) < 1e-6

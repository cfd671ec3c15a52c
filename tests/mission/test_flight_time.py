"""The flight-time model (gatsbi_cli.mission.flight_time): closed-form runs, and the estimate of
the report and the sortie split against the flight simulator flying the written mission."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from gatsbi_cli.errors import UsageError
from gatsbi_cli.geo import GeoHome
from gatsbi_cli.mission import MissionConfig, export_mission
from gatsbi_cli.mission.flight_time import FlightModel
from gatsbi_cli.mission.sorties import leg_estimates, segment_costs, tour_order
from gatsbi_cli.report import build_report, flight_time_s
from gatsbi_cli.sim.flight import FlightConfig
from gatsbi_cli.sim.mission_flight import mission_trajectory, read_route
from tests.mission.routes import HOME
from tests.mission.test_sorties import LAUNCH, line_route


def test_runs_are_trapezoids():
    m = FlightModel(cruise=3.0, hold_s=0.0, accel=1.0)
    assert m.run_s(30.0) == pytest.approx(30 / 3 + 3 / 1)  # reaches 3 m/s after 4.5 m
    assert m.run_s(4.0) == pytest.approx(2 * math.sqrt(4.0))  # too short to reach 3 m/s
    assert m.run_s(9.0) == pytest.approx(6.0)  # the two cases meet at v^2 / a
    assert FlightModel(3.0, accel=0.0).run_s(30.0) == pytest.approx(10.0)
    slow = FlightModel(cruise=4.0, climb=1.0, descent=2.0, accel=0.0)
    assert slow.run_s(10.0, up_m=10.0) == pytest.approx(10.0)
    assert slow.run_s(10.0, down_m=10.0) == pytest.approx(5.0)
    assert slow.run_speed(10.0, up_m=5.0) == pytest.approx(2.5)
    with pytest.raises(UsageError, match="acceleration"):
        FlightModel(accel=-1.0).check()


def test_flight_stops_only_at_photos():
    m = FlightModel(cruise=2.0, hold_s=1.5, accel=1.0)
    pts = np.array([[0, 0, 2], [10, 0, 2], [20, 0, 2], [20, 10, 2]], dtype=float)
    # photo at index 2: runs 0 -> 2 (20 m, through the path point 1) and 2 -> 3 (10 m)
    want = (20 / 2 + 2) + (10 / 2 + 2) + 1.5 + m.climb_s(1.7)
    assert m.flight_s(pts, [2], 1.7) == pytest.approx(want)
    assert m.climb_s(1.7) == pytest.approx(2 * 2 * math.sqrt(1.7))


def test_estimate_agrees_with_the_flight_simulator(tmp_path: Path):
    """The line route (20 photos 2 m apart, legs of 2-22 m) written as a .plan and flown by
    ``gatsbi sim --fly-mission``'s trajectory: the report's estimate and the sortie split's cost
    of the whole tour agree with the simulated flight within 10 %; the constant-speed rule of
    earlier versions misses far more than that."""
    rd = line_route()
    plan = tmp_path / "line.plan"
    export_mission(rd, plan, MissionConfig(speed=3.0, hold_s=1.0), "plan")
    fc = FlightConfig(speed=3.0, climb_speed=1.5, rest_height=LAUNCH[2])
    route = read_route(plan, GeoHome(HOME["lat"], HOME["lon"], HOME["alt"], (0.0, 0.0, LAUNCH[2])))
    traj, shots = mission_trajectory(route, fc)
    flown_s = float(traj.t[-1] - traj.t[0])
    assert len(shots.t) == 20

    model = FlightModel(cruise=3.0, climb=1.5, descent=1.5, hold_s=1.0)
    rep = build_report(route=rd, speed=3.0, hold_s=1.0, model=model)["flight"]
    est = float(rep["estimated_time_s"])
    assert abs(est / flown_s - 1.0) < 0.10, (est, flown_s)

    t = tour_order(rd, LAUNCH)
    whole = segment_costs(t, model, *leg_estimates(t))[0, t.n - 1]
    assert abs(whole / flown_s - 1.0) < 0.10, (whole, flown_s)

    flown_m = float(np.linalg.norm(np.diff(rd.positions, axis=0), axis=1).sum())
    old = float(rep["constant_speed_time_s"])
    assert old == pytest.approx(flight_time_s(flown_m, 2.0, 20, 3.0, 1.0), abs=0.1)
    assert old < 0.7 * flown_s, (old, flown_s)

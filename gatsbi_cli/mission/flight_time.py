"""The flight-time model: one rule for the report, the sortie split and the mission simulator.

A mission is flown stop to stop: the drone stops at every photo point (it hovers the hold time
there with the gimbal set) and at the end, and flies through the path points between two stops
without stopping. Each stop-to-stop run of length ``L`` is a trapezoid speed profile: it
accelerates at ``accel`` to the run's speed ``v``, cruises, and brakes at ``accel``, taking
``L / v + v / accel`` seconds, or ``2 sqrt(L / accel)`` when the run is too short to reach
``v``. The run's speed blends the cruise, climb and descent speeds by the share of the run's
length that climbs or descends: ``v = cruise + (climb - cruise) up / L + (descent - cruise)
down / L``. A flight adds the vertical take-off climb from the launch point to the take-off
waypoint and the final descent (runs of their own) and one hold per photo. Heading and gimbal
turn while the drone flies and cost no time of their own.

``gatsbi sim --fly-mission`` flies missions with this profile (:mod:`gatsbi_cli.sim.mission_flight`),
so an estimate differs from a simulated flight only by the simulator's path details (its take-off
and landing points, the sampling step); ``tests/mission/test_flight_time.py`` compares the two.
With ``accel = 0`` the model is the constant-speed rule of earlier versions (flown length / speed
+ hold per photo), which leaves out the braking and the acceleration at every photo point: about
half of a real inspection flight's time.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from gatsbi_cli.errors import UsageError

#: m/s^2: the acceleration and braking of every stop-to-stop run (the simulator's; a cautious
#: value: PX4's and ArduPilot's default mission accelerations are 2.5-3 m/s^2)
ACCEL_M_S2 = 1.0


@dataclass(frozen=True)
class FlightModel:
    """Speeds (m/s), the hover per photo (s) and the acceleration (m/s^2, 0 = instant) of a
    flight; ``climb`` / ``descent`` None = the cruise speed."""

    cruise: float = 3.0
    climb: float | None = None
    descent: float | None = None
    hold_s: float = 1.0
    accel: float = ACCEL_M_S2

    def check(self) -> None:
        """Raise :class:`UsageError` naming the option of a value out of range."""
        for name, v in (
            ("speed", self.cruise),
            ("climb-speed", self.climb),
            ("descent-speed", self.descent),
        ):
            if v is not None and not (math.isfinite(v) and 0 < v <= 30):
                raise UsageError(f"--{name} {v!r} m/s must be in (0, 30]")
        if not (math.isfinite(self.hold_s) and 0 <= self.hold_s <= 600):
            raise UsageError(f"--hold {self.hold_s!r} s must be in [0, 600]")
        if not (math.isfinite(self.accel) and 0 <= self.accel <= 20):
            raise UsageError(f"acceleration {self.accel!r} m/s^2 must be in [0, 20]")

    @property
    def up(self) -> float:
        return self.climb or self.cruise

    @property
    def down(self) -> float:
        return self.descent or self.cruise

    def run_speed(self, length: float, up_m: float = 0.0, down_m: float = 0.0) -> float:
        """Speed (m/s) of a run of ``length`` metres that climbs ``up_m`` and descends ``down_m``."""
        if length <= 0:
            return self.cruise
        fu, fd = min(up_m / length, 1.0), min(down_m / length, 1.0)
        return self.cruise + (self.up - self.cruise) * fu + (self.down - self.cruise) * fd

    def run_s(self, length: float, up_m: float = 0.0, down_m: float = 0.0) -> float:
        """Seconds of one stop-to-stop run (trapezoid profile, see the module docstring)."""
        if length <= 1e-9:
            return 0.0
        v = self.run_speed(length, up_m, down_m)
        a = self.accel
        if a <= 0:
            return length / v
        if length < v * v / a:
            return 2.0 * math.sqrt(length / a)
        return length / v + v / a

    def runs_s(self, points: ArrayLike, stops: Sequence[int]) -> NDArray[np.float64]:
        """Seconds of the runs between consecutive ``stops`` (indices into ``points (N, 3)``,
        increasing) along the polyline: ``(len(stops) - 1,)``."""
        p = np.asarray(points, dtype=np.float64).reshape(-1, 3)
        d = np.diff(p, axis=0)
        seg = np.linalg.norm(d, axis=1)
        cl = np.concatenate([[0.0], np.cumsum(seg)])
        cu = np.concatenate([[0.0], np.cumsum(np.maximum(d[:, 2], 0.0))])
        cd = np.concatenate([[0.0], np.cumsum(np.maximum(-d[:, 2], 0.0))])
        s = list(stops)
        return np.array(
            [
                self.run_s(cl[b] - cl[a], cu[b] - cu[a], cd[b] - cd[a])
                for a, b in zip(s[:-1], s[1:], strict=True)
            ],
            dtype=np.float64,
        )

    def climb_s(self, climb_m: float) -> float:
        """Seconds of the vertical take-off climb and the final descent of ``climb_m`` each."""
        c = max(float(climb_m), 0.0)
        return self.run_s(c, up_m=c) + self.run_s(c, down_m=c)

    def flight_s(self, points: ArrayLike, photos: Sequence[int], climb_m: float) -> float:
        """Seconds of a whole flight: the climb, the polyline ``points (N, 3)`` from the take-off
        waypoint to the landing waypoint stopping at ``photos`` (indices) and at the end, one hold
        per photo, the descent."""
        p = np.asarray(points, dtype=np.float64).reshape(-1, 3)
        if len(p) == 0:
            return 0.0
        stops = sorted({0, *(int(i) for i in photos), len(p) - 1})
        return (
            float(self.runs_s(p, stops).sum()) + self.climb_s(climb_m) + len(photos) * self.hold_s
        )

    def to_json(self) -> dict[str, float]:
        return {
            "cruise_m_s": self.cruise,
            "climb_m_s": self.up,
            "descent_m_s": self.down,
            "hold_s": self.hold_s,
            "accel_m_s2": self.accel,
        }


#: How the estimate is made, for report.json and sorties.json.
RULE = (
    "stop at every photo point: runs between stops with a trapezoid speed profile (accel_m_s2), "
    "take-off climb and final descent, one hold per photo"
)

__all__ = ["ACCEL_M_S2", "RULE", "FlightModel"]

"""Small worlds and flights shared by the sim tests (kept tiny: a few sweeps at a coarse step)."""

from __future__ import annotations

from pathlib import Path

import pytest

from gatsbi_cli.sim import Flight, FlightConfig, LidarConfig, World, make_world, simulate_flight


def tiny_config(seed: int = 5, motion_distortion: bool = True) -> FlightConfig:
    """30 s of flight, one sweep in 10 kept (3 clouds), 2 degree azimuth step."""
    return FlightConfig(
        duration=30.0,
        decimate=10,
        seed=seed,
        motion_distortion=motion_distortion,
        lidar=LidarConfig(azimuth_step_deg=2.0),
    )


@pytest.fixture(scope="session")
def small_world() -> World:
    return make_world("box_girder", span=24.0, width=6.0, height=6.0, seed=3, heading_deg=25.0)


@pytest.fixture(scope="session")
def tiny_flight(small_world: World) -> Flight:
    return simulate_flight(small_world, tiny_config())


@pytest.fixture(scope="session")
def tiny_logs(tiny_flight: Flight, tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    """The tiny flight written in all three formats."""
    from gatsbi_cli.sim import write_log

    d = tmp_path_factory.mktemp("logs")
    paths = {"ros1": d / "t.bag", "mcap": d / "t.mcap", "ros2": d / "t_ros2"}
    for p in paths.values():
        write_log(tiny_flight, p, bridge_topic=True)
    return paths

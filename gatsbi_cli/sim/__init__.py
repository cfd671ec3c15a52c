"""Synthetic bridges, simulated LiDAR survey flights and the logs they make.

``make_world(kind, ...) -> World`` (labelled mesh, truth file via ``World.save``/``World.load``),
``simulate_flight(world, FlightConfig) -> Flight``, ``write_log(flight, path)``. open3d is
imported only when rays are cast.
"""

from gatsbi_cli.sim.bridges import KINDS
from gatsbi_cli.sim.flight import (
    Flight,
    FlightConfig,
    SimScan,
    Trajectory,
    build_trajectory,
    simulate_flight,
)
from gatsbi_cli.sim.lidar import LidarConfig, cast_rays
from gatsbi_cli.sim.mesh import LABEL_BRIDGE, LABEL_GROUND, LABEL_OTHER, MeshBuilder
from gatsbi_cli.sim.rosio import BRIDGE_TOPIC, CLOUD_TOPIC, POINT_DTYPE, format_for, write_log
from gatsbi_cli.sim.world import World, make_world

__all__ = [
    "BRIDGE_TOPIC",
    "CLOUD_TOPIC",
    "KINDS",
    "LABEL_BRIDGE",
    "LABEL_GROUND",
    "LABEL_OTHER",
    "POINT_DTYPE",
    "Flight",
    "FlightConfig",
    "LidarConfig",
    "MeshBuilder",
    "SimScan",
    "Trajectory",
    "World",
    "build_trajectory",
    "cast_rays",
    "format_for",
    "make_world",
    "simulate_flight",
    "write_log",
]

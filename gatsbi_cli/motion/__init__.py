"""Motion stage: collision-free legs (OMPL RRT-Connect) and lazy evaluation of GTSP edge costs.

``ompl`` is imported only by :mod:`gatsbi_cli.motion.planner`, and only when a leg is planned.
"""

from __future__ import annotations

from gatsbi_cli.motion.route import ROUTE_KIND, ROUTE_VERSION, Route, RouteConfig, route_tour
from gatsbi_cli.motion.safety import SafetyReport, check_route

__all__ = [
    "ROUTE_KIND",
    "ROUTE_VERSION",
    "Route",
    "RouteConfig",
    "SafetyReport",
    "check_route",
    "route_tour",
]

"""The one exception family of gatsbi.

Library code raises these; only the CLI turns them into ``error: ...`` lines and exit codes.
Messages say what was wrong, show the bad value with ``!r``, and say how to fix it.
"""

from __future__ import annotations


class GatsbiError(Exception):
    """Base of every error gatsbi raises on purpose. Exit status 1 (bad data)."""

    exit_code = 1


class UsageError(GatsbiError):
    """A bad option or option combination. Exit status 2."""

    exit_code = 2


class LogError(GatsbiError):
    """A log that cannot be opened or decoded, or lacks what is needed (topics, poses)."""


class MapError(GatsbiError):
    """A map artifact or OctoMap file that is missing, foreign, truncated or inconsistent."""


class SegmentError(GatsbiError):
    """Segmentation produced nothing usable (for example zero bridge voxels)."""


class PlanError(GatsbiError):
    """Viewpoint planning failed or a plan artifact is malformed."""


class InstanceError(GatsbiError):
    """A GTSP instance or tour file that is malformed."""


class SolverError(GatsbiError):
    """The GTSP solver could not produce a tour."""


class RouteError(GatsbiError):
    """Motion planning failed, or a route is malformed or unsafe."""


class MissionError(GatsbiError):
    """A mission cannot be exported (no home, no photo points) or a mission file is malformed."""


class SimError(GatsbiError):
    """Bad simulation parameters."""

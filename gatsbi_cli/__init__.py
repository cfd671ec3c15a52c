"""gatsbi: GTSP-based photo-inspection missions for bridges from recorded drone logs."""

from gatsbi_cli._version import __version__

__all__ = ["__version__"]

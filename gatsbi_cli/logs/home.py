"""A ``--home`` checked against the log's own geo-reference (lives beside the log reader, so
that :mod:`gatsbi_cli.geo` stays below :mod:`gatsbi_cli.logs`)."""

from __future__ import annotations

import os
from collections.abc import Sequence

from gatsbi_cli.geo import GeoHome, check_home_near


def check_home_against_log(
    home: GeoHome | None,
    log: str | os.PathLike[str] | Sequence[str | os.PathLike[str]],
    force: bool = False,
    pose_topic: str | None = None,
) -> str | None:
    """:func:`gatsbi_cli.geo.check_home_near` against the first valid NavSatFix of ``log`` (a
    log path): None when close enough (or no home), a note with ``force``, else an error."""
    if home is None:
        return None
    from gatsbi_cli.logs import open_log

    return check_home_near(home, open_log(log).geo_home(pose_topic=pose_topic), force=force)

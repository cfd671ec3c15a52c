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
    """:func:`gatsbi_cli.geo.check_home_near` against the first valid NavSatFix of a log.

    Parameters
    ----------
    home : GeoHome, optional
        The ``--home`` given; None passes.
    log : str, os.PathLike or sequence of them
        The log (see :func:`gatsbi_cli.logs.open_log`).
    force : bool
        Let a far home through with a note.
    pose_topic : str, optional
        The pose topic the NavSatFix is matched with.

    Returns
    -------
    str or None
        A note when ``force`` lets a far home through, else None.

    Raises
    ------
    GatsbiError
        The home is far from the log's NavSatFix.
    LogError
        The log cannot be read.
    """
    if home is None:
        return None
    from gatsbi_cli.logs import open_log

    return check_home_near(home, open_log(log).geo_home(pose_topic=pose_topic), force=force)

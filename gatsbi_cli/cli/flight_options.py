"""Options of inspections over several flights, shared by ``gatsbi map`` and ``gatsbi run``
(kept beside :mod:`gatsbi_cli.cli.options`, which is at its size limit)."""

from __future__ import annotations

from collections.abc import Callable
from typing import Any, TypeVar

import click

from gatsbi_cli.cli.options import _apply

F = TypeVar("F", bound=Callable[..., Any])


def flight_options(for_run: bool = False) -> Callable[[F], F]:
    """``--into`` (and ``--previous`` for run), ``--photo-topic``, ``--flown-mission``."""
    opts = []
    if for_run:
        opts.append(
            click.option(
                "--previous",
                type=click.Path(file_okay=False),
                default=None,
                metavar="OUTDIR",
                help="Output folder of the earlier 'gatsbi run' of this site: insert LOG's scans "
                "into its map, mark what LOG's photos saw as inspected, plan only the rest.",
            )
        )
    opts += [
        click.option(
            "--into",
            type=click.Path(dir_okay=False),
            default=None,
            metavar="MAP",
            help="Site map (.gmap) of the earlier flights: LOG's scans are inserted into it and "
            "LOG's photos recorded (one frame through NavSatFix; another site is refused).",
        ),
        click.option(
            "--photo-topic",
            default=None,
            help="The photo events of LOG: a mavros_msgs/CameraImageCaptured topic, or a "
            "sensor_msgs/Image / CompressedImage topic (with --flown-mission) [default: the only one].",
        ),
        click.option(
            "--flown-mission",
            type=click.Path(dir_okay=False),
            default=None,
            metavar="MISSION",
            help="The mission LOG flew (.plan / .waypoints): gimbal pitch for image stamps, or, "
            "without photo events, its photo points the flight passed within their acceptance "
            "radius.",
        ),
    ]
    return _apply(opts)


def flights_config(o: dict[str, Any]) -> Any:
    """FlightsConfig from the parsed options, or None without ``--previous`` / ``--into``."""
    from gatsbi_cli.errors import UsageError
    from gatsbi_cli.flights import FlightsConfig

    prev, into = o.get("previous"), o.get("into")
    if prev is None and into is None:
        for name in ("photo_topic", "flown_mission"):
            if o.get(name) is not None:
                opt = "--previous or --into" if "previous" in o else "--into"
                raise UsageError(f"--{name.replace('_', '-')} needs {opt} (the earlier flights)")
        return None
    if prev is not None and into is not None:
        raise UsageError("--previous and --into exclude each other; give one")
    cfg = FlightsConfig(prev, into, o.get("photo_topic"), o.get("flown_mission"))
    cfg.map_path()
    return cfg

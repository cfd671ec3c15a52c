"""The map and segment stages' options, shared by ``gatsbi map``, ``gatsbi segment`` and ``gatsbi run``.

Same rules as :mod:`gatsbi_cli.cli.options` (one definition per option, run's own defaults in
:data:`~gatsbi_cli.cli.options.RUN_DEFAULTS`); split out to keep each module short.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import click

from gatsbi_cli.cli.common import parse_floats
from gatsbi_cli.cli.options import (
    F,
    _apply,
    extrinsic_rad,
    parse_labels,
    parse_yawed_box,
)
from gatsbi_cli.errors import UsageError

# ------------------------------------------------------------------------------------------- map


def map_options(for_run: bool = False) -> Callable[[F], F]:
    """Options of ``gatsbi map`` (``--start``/``--end`` log window only on the stage command,
    where ``gatsbi run`` uses ``--start`` for the take-off point)."""
    opts: list[Callable[[F], F]] = [
        click.option(
            "--res", type=float, default=0.5, show_default=True, help="Map voxel edge, metres."
        ),
        click.option(
            "--max-range",
            type=float,
            default=40.0,
            show_default=True,
            help="Longer rays clear space only up to this range (m) and mark nothing occupied.",
        ),
        click.option(
            "--min-range",
            type=float,
            default=0.0,
            show_default=True,
            help="Points closer than this (m) are dropped (body, propellers).",
        ),
        click.option(
            "--cloud-topic", default=None, help="PointCloud2 topic [default: the only candidate]."
        ),
        click.option(
            "--pose-topic",
            default=None,
            help="Pose topic (PoseStamped, PoseWithCovarianceStamped, Odometry, or /tf) "
            "[default: the only pose topic, else TF].",
        ),
        click.option(
            "--extrinsic",
            default=None,
            help="Body->LiDAR x,y,z,roll,pitch,yaw (metres, degrees, as gatsbi sim takes it), "
            "overriding TF.",
        ),
        click.option(
            "--bridge-topic",
            default=None,
            help="Cloud topic of already-segmented bridge points: builds the bridge grid.",
        ),
        click.option(
            "--bridge-label-field",
            default=None,
            help="Per-point label field (e.g. label): points with --bridge-label values build "
            "the bridge grid.",
        ),
        click.option(
            "--bridge-label",
            "bridge_label",
            multiple=True,
            help="Bridge label value(s) N[,M...] of --bridge-label-field; repeatable.",
        ),
        click.option(
            "--prob-hit",
            type=float,
            default=0.7,
            show_default=True,
            help="Sensor model: P(occupied | hit).",
        ),
        click.option(
            "--prob-miss",
            type=float,
            default=0.4,
            show_default=True,
            help="Sensor model: P(occupied | pass-through).",
        ),
        click.option(
            "--clamp-min",
            type=float,
            default=0.1192,
            show_default=True,
            help="Lower probability clamp.",
        ),
        click.option(
            "--clamp-max",
            type=float,
            default=0.971,
            show_default=True,
            help="Upper probability clamp.",
        ),
        click.option(
            "--threshold",
            type=float,
            default=0.5,
            show_default=True,
            help="Occupied when probability >= this.",
        ),
    ]
    if not for_run:
        opts += [
            click.option(
                "--start",
                type=float,
                default=None,
                help="Use scans from this many seconds after the log start.",
            ),
            click.option(
                "--end",
                type=float,
                default=None,
                help="Use scans up to this many seconds after the log start.",
            ),
        ]
    return _apply(opts)


def map_config(o: dict[str, Any], window: bool = True) -> Any:
    """MapConfig from the parsed map options (a bad value is a usage error, exit 2)."""
    from gatsbi_cli.errors import MapError
    from gatsbi_cli.grid.mapping import MapConfig

    ext = o.get("extrinsic")
    e = parse_floats(ext, 6, "--extrinsic", "0,0,0.1,0,0,0") if ext else None
    try:
        return MapConfig(
            res=o["res"],
            max_range=o["max_range"],
            min_range=o["min_range"],
            prob_hit=o["prob_hit"],
            prob_miss=o["prob_miss"],
            clamp_min=o["clamp_min"],
            clamp_max=o["clamp_max"],
            threshold=o["threshold"],
            cloud_topic=o["cloud_topic"],
            pose_topic=o["pose_topic"],
            bridge_topic=o["bridge_topic"],
            bridge_label_field=o["bridge_label_field"],
            bridge_labels=parse_labels(o["bridge_label"]),
            start=o.get("start") if window else None,
            end=o.get("end") if window else None,
            extrinsic=extrinsic_rad(e) if e else None,
        )
    except MapError as exc:
        raise UsageError(str(exc)) from None


# --------------------------------------------------------------------------------------- segment


def segment_options(for_run: bool = False) -> Callable[[F], F]:
    """Options of ``gatsbi segment``."""
    return _apply(
        [
            click.option(
                "--box",
                "boxes",
                multiple=True,
                metavar="x0,y0,z0:x1,y1,z1[@YAW]",
                help="Bridge box (m, map frame; yaw in degrees about the box centre as @YAW or "
                ":YAW, or --box-yaw); repeatable.",
            ),
            click.option(
                "--box-yaw",
                "box_yaws",
                type=float,
                multiple=True,
                help="Yaw (deg, CCW about +z, about the box centre) of the --box: once for all "
                "boxes or once per box.",
            ),
            click.option(
                "--exclude-box",
                "exclude",
                multiple=True,
                metavar="x0,y0,z0:x1,y1,z1[@YAW]",
                help="Voxels in this box are never bridge; repeatable.",
            ),
            click.option(
                "--inspected-box",
                "inspected",
                multiple=True,
                metavar="x0,y0,z0:x1,y1,z1[@YAW]",
                help="Bridge voxels in this box are already inspected (V_BI); repeatable.",
            ),
            click.option(
                "--min-hits",
                type=float,
                default=0.0,
                show_default=True,
                help="Keep bridge voxels with at least the evidence of K unopposed hits: "
                "log-odds >= K*logodds(prob_hit) in the bridge grid (or the env grid without "
                "one). 0 = occupied.",
            ),
            click.option(
                "--bridge-grid/--no-bridge-grid",
                "bridge_grid",
                default=None,
                help="Use the bridge grid built at map time [default: when the map has one].",
            ),
        ]
    )


def segment_config(o: dict[str, Any]) -> Any:
    """SegmentConfig from the parsed segment options."""
    from gatsbi_cli.errors import SegmentError
    from gatsbi_cli.segment import SegmentConfig

    parsed = [parse_yawed_box(b, "--box") for b in o["boxes"]]
    box_yaws = tuple(o["box_yaws"])
    if box_yaws and not parsed:
        raise UsageError("--box-yaw needs a --box")
    if len(box_yaws) not in (0, 1, len(parsed)):
        raise UsageError(
            f"give --box-yaw once for all boxes or once per --box ({len(parsed)} boxes, "
            f"{len(box_yaws)} yaws)"
        )
    if box_yaws and any(y is not None for _, _, y in parsed):
        raise UsageError("give a box's yaw either inside --box (@YAW) or with --box-yaw, not both")
    yaws = list(box_yaws) * len(parsed) if len(box_yaws) == 1 else list(box_yaws)
    if not yaws:
        yaws = [y or 0.0 for _, _, y in parsed]
    if not all(abs(y) <= 360 for y in yaws):
        raise UsageError(f"--box-yaw {yaws!r} must be degrees in [-360, 360]")

    def others(key: str, option: str) -> list[tuple[Any, Any, float]]:
        return [(lo, hi, y or 0.0) for lo, hi, y in (parse_yawed_box(b, option) for b in o[key])]

    try:
        return SegmentConfig(
            boxes=[(lo, hi, y) for (lo, hi, _), y in zip(parsed, yaws, strict=True)],
            exclude_boxes=others("exclude", "--exclude-box"),
            inspected_boxes=others("inspected", "--inspected-box"),
            min_hits=o["min_hits"],
            use_bridge_grid=o["bridge_grid"],
        )
    except SegmentError as exc:
        raise UsageError(str(exc)) from None

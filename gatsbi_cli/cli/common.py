"""Helpers shared by the subcommand modules: verbosity, progress bars, JSON output, parsers."""

from __future__ import annotations

import json
import sys
from collections.abc import Iterable, Iterator
from typing import Any, TypeVar

import click

from gatsbi_cli.errors import UsageError
from gatsbi_cli.fileio import json_default

T = TypeVar("T")


def verbosity(ctx: click.Context | None = None) -> int:
    """0 normal, 1 -v, 2 -vv; -1 with --quiet."""
    ctx = ctx or click.get_current_context(silent=True)
    obj = (ctx.find_root().obj if ctx else None) or {}
    return -1 if obj.get("quiet") else int(obj.get("verbose", 0))


def note(msg: str) -> None:
    """A message for the user on stderr, unless --quiet."""
    if verbosity() >= 0:
        click.echo(msg, err=True)


def progress(items: Iterable[T], label: str, length: int | None = None) -> Iterator[T]:
    """Progress bar on stderr when stderr is a terminal and not --quiet; else a plain pass-through."""
    if verbosity() < 0 or not sys.stderr.isatty():
        yield from items
        return
    with click.progressbar(items, length=length, label=label, file=sys.stderr) as bar:
        yield from bar


def echo_json(doc: Any) -> None:
    """Print ``doc`` as one JSON document on stdout."""
    click.echo(json.dumps(doc, indent=1, allow_nan=False, default=json_default))


def parse_floats(text: str, n: int, option: str, example: str) -> tuple[float, ...]:
    """Parse ``n`` comma-separated finite floats for ``option``; clear UsageError otherwise."""
    import math

    parts = text.split(",")
    try:
        vals = tuple(float(p) for p in parts)
    except ValueError:
        vals = ()
    if len(vals) != n or not all(math.isfinite(v) for v in vals):
        raise UsageError(f"{option} {text!r} must be {n} comma-separated numbers, e.g. {example}")
    return vals


def parse_range(
    text: str, option: str, example: str, allow_equal: bool = False
) -> tuple[float, float]:
    """Parse ``MIN:MAX`` with MIN < MAX (or <= with ``allow_equal``)."""
    import math

    parts = text.split(":")
    try:
        lo, hi = (float(p) for p in parts)
    except ValueError:
        raise UsageError(f"{option} {text!r} must be MIN:MAX, e.g. {example}") from None
    if not (math.isfinite(lo) and math.isfinite(hi)) or lo > hi or (lo == hi and not allow_equal):
        raise UsageError(f"{option} {text!r}: MIN must be less than MAX, e.g. {example}")
    return lo, hi


def parse_box(
    text: str, option: str = "--box"
) -> tuple[tuple[float, float, float], tuple[float, float, float]]:
    """Parse ``x0,y0,z0:x1,y1,z1`` into (lower, upper) corners; every lower < upper."""
    ex = "10,-4,2:52,6,14"
    halves = text.split(":")
    if len(halves) != 2:
        raise UsageError(f"{option} {text!r} must be x0,y0,z0:x1,y1,z1, e.g. {ex}")
    lo = parse_floats(halves[0], 3, option, ex)
    hi = parse_floats(halves[1], 3, option, ex)
    if not all(a < b for a, b in zip(lo, hi, strict=True)):
        raise UsageError(
            f"{option} {text!r} is inverted or empty: each of x0,y0,z0 must be below x1,y1,z1"
        )
    return (lo[0], lo[1], lo[2]), (hi[0], hi[1], hi[2])

"""``gatsbi report OUTDIR``: re-render report.json, the table and the pictures of a run folder."""

from __future__ import annotations

import click

from gatsbi_cli.cli.common import echo_json, note


@click.command("report")
@click.argument("outdir", type=click.Path(file_okay=False))
@click.option(
    "--speed",
    type=float,
    default=None,
    help="Speed for the flight-time estimate in m/s [default: the run's].",
)
@click.option(
    "--hold",
    "hold_s",
    type=float,
    default=None,
    help="Hover seconds per photo [default: the run's].",
)
@click.option("--no-pictures", is_flag=True, help="Only report.json and the table.")
@click.option(
    "--json", "as_json", is_flag=True, help="Print report.json on stdout instead of the table."
)
def cmd(
    outdir: str, speed: float | None, hold_s: float | None, no_pictures: bool, as_json: bool
) -> None:
    """Rebuild OUTDIR/report.json and OUTDIR/{top,side}.png from the artifacts of 'gatsbi run'."""
    import math

    from gatsbi_cli.errors import UsageError
    from gatsbi_cli.report import render_outdir, report_table
    from gatsbi_cli.runfolder import check_run_folder

    if speed is not None and not (math.isfinite(speed) and 0 < speed <= 30):
        raise UsageError(f"--speed {speed!r} m/s must be in (0, 30]")
    if hold_s is not None and not (math.isfinite(hold_s) and 0 <= hold_s <= 600):
        raise UsageError(f"--hold {hold_s!r} s must be in [0, 600]")
    check_run_folder(outdir)  # one run's artifacts only, not a mix
    doc = render_outdir(outdir, speed=speed, hold_s=hold_s, pictures=not no_pictures)
    if as_json:
        echo_json(doc)
    else:
        click.echo(report_table(doc))
    if doc.get("pictures"):
        note(f"pictures: {', '.join(doc['pictures'])} in {outdir}")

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
    from gatsbi_cli.report import render_outdir, report_table

    doc = render_outdir(outdir, speed=speed, hold_s=hold_s, pictures=not no_pictures)
    if as_json:
        echo_json(doc)
    else:
        click.echo(report_table(doc))
    if doc.get("pictures"):
        note(f"pictures: {', '.join(doc['pictures'])} in {outdir}")

"""The ``gatsbi`` click group.

Subcommands are loaded lazily (``gatsbi --help`` imports none of them), so start-up stays at
click's own cost. Every :class:`~gatsbi_cli.errors.GatsbiError` becomes one ``error: ...`` line
on stderr with its exit status (1 bad data, 2 usage); ``-v`` shows the traceback too.
"""

from __future__ import annotations

import importlib
import logging
import os
import sys
import warnings
from typing import Any

# NumPy's OpenBLAS starts a thread per core when NumPy is imported, and they spin: about 0.1
# CPU-s of a short command. gatsbi's heavy work is in its own kernels, not in BLAS, so one BLAS
# thread unless the user chose otherwise (set before anything imports NumPy).
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import click

from gatsbi_cli._version import __version__
from gatsbi_cli.errors import GatsbiError

# name -> (module under gatsbi_cli.cli, one-line help shown by ``gatsbi --help``)
COMMANDS: dict[str, tuple[str, str]] = {
    "info": ("info", "Describe a recorded log: topics, types, counts, frames, span."),
    "sim": ("sim", "Simulate a LiDAR survey flight around a synthetic bridge and write a log."),
    "map": ("map", "Build the OctoMap-style occupancy map of a log."),
    "segment": ("segment", "Classify map voxels: free, obstacle, bridge (V_BN), inspected (V_BI)."),
    "export-map": ("export_map", "Export a map as OctoMap .bt/.ot, PLY or PCD."),
    "plan": ("plan", "Find viewpoints and write the GTSP instance (GTSPLIB)."),
    "solve": ("solve", "Solve a GTSP instance (any GTSPLIB file)."),
    "route": (
        "route",
        "Collision-free legs (grid search, RRT-Connect), lazy edge checks, re-solves.",
    ),
    "export-mission": (
        "export_mission",
        "Export a route as a QGroundControl .plan, WPL, KML, GeoJSON or CSV.",
    ),
    "run": ("run", "Run map, segment, plan, solve, route and export in one go."),
    "report": ("report", "Re-render the report and pictures of a 'gatsbi run' output folder."),
    "warm-up": ("warmup", "Compile every kernel once, so the first real job is fast."),
    "simulate": (
        "simulate",
        "Fly the online GATSBI inspection (or frontier baseline) in a sim world.",
    ),
}


class LazyGroup(click.Group):
    """A group whose subcommands are imported only when invoked (or asked for help)."""

    def list_commands(self, ctx: click.Context) -> list[str]:
        """The subcommand names, in the order of ``COMMANDS``."""
        return list(COMMANDS)

    def get_command(self, ctx: click.Context, cmd_name: str) -> click.Command | None:
        """Import subcommand ``cmd_name`` only now (keeps ``gatsbi --help`` fast); None if unknown."""
        entry = COMMANDS.get(cmd_name)
        if entry is None:
            return None
        module = importlib.import_module(f"gatsbi_cli.cli.{entry[0]}")
        cmd: click.Command = module.cmd
        return cmd

    def format_commands(self, ctx: click.Context, formatter: click.HelpFormatter) -> None:
        """List the subcommands with their one-line help, without importing them."""
        rows = [(name, help_) for name, (_, help_) in COMMANDS.items()]
        with formatter.section("Commands"):
            formatter.write_dl(rows)


@click.group(cls=LazyGroup, context_settings={"help_option_names": ["-h", "--help"]})
@click.version_option(__version__, "-V", "--version", prog_name="gatsbi")
@click.option(
    "-v",
    "--verbose",
    count=True,
    help="More messages on stderr (-vv for debug); tracebacks on errors.",
)
@click.option("-q", "--quiet", is_flag=True, help="Only errors on stderr; no progress bars.")
@click.pass_context
def cli(ctx: click.Context, verbose: int, quiet: bool) -> None:
    """gatsbi: from a recorded drone flight near a bridge to a photo-inspection mission.

    Logs and progress go to stderr; results and --json summaries to stdout.
    """
    ctx.ensure_object(dict)
    ctx.obj["verbose"] = 0 if quiet else verbose
    ctx.obj["quiet"] = quiet
    level = (
        logging.ERROR if quiet else (logging.WARNING, logging.INFO, logging.DEBUG)[min(verbose, 2)]
    )
    logging.basicConfig(level=level, format="%(levelname)s: %(message)s", stream=sys.stderr)


def _verbose_requested(argv: list[str]) -> bool:
    for a in argv:
        if a == "--":
            break
        if a == "--verbose" or (
            a.startswith("-") and not a.startswith("--") and "v" in a[1:] and a[1:].strip("v") == ""
        ):
            return True
    return False


def main(argv: list[str] | None = None) -> None:
    """Console-script entry point: run the group, turn errors into one line and an exit status."""
    args = sys.argv[1:] if argv is None else argv
    verbose = _verbose_requested(args)
    # numba says once that Debian's TBB is too old for its TBB layer and falls back to another
    # threading layer by itself; the user can do nothing about it, so it is not shown
    warnings.filterwarnings("ignore", message="The TBB threading layer requires")
    try:
        rv: Any = cli.main(args=args, prog_name="gatsbi", standalone_mode=False)
    except click.exceptions.Exit as exc:
        sys.exit(exc.exit_code)
    except click.Abort:
        click.echo("error: interrupted", err=True)
        sys.exit(130)
    except click.UsageError as exc:
        hint = f" (see '{exc.ctx.command_path} --help')" if exc.ctx is not None else ""
        click.echo(f"error: {exc.format_message()}{hint}", err=True)
        sys.exit(2)
    except click.ClickException as exc:
        click.echo(f"error: {exc.format_message()}", err=True)
        sys.exit(exc.exit_code)
    except GatsbiError as exc:
        if verbose:
            import traceback

            traceback.print_exc()
        click.echo(f"error: {exc}", err=True)
        sys.exit(exc.exit_code)
    except KeyboardInterrupt:
        click.echo("error: interrupted", err=True)
        sys.exit(130)
    except BrokenPipeError:
        sys.exit(141)
    except OSError as exc:  # a file error no stage turned into a GatsbiError: still one line
        if verbose:
            import traceback

            traceback.print_exc()
        where = f" {exc.filename!r}" if exc.filename else ""
        click.echo(f"error: cannot access{where}: {exc.strerror or exc}", err=True)
        sys.exit(1)
    except MemoryError:
        if verbose:
            import traceback

            traceback.print_exc()
        click.echo(
            "error: out of memory; use a coarser --res, a shorter log window or fewer viewpoints",
            err=True,
        )
        sys.exit(1)
    if isinstance(rv, int) and rv:
        sys.exit(rv)

"""The click group: version, one-line errors with exit codes, fast start-up without heavy imports."""

from __future__ import annotations

import subprocess
import sys

import pytest

from gatsbi_cli import __version__
from gatsbi_cli.cli.main import COMMANDS
from tests.conftest import ROOT, run_cli, run_gatsbi

HEAVY = ("open3d", "ompl", "numba", "matplotlib", "scipy.spatial", "rosbags")


def test_version_comes_from_the_one_source() -> None:
    code, out, _ = run_cli(["--version"])
    assert code == 0
    assert out.strip() == f"gatsbi, version {__version__}"


def test_unknown_command_is_a_usage_error_on_one_line() -> None:
    proc = run_gatsbi(["no-such-command"])
    assert proc.returncode == 2
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error: ")
    assert "Traceback" not in proc.stderr


def test_bad_option_is_a_usage_error() -> None:
    proc = run_gatsbi(["--no-such-flag"])
    assert proc.returncode == 2
    assert proc.stderr.startswith("error: ") and "no-such-flag" in proc.stderr


def test_help_lists_every_subcommand() -> None:
    code, out, _ = run_cli(["--help"])
    assert code == 0
    for name in COMMANDS:
        assert name in out


@pytest.mark.parametrize("args", [["--help"], ["--version"]])
def test_start_up_imports_no_heavy_library(args: list[str]) -> None:
    code = (
        "import sys\n"
        "from gatsbi_cli.cli.main import main\n"
        "try:\n"
        f"    main({args!r})\n"
        "except SystemExit:\n"
        "    pass\n"
        "print(' '.join(sorted(m for m in sys.modules)))\n"
    )
    proc = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, cwd=ROOT, check=True
    )
    loaded = set(proc.stdout.split())
    for heavy in HEAVY:
        assert heavy not in loaded, f"{heavy} imported by 'gatsbi {' '.join(args)}'"
    assert "numpy" not in loaded


def test_python_dash_m_entry_point() -> None:
    proc = run_gatsbi(["--version"])
    assert proc.returncode == 0 and __version__ in proc.stdout


def test_shell_completion_is_clicks_own() -> None:
    import os

    env = dict(os.environ, COMP_WORDS="gatsbi ex", COMP_CWORD="1", _GATSBI_COMPLETE="bash_complete")
    proc = subprocess.run(
        [sys.executable, "-m", "gatsbi_cli"], capture_output=True, text=True, cwd=ROOT, env=env
    )
    assert "plain,export-map" in proc.stdout.splitlines()
    assert "plain,export-mission" in proc.stdout.splitlines()

"""Shared test fixtures: where the read-only real files live, and ways to run the CLI."""

from __future__ import annotations

import contextlib
import io
import os
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
SHARED = Path(os.environ.get("GATSBI_SHARED", ROOT.parent / "shared"))
SAMPLE_DATA = ROOT / "sample_data"


@pytest.fixture(scope="session")
def shared_dir() -> Path:
    """``../shared`` (or $GATSBI_SHARED); tests that need it skip with a reason when absent."""
    if not SHARED.is_dir():
        pytest.skip(f"shared folder {SHARED} absent (set GATSBI_SHARED to run tests on real files)")
    return SHARED


@pytest.fixture(scope="session")
def real_logs(shared_dir: Path) -> Path:
    d = shared_dir / "real-logs"
    if not d.is_dir():
        pytest.skip(f"{d} absent")
    return d


def run_cli(args: list[str], stdin: str | None = None) -> tuple[int, str, str]:
    """Run ``gatsbi ARGS`` in-process through the real entry point; return (status, stdout, stderr)."""
    from gatsbi_cli.cli.main import main

    out, err = io.StringIO(), io.StringIO()
    old_in = sys.stdin
    if stdin is not None:
        sys.stdin = io.StringIO(stdin)
    code = 0
    try:
        with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
            try:
                main(args)
            except SystemExit as exc:
                code = exc.code if isinstance(exc.code, int) else (0 if exc.code is None else 1)
    finally:
        sys.stdin = old_in
    return code, out.getvalue(), err.getvalue()


def run_gatsbi(
    args: list[str], stdin: str | None = None, timeout: float = 300
) -> subprocess.CompletedProcess[str]:
    """Run ``python -m gatsbi_cli ARGS`` in a child process (real exit status, real stderr)."""
    return subprocess.run(
        [sys.executable, "-m", "gatsbi_cli", *args],
        input=stdin,
        capture_output=True,
        text=True,
        timeout=timeout,
        cwd=ROOT,
    )

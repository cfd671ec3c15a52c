"""``gatsbi warm-up``: registered, light to list, and its check of numba's cache."""

from __future__ import annotations

import json
import re
import subprocess
import sys
from pathlib import Path

from tests.conftest import ROOT, run_gatsbi


def test_warm_up_is_a_listed_command_with_help() -> None:
    r = run_gatsbi(["--help"])
    assert r.returncode == 0 and re.search(
        r"^\s+warm-up\s+Compile every kernel once", r.stdout, re.M
    )
    r = run_gatsbi(["warm-up", "--help"])
    assert r.returncode == 0 and "NUMBA_CACHE_DIR" in r.stdout


def _cached_kernels() -> set[str]:
    """``module.function`` of every top-level ``@njit(cache=True)`` function, and every
    ``name = njit(cache=True)(function)``, without inline="always"."""
    from gatsbi_cli.cli.warmup import KERNEL_MODULES

    out = set()
    for mod in KERNEL_MODULES:
        src = (ROOT / "gatsbi_cli" / (mod.replace(".", "/") + ".py")).read_text()
        for m in re.finditer(r"^@njit\(([^)]*)\)\s*\n(?:@.*\n)*def (\w+)", src, re.M):
            if "cache=True" in m.group(1) and 'inline="always"' not in m.group(1):
                out.add(f"{mod}.{m.group(2)}")
        for m in re.finditer(r"^(\w+) = njit\(([^)]*)\)\(\w+\)", src, re.M):
            if "cache=True" in m.group(2) and 'inline="always"' not in m.group(2):
                out.add(f"{mod}.{m.group(1)}")
    return out


def test_empty_cache_lists_every_kernel_and_no_inline_helper(tmp_path: Path) -> None:
    """With an empty NUMBA_CACHE_DIR every cached kernel is reported as not compiled, and the
    inline="always" helpers (compiled into their callers) never are."""
    code = "import json; from gatsbi_cli.cli.warmup import not_compiled; print(json.dumps(not_compiled()))"
    env = {"NUMBA_CACHE_DIR": str(tmp_path), "PATH": "/usr/bin:/bin"}
    r = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, cwd=ROOT, env=env, timeout=120
    )
    assert r.returncode == 0, r.stderr
    assert set(json.loads(r.stdout)) == _cached_kernels()
    assert "grid._kernels.integrate_scan" in _cached_kernels()

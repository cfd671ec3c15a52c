"""``gatsbi warm-up``: registered, light to list, and its check of numba's cache."""

from __future__ import annotations

import json
import os
import re
import subprocess
import sys
from pathlib import Path

import pytest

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


@pytest.mark.parametrize("kernels", ["c", "numba"])
def test_empty_cache_lists_every_kernel_and_no_inline_helper(tmp_path: Path, kernels: str) -> None:
    """With an empty NUMBA_CACHE_DIR every cached kernel is reported as not compiled, and the
    inline="always" helpers (compiled into their callers) never are; the numba twins of the C
    extensions only when they run (``GATSBI_KERNELS=numba``), not beside their C kernels."""
    from gatsbi_cli.ckernels import TWINS, is_twin_unused

    code = "import json; from gatsbi_cli.cli.warmup import not_compiled; print(json.dumps(not_compiled()))"
    env = {"NUMBA_CACHE_DIR": str(tmp_path), "PATH": "/usr/bin:/bin", "GATSBI_KERNELS": kernels}
    r = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, cwd=ROOT, env=env, timeout=120
    )
    assert r.returncode == 0, r.stderr
    twins = [t for ts in TWINS.values() for t in ts]
    fallback = {k for k in _cached_kernels() if is_twin_unused(k, twins)}
    assert {"grid._kernels.integrate_scan", "motion._gridpath.astar"} <= fallback
    assert "gtsp._klns.lns_chunk" not in fallback  # the solver: numba only
    want = _cached_kernels() if kernels == "numba" else _cached_kernels() - fallback
    assert set(json.loads(r.stdout)) == want


def test_every_module_defining_a_kernel_is_checked_by_warm_up() -> None:
    """Each module of the package that defines a numba dispatcher (``@njit`` or ``= njit(``)
    is one of the modules warm-up checks (it also lists gtsp._kernels, which re-exports them);
    a new kernel module left out would fail here."""
    from gatsbi_cli.cli.warmup import KERNEL_MODULES

    pkg = ROOT / "gatsbi_cli"
    defining = set()
    for path in pkg.rglob("*.py"):
        if re.search(r"^(?:@(?:numba\.)?njit\b|\w+ = (?:numba\.)?njit\()", path.read_text(), re.M):
            defining.add(".".join(path.relative_to(pkg).with_suffix("").parts))
    assert "inspect._cover_kernels" in defining
    assert defining <= set(KERNEL_MODULES), sorted(defining - set(KERNEL_MODULES))


def test_direct_step_compiles_the_kernels_no_command_reaches() -> None:
    """The warm-up step for the kernels the commands leave out gives each a compiled version
    (the five the flight never reaches, ``_formula_call`` with --large), here with the kernels on the
    numba twins of the C extensions (with them, these are not numba's to compile)."""
    names = [
        "grid._kernels.lookup",
        "grid._kernels_mt.integrate_two",
        "gtsp._kdist._formula_call",
        "inspect._surface_kernels.free_candidates",
        "motion._edt.voxel_sq_distance",
    ]
    code = (
        "import importlib, json\n"
        "from gatsbi_cli.cli.warmup import _direct_kernels\n"
        f"names = {names!r}\n"
        "_direct_kernels(True)\n"
        "def sigs(n):\n"
        "    mod, fn = n.rsplit('.', 1)\n"
        "    return len(getattr(importlib.import_module('gatsbi_cli.' + mod), fn).signatures)\n"
        "print(json.dumps({n: sigs(n) for n in names}))\n"
    )
    env = dict(os.environ, GATSBI_KERNELS="numba")
    r = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, cwd=ROOT, env=env, timeout=300
    )
    assert r.returncode == 0, r.stderr
    assert json.loads(r.stdout.splitlines()[-1]) == dict.fromkeys(names, 1)


def test_warm_up_reports_every_extension_the_install_builds() -> None:
    """``ckernels.EXTENSIONS`` (what ``warm-up --json`` reports as ``c_kernels``) is the list
    ``setup.py`` builds, the log reader's too."""
    from gatsbi_cli.ckernels import EXTENSIONS

    src = (ROOT / "setup.py").read_text()
    built = re.findall(r'"(\w+\._c\w+)"', src)
    assert "logs._clogs" in built and sorted(built) == sorted(EXTENSIONS)


def test_solver_compile_lock_is_held_across_processes(tmp_path: Path) -> None:
    """While one process compiles the solver kernels (``ensure_compiled``'s lock), another
    cannot take the same lock: it would wait, then load them from the cache."""

    code = (
        "import fcntl, sys\n"
        "fh = open(sys.argv[1], 'a')\n"
        "try:\n"
        "    fcntl.flock(fh, fcntl.LOCK_EX | fcntl.LOCK_NB)\n"
        "    print('free')\n"
        "except BlockingIOError:\n"
        "    print('held')\n"
    )
    lock = tmp_path / "gatsbi-solver-matrix.lock"
    env = dict(os.environ, NUMBA_CACHE_DIR=str(tmp_path))
    # numba reads NUMBA_CACHE_DIR when imported: take the lock in a child that sets it
    holder = subprocess.Popen(
        [
            sys.executable,
            "-c",
            "import sys, time\n"
            "from gatsbi_cli.gtsp.solver import _compile_lock\n"
            "with _compile_lock('matrix'):\n"
            "    print('in', flush=True)\n"
            "    time.sleep(30)\n",
        ],
        cwd=ROOT,
        env=env,
        stdout=subprocess.PIPE,
        text=True,
    )
    try:
        assert holder.stdout is not None and holder.stdout.readline().strip() == "in"
        assert lock.exists()
        r = subprocess.run([sys.executable, "-c", code, str(lock)], capture_output=True, text=True)
        assert r.stdout.strip() == "held"
    finally:
        holder.kill()
        holder.wait()
    r = subprocess.run([sys.executable, "-c", code, str(lock)], capture_output=True, text=True)
    assert r.stdout.strip() == "free"


def test_warm_up_help_bounds_its_processes() -> None:
    r = run_gatsbi(["warm-up", "--help"])
    assert r.returncode == 0 and "--jobs" in r.stdout and "GiB" in r.stdout
    assert run_gatsbi(["warm-up", "--jobs", "3"]).returncode == 2


def test_lanes_split_every_step_once(tmp_path: Path) -> None:
    """Two lanes: each fixed step in one lane, each shared step in both (run by the first to
    claim it); one lane holds them all, in the same order of kinds."""
    from gatsbi_cli.cli.warmup import _claim, _lanes

    one = _lanes(tmp_path, False, 1)
    two = _lanes(tmp_path, False, 2)
    assert len(one) == 1 and len(two) == 2
    labels = [s.label for s in one[0]]
    assert len(labels) == len(set(labels)) and "run" in labels
    fixed = [s.label for lane in two for s in lane if not s.shared]
    shared = [[s.label for s in lane if s.shared] for lane in two]
    assert shared[0] == shared[1] and shared[0]
    assert sorted(fixed + shared[0]) == sorted(labels)
    assert _claim(tmp_path, "a step") and not _claim(tmp_path, "a step")
    assert _claim(tmp_path, "another step")


def test_one_compiler_locks_each_cached_kernel_and_restores_numba(tmp_path: Path) -> None:
    """Inside ``_one_compiler`` a cached kernel compiles under a lock file of its own (another
    process would wait on it, then load the kernel from the cache); numba's own compile is
    restored after."""
    code = (
        "import hashlib, sys\n"
        "from pathlib import Path\n"
        "sys.path.insert(0, sys.argv[1])\n"
        "from numba.core.dispatcher import Dispatcher\n"
        "from gatsbi_cli.cli.warmup import _one_compiler\n"
        "orig = Dispatcher.compile\n"
        "locks = Path(sys.argv[1]) / 'locks'\n"
        "with _one_compiler(locks):\n"
        "    import kmod\n"
        "    assert kmod.twice(21) == 42\n"
        "    assert Dispatcher.compile is not orig\n"
        "assert Dispatcher.compile is orig\n"
        "name = hashlib.sha1(b'kmod.twice').hexdigest()[:16] + '.lock'\n"
        "print(sorted(p.name for p in locks.iterdir()) == [name])\n"
    )
    (tmp_path / "kmod.py").write_text(
        "from numba import njit\n\n\n@njit(cache=True)\ndef twice(x):\n    return 2 * x\n"
    )
    env = {"NUMBA_CACHE_DIR": str(tmp_path / "cache"), "PATH": "/usr/bin:/bin"}
    r = subprocess.run(
        [sys.executable, "-c", code, str(tmp_path)],
        capture_output=True, text=True, cwd=ROOT, env=env, timeout=120,
    )  # fmt: skip
    assert r.returncode == 0, r.stderr
    assert r.stdout.strip() == "True"

"""``gatsbi warm-up``: compile every numba kernel the commands use, once, into numba's cache.

A fresh install compiles its kernels on first use (about a minute on two cores), so the first
real job pays for it. This command pays it up front: in a temporary folder it simulates a short
flight past a small bridge and runs the commands on it (``run`` with the covering model, ``plan
--model paper``, OctoMap ``.bt``/``.ot`` parsing; with ``--large`` also the solver's kernels for
instances above 4000 vertices, which compile for many minutes), the same
code paths and argument types as a real job. The few kernels those commands do not reach (the
two-thread mapper, grid look-ups, the report's scoring, the voxel EDT) are then called once on
tiny inputs with their callers' argument types. Last it lists the kernels still without a
compiled version (``not_compiled``) and fails when there is one: every kernel of
:data:`KERNEL_MODULES` must be reached (:data:`LARGE_ONLY` only with ``--large``).
"""

from __future__ import annotations

import contextlib
import io
import sys
import tempfile
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import click

from gatsbi_cli.cli.common import echo_json, note
from gatsbi_cli.errors import GatsbiError

#: The short flight the commands run on: small, but every stage has work to do.
SIM_ARGS = [
    "sim",
    "--bridge",
    "box_girder",
    "--span",
    "20",
    "--duration",
    "45",
    "--decimate",
    "10",
    "--azimuth-step",
    "2",
]
BRIDGE = ["--bridge-label-field", "label", "--bridge-label", "1"]
#: Kernel modules (under gatsbi_cli) checked for dispatchers left uncompiled.
KERNEL_MODULES = (
    "grid._kernels",
    "grid._io_kernels",
    "grid._kernels_mt",
    "gtsp._kdist",
    "gtsp._kinsert",
    "gtsp._klns",
    "gtsp._klocal",
    "gtsp._kernels",
    "inspect._cover_kernels",
    "inspect._kernels",
    "inspect._surface_kernels",
    "motion._edt",
    "motion._gridpath",
)

#: Kernels only ``--large`` compiles (the distance called from the on-the-fly solver kernels).
LARGE_ONLY = ("gtsp._kdist._formula_call",)


def _gatsbi(args: list[str]) -> None:
    """One gatsbi command in this process, quiet; its errors propagate."""
    from gatsbi_cli.cli.main import cli

    with contextlib.redirect_stdout(io.StringIO()):
        cli.main(args=["-q", *args], prog_name="gatsbi", standalone_mode=False)


def _octomap_files(gmap: Path, tmp: Path) -> None:
    """Write the map as .bt and .ot and parse both with the compiled parsers."""
    from gatsbi_cli.grid.octomap_io import read_tree, write_bt, write_ot
    from gatsbi_cli.sitemap import SiteMap

    sm = SiteMap.load(gmap)
    for suffix, write in ((".bt", write_bt), (".ot", write_ot)):
        path = tmp / f"site{suffix}"
        write(sm, path)
        read_tree(path, compiled_above=0)


def _grid_search(gmap: Path) -> None:
    """Label the route stage's search graph and search one leg on the map's safe grid; the same
    leg with the floods the online horizon uses."""
    import numpy as np

    from gatsbi_cli.motion.grid import CODE_SAFE, build_safe_grid
    from gatsbi_cli.motion.gridpath import GridPaths
    from gatsbi_cli.sitemap import SiteMap

    sm = SiteMap.load(gmap)
    kl, kh = sm.bounds_keys()
    mid = sm.takeoff if sm.takeoff is not None else (kl + kh) * 0.5 * sm.res
    lo = np.asarray(mid, dtype=np.float64) - 4.0
    grid = build_safe_grid(sm, lo, lo + 8.0, 1.0)
    gp = GridPaths.of(grid)
    lab = gp.labels()
    safe = np.flatnonzero((np.frombuffer(grid.code, dtype=np.uint8) == CODE_SAFE) & (lab > 0))
    if len(safe) < 2:
        return
    part = np.flatnonzero(lab == np.bincount(lab[safe]).argmax())
    ends = grid.origin + np.stack(np.unravel_index(part[[0, -1]], grid.shape), axis=1) * grid.h
    clear = np.full(len(grid.d2s), 10.0)
    gp.find(ends[0], ends[1], clear, clear)
    flood = GridPaths.of(grid)  # the online horizon's floods (gatsbi simulate)
    flood.flood_first = True
    flood.find(ends[0], ends[1], clear, clear)


def _direct_kernels(large: bool) -> None:
    """Call the kernels no command reaches on the short flight once, on tiny inputs with the
    dtypes and layouts their real callers pass (so the cached version is the one they load)."""
    import numpy as np

    from gatsbi_cli.grid.occupancy import OccupancyGrid
    from gatsbi_cli.inspect import _surface_kernels as S
    from gatsbi_cli.motion import _edt

    pts = np.array([[1.0, 2.0, 3.0], [3.0, 1.0, 0.5]])
    for threads in (1, 2):  # two threads: OccupancyGrid(threads=2), library only
        grid = OccupancyGrid(0.5, max_range=10.0, threads=threads)
        grid.insert_scan(pts, np.zeros(3))
        grid.logodds_at_keys(np.zeros((2, 3), dtype=np.int64))
    _edt.voxel_sq_distance(np.zeros((3, 3, 3), dtype=bool))
    offs = np.ascontiguousarray(np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0]], dtype=np.int64))
    # the argument types mission.score.truth_inspectable passes
    S.free_candidates(
        np.ones((6, 6, 6), dtype=bool), np.zeros(3), 0.5, pts, np.array([[0.0, 0.0, 1.0]] * 2),
        offs, np.zeros(2, dtype=np.int64), 0.5, 2.0, 0.5, 8,
    )  # fmt: skip
    if large:
        from gatsbi_cli.gtsp._kdist import _formula_call
        from gatsbi_cli.gtsp.instance import GtspInstance
        from gatsbi_cli.gtsp.solver import pack_coords

        xyz = np.array([[0.0, 0.0, 0.0], [3.0, 4.0, 0.0]])
        inst = GtspInstance("warm-up", 2, [np.array([0]), np.array([1])], "EUC_3D", coords=xyz)
        _formula_call(pack_coords(inst), np.int64(0), np.int64(1))


def _steps(tmp: Path, large: bool) -> list[tuple[str, Callable[[], object]]]:
    from gatsbi_cli.gtsp.solver import DENSE_MAX, ensure_compiled

    log, out = tmp / "flight.mcap", tmp / "run"
    steps: list[tuple[str, Callable[[], object]]] = [
        ("simulate a short flight", lambda: _gatsbi([*SIM_ARGS, "-o", str(log)])),
        ("run", lambda: _gatsbi(["run", str(log), *BRIDGE, "-o", str(out)])),
        (
            "plan --model paper",
            lambda: _gatsbi(
                ["plan", str(out / "site.gmap"), "--model", "paper", "-o", str(tmp / "p.gtsp")]
            ),
        ),
        ("OctoMap .bt/.ot", lambda: _octomap_files(out / "site.gmap", tmp)),
        ("route grid search", lambda: _grid_search(out / "site.gmap")),
    ]
    if large:
        steps.append((f"solver above {DENSE_MAX} vertices", lambda: ensure_compiled("formula")))
    steps.append(("kernels no command above reaches", lambda: _direct_kernels(large)))
    return steps


def _in_cache(obj: object) -> bool:
    """Whether numba's cache holds a compiled version of the kernel ``obj`` (its index file)."""
    index = getattr(getattr(getattr(obj, "_cache", None), "_cache_file", None), "_index_path", None)
    return bool(getattr(obj, "signatures", None)) or (index is not None and Path(index).is_file())


def not_compiled() -> list[str]:
    """``module.function`` of every kernel of :data:`KERNEL_MODULES` that is not in numba's cache.

    Helpers declared ``inline="always"`` are compiled into their callers and never listed.
    """
    import importlib

    from numba.core.registry import CPUDispatcher

    left = []
    for mod in KERNEL_MODULES:
        m = importlib.import_module(f"gatsbi_cli.{mod}")
        for name, obj in vars(m).items():
            mine = isinstance(obj, CPUDispatcher) and obj.__module__ == m.__name__
            if mine and obj.targetoptions.get("inline") != "always" and not _in_cache(obj):
                left.append(f"{mod}.{name}")
    return left


@click.command("warm-up")
@click.option(
    "--large",
    is_flag=True,
    help="Also compile the solver's kernels for instances above 4000 vertices (bridges of "
    "about 200 m and more at the defaults); several minutes more.",
)
@click.option("--json", "as_json", is_flag=True, help="Print a JSON summary on stdout.")
def cmd(large: bool, as_json: bool) -> None:
    """Compile every numba kernel once (into numba's cache, see NUMBA_CACHE_DIR), so that the
    first real job after installing is as fast as any later one. Runs the commands on a short
    simulated flight in a temporary folder; takes about a minute on two cores, seconds when the
    cache is already filled."""
    t0 = time.perf_counter()
    times: dict[str, float] = {}
    with tempfile.TemporaryDirectory(prefix="gatsbi-warm-up-") as d:
        for label, step in _steps(Path(d), large):
            t = time.perf_counter()
            step()
            times[label] = round(time.perf_counter() - t, 2)
            note(f"warm-up: {label} ({times[label]:.1f} s)")
    left = not_compiled()
    total = time.perf_counter() - t0
    later = [k for k in left if k in LARGE_ONLY and not large]
    missed = [k for k in left if k not in later]
    note(
        f"warm-up: done in {total:.1f} s; kernels without a compiled version: "
        + (", ".join(missed) or "none")
        + (f" (and {', '.join(later)}, compiled by --large)" if later else "")
    )
    summary: dict[str, Any] = {
        "time_s": round(total, 2),
        "steps_s": times,
        "not_compiled": left,
        "python": sys.version.split()[0],
    }
    if as_json:
        echo_json(summary)
    if missed:
        raise GatsbiError(
            f"warm-up left {', '.join(missed)} without a compiled version: no warm-up step "
            "reaches it (a bug in gatsbi warm-up; please report it)"
        )

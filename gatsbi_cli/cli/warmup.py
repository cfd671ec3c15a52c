"""``gatsbi warm-up``: compile every numba kernel the commands use, once, into numba's cache.

A fresh install compiles its kernels on first use (about two minutes of CPU), so the first real
job pays for it. This command pays it up front: in a temporary folder it simulates a short
flight past a small bridge and runs ``run`` on it (the covering model); beside it, in a second
process (:func:`_lanes`), the solver's kernels (with ``--large`` also those for instances above
4000 vertices, which compile for many minutes) and the route grid search on a small made-up
site; then whichever process is free runs the kernels no command reaches (the two-thread
mapper, grid look-ups, the report's scoring, the voxel EDT, called once on tiny inputs with
their callers' argument types), ``plan --model paper`` with a run's pictures, and OctoMap
``.bt``/``.ot`` parsing: the same code paths and argument types as a real job. While the two
processes run, every kernel compiles under a lock of its own (:func:`_one_compiler`), so no
kernel is compiled twice. Last it lists the kernels still without a compiled version
(``not_compiled``) and fails when there is one: every kernel of :data:`KERNEL_MODULES` must be
reached (:data:`LARGE_ONLY` only with ``--large``).
"""

from __future__ import annotations

import contextlib
import hashlib
import io
import os
import sys
import tempfile
import time
from collections.abc import Callable, Iterator
from dataclasses import dataclass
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
#: ``run``'s work kept short (the kernels and their argument types are the same): two lazy-loop
#: re-solves, a 0.5 s solve, no pictures (another step draws them, on the made-up site)
RUN_ARGS = ["--max-resolves", "2", "--time-limit", "0.5", "--no-pictures"]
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


def _octomap_files(sm: Any, tmp: Path) -> None:
    """Write the map as .bt and .ot and parse both with the compiled parsers."""
    from gatsbi_cli.grid.octomap_io import read_tree, write_bt, write_ot

    for suffix, write in ((".bt", write_bt), (".ot", write_ot)):
        path = tmp / f"site{suffix}"
        write(sm, path)
        read_tree(path, compiled_above=0)


def box_site(res: float = 0.5) -> Any:
    """A small known site for the steps that need only a map: a 12 x 10 x 8 m free box with a
    wall across it, take-off at one end (the arrays' types are those of any loaded map)."""
    import numpy as np

    from gatsbi_cli.sitemap import SiteMap

    n = (int(12 / res), int(10 / res), int(8 / res))
    g = np.stack(np.meshgrid(*[np.arange(k) for k in n], indexing="ij"), axis=-1).reshape(-1, 3)
    c = (g + 0.5) * res
    wall = (np.abs(c[:, 0] - 6.0) < 0.5) & (c[:, 1] < 7.0)
    lo = np.where(wall, 2.0, -2.0)
    return SiteMap(
        res=res,
        keys=g.astype(np.int32),
        logodds=lo.astype(np.float32),
        takeoff=(2.0, 2.0, 1.0),
        source="warm-up",
    )


def _paper_plan(sm: Any, tmp: Path) -> None:
    """``segment --box`` (the wall is the bridge) and ``plan --model paper`` on the made-up site,
    then a run's top and side pictures of it (matplotlib's first import builds its font cache;
    the lane running ``run`` leaves its pictures to this step)."""
    site, seg = tmp / "made-up.gmap", tmp / "made-up-segmented.gmap"
    sm.save(site)
    _gatsbi(["segment", str(site), "--box", "5,0,0:7,7,8", "-o", str(seg)])
    _gatsbi(["plan", str(seg), "--model", "paper", "-o", str(tmp / "paper.gtsp")])
    from gatsbi_cli.report import render_pictures
    from gatsbi_cli.sitemap import SiteMap

    out = tmp / "pictures"
    out.mkdir(exist_ok=True)
    render_pictures(out, SiteMap.load(seg), None, None, "warm-up")


def _grid_search(sm: Any) -> None:
    """Label the route stage's search graph and search one leg on the map's safe grid; the same
    leg with the floods the online horizon uses."""
    import numpy as np

    from gatsbi_cli.motion.grid import CODE_SAFE, build_safe_grid
    from gatsbi_cli.motion.gridpath import GridPaths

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
    from gatsbi_cli.inspect._surface_c import sight_kernels
    from gatsbi_cli.motion import kernels as motion_kernels

    pts = np.array([[1.0, 2.0, 3.0], [3.0, 1.0, 0.5]])
    for threads in (1, 2):  # two threads: OccupancyGrid(threads=2), library only
        grid = OccupancyGrid(0.5, max_range=10.0, threads=threads)
        grid.insert_scan(pts, np.zeros(3))
        grid.logodds_at_keys(np.zeros((2, 3), dtype=np.int64))
    motion_kernels.voxel_sq_distance(np.zeros((3, 3, 3), dtype=bool))
    offs = np.ascontiguousarray(np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0]], dtype=np.int64))
    # the argument types mission.score.truth_inspectable passes
    sight_kernels().free_candidates(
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


def _solver(large: bool) -> None:
    from gatsbi_cli.gtsp.solver import ensure_compiled

    ensure_compiled("matrix")
    if large:
        ensure_compiled("formula")


@dataclass(frozen=True)
class Step:
    """One warm-up step; a ``shared`` step is in every lane and run by the first lane free for
    it (it claims the step in the temporary folder)."""

    label: str
    run: Callable[[], object]
    shared: bool = False


def _lanes(tmp: Path, large: bool, jobs: int) -> list[list[Step]]:
    """The warm-up steps, in lanes that run side by side in separate processes (one lane each;
    with one job, one after the other). The first lane runs ``run`` on the short flight; the
    second compiles what needs no flight, in the order that lets ``run`` find it compiled: the
    solver (``run`` reaches its solve stage after about 35 s; the solver compiles under a lock,
    ``ensure_compiled``, so a ``run`` arriving first waits instead of compiling it twice), then
    the route grid search (``run``'s route stage comes next). The kernels no command reaches,
    ``plan --model paper`` with a run's pictures and OctoMap parsing go to whichever lane is
    free first. Within the lanes every kernel compiles under its own lock
    (:func:`_one_compiler`), so the two never compile the same kernel."""
    from gatsbi_cli.gtsp.solver import DENSE_MAX

    log, out = tmp / "flight.mcap", tmp / "run"
    site = box_site()
    flight = [
        Step("simulate a short flight", lambda: _gatsbi([*SIM_ARGS, "-o", str(log)])),
        Step("run", lambda: _gatsbi(["run", str(log), *BRIDGE, *RUN_ARGS, "-o", str(out)])),
    ]
    side = [
        Step(
            f"solver{f' (and above {DENSE_MAX} vertices)' if large else ''}", lambda: _solver(large)
        ),
        Step("route grid search", lambda: _grid_search(site)),
    ]
    pool = [
        Step("kernels no command above reaches", lambda: _direct_kernels(large), shared=True),
        Step(
            "segment --box, plan --model paper, pictures",
            lambda: _paper_plan(site, tmp),
            shared=True,
        ),
        Step("OctoMap .bt/.ot", lambda: _octomap_files(site, tmp), shared=True),
    ]
    return [flight + pool, side + pool] if jobs > 1 else [flight + side + pool]


def _file_name(text: str) -> str:
    """A short file name standing for ``text`` (a step's label, a kernel's name)."""
    return hashlib.sha1(text.encode()).hexdigest()[:16]


def _claim(tmp: Path, label: str) -> bool:
    """Whether this process is the first to claim the shared step ``label``."""
    folder = tmp / "claims"
    folder.mkdir(exist_ok=True)
    try:
        os.close(os.open(folder / _file_name(label), os.O_CREAT | os.O_EXCL | os.O_WRONLY))
    except FileExistsError:
        return False
    return True


@contextlib.contextmanager
def _one_compiler(folder: Path) -> Iterator[None]:
    """While held, each numba kernel with a disk cache compiles under a lock of its own in
    ``folder``: a process needing a kernel another one is compiling waits, then loads it from
    the cache, instead of compiling it too. The locks nest only along calls (a kernel waits for
    its callees), which never form a cycle. Without ``fcntl``: no locks."""
    try:
        import fcntl

        from numba.core.caching import NullCache
        from numba.core.dispatcher import Dispatcher
    except ImportError:
        yield
        return
    folder.mkdir(parents=True, exist_ok=True)
    orig = Dispatcher.compile

    def compile_one(self: Any, sig: Any) -> Any:
        cache = getattr(self, "_cache", None)
        if cache is None or isinstance(cache, NullCache):
            return orig(self, sig)
        name = f"{self.py_func.__module__}.{self.py_func.__qualname__}"
        with open(folder / (_file_name(name) + ".lock"), "a") as fh:
            fcntl.flock(fh, fcntl.LOCK_EX)  # released when the file closes
            return orig(self, sig)

    Dispatcher.compile = compile_one  # type: ignore[method-assign]
    try:
        yield
    finally:
        Dispatcher.compile = orig  # type: ignore[method-assign]


def _run_lane(steps: list[Step], prefix: str, tmp: Path) -> dict[str, float]:
    times: dict[str, float] = {}
    for step in steps:
        if step.shared and not _claim(tmp, step.label):
            continue
        t = time.perf_counter()
        step.run()
        times[step.label] = round(time.perf_counter() - t, 2)
        note(f"warm-up: {prefix}{step.label} ({times[step.label]:.1f} s)")
    return times


def _lane_child(steps: list[Step], tmp: Path, conn: Any) -> None:
    """One lane in a child process; its step times (or its error) go back through ``conn``."""
    try:
        msg: tuple[str, Any] = ("ok", _run_lane(steps, "[2] ", tmp))
    except GatsbiError as exc:
        msg = ("err", str(exc))
    except Exception as exc:  # noqa: BLE001 - reported by the parent as one line
        msg = ("err", f"{type(exc).__name__}: {exc}")
    with contextlib.suppress(OSError):
        conn.send(msg)
        conn.close()


def _run_lanes(lanes: list[list[Step]], tmp: Path) -> dict[str, float]:
    """The first lane here, the others in child processes; every step's time."""
    if len(lanes) == 1:
        return _run_lane(lanes[0], "", tmp)
    import multiprocessing as mp

    ctx: Any = mp.get_context("fork")  # the lanes' steps are closures: they cannot be pickled
    kids = []
    with _one_compiler(tmp / "locks"):
        for lane in lanes[1:]:
            recv, send = ctx.Pipe(duplex=False)
            pr = ctx.Process(target=_lane_child, args=(lane, tmp, send), daemon=True)
            pr.start()
            send.close()
            kids.append((pr, recv))
        try:
            times = _run_lane(lanes[0], "[1] " if kids else "", tmp)
            for pr, recv in kids:
                try:
                    kind, val = recv.recv()
                except EOFError:
                    pr.join(5.0)
                    raise GatsbiError(
                        f"warm-up: a compiling process died (exit status {pr.exitcode}); run "
                        "`gatsbi warm-up --jobs 1`"
                    ) from None
                if kind != "ok":
                    raise GatsbiError(f"warm-up: {val}")
                times.update(val)
        finally:
            for pr, _ in kids:
                pr.join(10.0)
                if pr.is_alive():
                    pr.terminate()
    return times


def _in_cache(obj: object) -> bool:
    """Whether numba's cache holds a compiled version of the kernel ``obj`` (its index file)."""
    index = getattr(getattr(getattr(obj, "_cache", None), "_cache_file", None), "_index_path", None)
    return bool(getattr(obj, "signatures", None)) or (index is not None and Path(index).is_file())


def not_compiled() -> list[str]:
    """``module.function`` of every kernel of :data:`KERNEL_MODULES` that is not in numba's cache.

    Helpers declared ``inline="always"`` are compiled into their callers and never listed; the
    numba twins of a C extension in use (:data:`gatsbi_cli.ckernels.TWINS`) are not listed.
    """
    import importlib

    from numba.core.registry import CPUDispatcher

    from gatsbi_cli.ckernels import is_twin_unused, numba_twins_unused

    skip = numba_twins_unused()
    left = []
    for mod in KERNEL_MODULES:
        if is_twin_unused(mod, skip):
            continue
        m = importlib.import_module(f"gatsbi_cli.{mod}")
        for name, obj in vars(m).items():
            mine = isinstance(obj, CPUDispatcher) and obj.__module__ == m.__name__
            if not mine or obj.targetoptions.get("inline") == "always":
                continue
            if not is_twin_unused(f"{mod}.{name}", skip) and not _in_cache(obj):
                left.append(f"{mod}.{name}")
    return left


@click.command("warm-up")
@click.option(
    "--large",
    is_flag=True,
    help="Also compile the solver's kernels for instances above 4000 vertices (bridges of "
    "about 200 m and more at the defaults); several minutes more.",
)
@click.option(
    "--jobs",
    type=click.IntRange(1, 2),
    default=2,
    show_default=True,
    help="Processes compiling side by side (capped at the CPUs available; about 0.6 GiB "
    "each; one where processes cannot fork). 1: one after the other.",
)
@click.option("--json", "as_json", is_flag=True, help="Print a JSON summary on stdout.")
def cmd(large: bool, jobs: int, as_json: bool) -> None:
    """Compile every numba kernel once (into numba's cache, see NUMBA_CACHE_DIR), so that the
    first real job after installing is as fast as any later one. Runs the commands on a short
    simulated flight in a temporary folder; takes about 40 s on two cores (most kernels are C,
    built by the install; the solver's are numba), seconds when the cache is already filled."""
    from gatsbi_cli.gtsp.solver import cpus_available

    t0 = time.perf_counter()
    # side by side only where processes fork (a spawned process could not be handed the steps)
    jobs = min(jobs, cpus_available()) if os.name == "posix" else 1
    with tempfile.TemporaryDirectory(prefix="gatsbi-warm-up-") as d:
        times = _run_lanes(_lanes(Path(d), large, jobs), Path(d))
    left = not_compiled()
    total = time.perf_counter() - t0
    from gatsbi_cli.ckernels import EXTENSIONS, TWINS, c_extension

    compiled = {ext: c_extension(ext) is not None for ext in EXTENSIONS}
    numba_ext = [ext for ext in TWINS if not compiled[ext]]
    numpy_ext = [ext for ext in EXTENSIONS if ext not in TWINS and not compiled[ext]]
    later = [k for k in left if k in LARGE_ONLY and not large]
    missed = [k for k in left if k not in later]
    note(
        f"warm-up: done in {total:.1f} s; kernels without a compiled version: "
        + (", ".join(missed) or "none")
        + (f" (and {', '.join(later)}, compiled by --large)" if later else "")
        + (
            f"; on numba, not C (extension not built, or GATSBI_KERNELS=numba): {', '.join(numba_ext)}"
            if numba_ext
            else ""
        )
        + (f"; on NumPy, not C: {', '.join(numpy_ext)}" if numpy_ext else "")
    )
    summary: dict[str, Any] = {
        "time_s": round(total, 2),
        "jobs": jobs,
        "steps_s": times,
        "not_compiled": left,
        "grid_kernels": "c" if compiled["grid._cgrid"] else "numba",
        "c_kernels": compiled,
        "python": sys.version.split()[0],
    }
    if as_json:
        echo_json(summary)
    if missed:
        raise GatsbiError(
            f"warm-up left {', '.join(missed)} without a compiled version: no warm-up step "
            "reaches it (a bug in gatsbi warm-up; please report it)"
        )

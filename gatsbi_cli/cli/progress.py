"""Progress on stderr for the stage commands: a status line per stage and the first-run note.

Shown only when stderr is a terminal and not with ``--quiet``; a stage that ends within
:data:`SHOW_AFTER_S` never draws. The library reports through plain callbacks (a message
``say(text)`` and a count ``step(done, total)``); this module only draws them.
"""

from __future__ import annotations

import re
import shutil
import sys
import threading
import time
from pathlib import Path
from types import TracebackType
from typing import TextIO

import click

from gatsbi_cli.cli.common import verbosity

#: A stage shorter than this draws nothing.
SHOW_AFTER_S = 1.0
#: Redraw period of the status line, seconds.
TICK_S = 0.25
_SPIN = "|/-\\"

#: numba kernel modules (relative to the package) that each stage compiles on first use.
STAGE_KERNELS: dict[str, tuple[str, ...]] = {
    "map": ("grid/_kernels.py",),
    "plan": ("inspect/_kernels.py", "inspect/_surface_kernels.py", "inspect/_cover_kernels.py"),
    "solve": ("gtsp/_klns.py",),
    "route": ("motion/_edt.py", "gtsp/_klns.py"),
}


def enabled(stream: TextIO | None = None) -> bool:
    """True when progress may be drawn: the stream is a terminal and --quiet is not given."""
    s = stream if stream is not None else sys.stderr
    return verbosity() >= 0 and bool(getattr(s, "isatty", lambda: False)())


def bar_text(
    label: str, elapsed_s: float, done: float | None, total: float | None, msg: str, width: int
) -> str:
    """The status line: ``label [####----]  45%  12 s  msg`` (no bar without a total), cut to ``width``."""
    parts = [label]
    if total and done is not None:
        frac = min(max(done / total, 0.0), 1.0)
        n = 20
        k = int(round(frac * n))
        parts.append(f"[{'#' * k}{'-' * (n - k)}] {100 * frac:3.0f}%")
    else:
        parts.append(_SPIN[int(elapsed_s / TICK_S) % len(_SPIN)])
    parts.append(f"{elapsed_s:.0f} s")
    if msg:
        parts.append(msg)
    line = "  ".join(parts)
    return line if len(line) <= width else line[: max(width - 1, 0)] + "…"


class Stage:
    """A status line on stderr while a stage runs: ``with Stage("route") as st: f(progress=st.say)``.

    ``say(msg)`` sets the text after the bar, ``step(done, total)`` the bar; ``echo(msg)``
    prints a whole line above the status line. Does nothing when :func:`enabled` is false, except
    that ``echo`` still prints (through ``click.echo`` on stderr).
    """

    def __init__(self, label: str, stream: TextIO | None = None, show: bool | None = None) -> None:
        self.label = label
        self.stream = stream if stream is not None else sys.stderr
        self.show = enabled(self.stream) if show is None else show
        self.msg = ""
        self.done: float | None = None
        self.total: float | None = None
        self.drawn = False
        self._t0 = time.perf_counter()
        self._lock = threading.Lock()
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None

    def __enter__(self) -> Stage:
        global _ACTIVE
        self._t0 = time.perf_counter()
        _ACTIVE = self
        if self.show:
            self._thread = threading.Thread(target=self._tick, name="gatsbi-progress", daemon=True)
            self._thread.start()
        return self

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        global _ACTIVE
        self._stop.set()
        if self._thread is not None:
            self._thread.join()
        with self._lock:
            self._clear()
        if _ACTIVE is self:
            _ACTIVE = None

    def say(self, msg: str) -> None:
        """The current step, shown after the bar."""
        self.msg = " ".join(str(msg).split())

    def step(self, done: float, total: float) -> None:
        """Work done of ``total`` (any unit): draws the bar."""
        self.done, self.total = float(done), float(total)

    def echo(self, msg: str) -> None:
        """A line of its own on stderr, above the status line."""
        with self._lock:
            self._clear()
            click.echo(msg, file=self.stream)
            self._draw()

    def _width(self) -> int:
        return max(shutil.get_terminal_size((80, 20)).columns - 1, 20)

    def _draw(self) -> None:
        el = time.perf_counter() - self._t0
        if not self.show or el < SHOW_AFTER_S:
            return
        line = bar_text(self.label, el, self.done, self.total, self.msg, self._width())
        self.stream.write("\r\x1b[K" + line)
        self.stream.flush()
        self.drawn = True

    def _clear(self) -> None:
        if self.drawn:
            self.stream.write("\r\x1b[K")
            self.stream.flush()
            self.drawn = False

    def _tick(self) -> None:
        while not self._stop.wait(TICK_S):
            with self._lock:
                self._draw()


_ACTIVE: Stage | None = None


def note(msg: str) -> None:
    """:func:`gatsbi_cli.cli.common.note` that first clears the status line of a running stage."""
    if verbosity() < 0:
        return
    if _ACTIVE is not None:
        _ACTIVE.echo(msg)
    else:
        click.echo(msg, err=True)


_DECORATED = re.compile(
    r"^@(?:numba\.)?n?jit\((?P<args>[^)]*)\)\s*\n(?:@.*\n)*def (?P<name>\w+)", re.M
)


def _cached_functions(src: Path) -> list[tuple[str, int]]:
    """Top-level ``@njit(cache=True)`` functions of ``src``: (name, line of the decorator)."""
    text = src.read_text(encoding="utf-8")
    out = []
    for m in _DECORATED.finditer(text):
        if "cache=True" in m.group("args"):
            out.append((m.group("name"), text.count("\n", 0, m.start()) + 1))
    return out


def kernels_cached(src: Path) -> bool:
    """Whether numba's cache holds an index, newer than ``src``, for one of its cached kernels.

    Reads numba's own file names in ``__pycache__`` (``<module>.<func>-<line>.pyXY.nbi``) without
    importing numba; with ``NUMBA_CACHE_DIR`` set the cache lives elsewhere and this says True.
    """
    import os

    if os.environ.get("NUMBA_CACHE_DIR") or not src.is_file():
        return True
    cache = src.parent / "__pycache__"
    tag = f"py{sys.version_info.major}{sys.version_info.minor}"
    mtime = src.stat().st_mtime
    for name, line in _cached_functions(src):
        idx = cache / f"{src.stem}.{name}-{line}.{tag}.nbi"
        if idx.is_file() and idx.stat().st_mtime >= mtime:
            return True
    return False


def first_run_note(*stages: str) -> bool:
    """Say once on stderr (unless --quiet) that numba kernels are compiled when the kernels of any
    of ``stages`` (keys of :data:`STAGE_KERNELS`) are not in numba's cache yet; True if said."""
    root = Path(__file__).resolve().parent.parent
    mods = dict.fromkeys(m for s in stages for m in STAGE_KERNELS.get(s, ()))
    from gatsbi_cli.ckernels import is_twin_unused, unused_twins_in

    def needed(m: str) -> bool:  # some cached kernel of the module runs on numba
        mod = m[:-3].replace("/", ".")
        skip = unused_twins_in(mod)  # kernels whose C twin runs instead: nothing to compile
        names = [n for n, _ in _cached_functions(root / m)]
        return any(not is_twin_unused(f"{mod}.{n}", skip) for n in names)

    mods = {m: None for m in mods if needed(m)}
    missing = [m for m in mods if not kernels_cached(root / m)]
    if not missing or verbosity() < 0:
        return False
    click.echo(
        "compiling kernels (first run only, about half a minute; gatsbi warm-up does it once)",
        err=True,
    )
    return True

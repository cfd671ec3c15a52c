"""Progress on stderr: drawn only on a terminal, the status line text, the first-run note."""

from __future__ import annotations

import io
import os
import time
from pathlib import Path

import pytest

from gatsbi_cli.cli import progress as P


class Tty(io.StringIO):
    def isatty(self) -> bool:
        return True


def test_bar_text_with_and_without_a_total() -> None:
    line = P.bar_text("solve", 12.4, 45, 100, "trials", 200)
    assert line.startswith("solve  [#########-----------]  45%  12 s  trials")
    assert P.bar_text("route", 3.0, None, None, "lazy round 2", 200).endswith("3 s  lazy round 2")
    assert len(P.bar_text("route", 3.0, None, None, "x" * 300, 40)) == 40


def test_stage_draws_on_a_terminal_after_a_second_and_clears(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    monkeypatch.setattr(P, "SHOW_AFTER_S", 0.0)
    monkeypatch.setattr(P, "TICK_S", 0.01)
    tty = Tty()
    with P.Stage("plan", stream=tty, show=True) as st:
        st.say("lines of sight")
        st.step(1, 4)
        time.sleep(0.1)
    out = tty.getvalue()
    assert "plan  [#####---------------]  25%" in out and "lines of sight" in out
    assert out.endswith("\r\x1b[K")  # the status line is gone when the stage ends


def test_stage_is_silent_off_a_terminal() -> None:
    buf = io.StringIO()  # isatty() is False: a pipe or a file
    with P.Stage("solve", stream=buf) as st:
        st.step(1, 2)
        time.sleep(0.05)
    assert buf.getvalue() == ""


def test_short_stage_draws_nothing(monkeypatch: pytest.MonkeyPatch) -> None:
    tty = Tty()
    with P.Stage("plan", stream=tty, show=True) as st:
        st.say("quick")
    assert tty.getvalue() == ""


def test_kernel_cache_check_reads_numba_index_names(tmp_path: Path) -> None:
    src = tmp_path / "_k.py"
    src.write_text(
        "import numba\n\n@numba.njit(cache=True)\ndef f(x):\n    return x\n\n@njit\ndef g(x):\n    return x\n"
    )
    assert P._cached_functions(src) == [("f", 3)]
    assert not P.kernels_cached(src)
    cache = tmp_path / "__pycache__"
    cache.mkdir()
    import sys

    idx = cache / f"_k.f-3.py{sys.version_info.major}{sys.version_info.minor}.nbi"
    idx.write_bytes(b"")
    os.utime(idx, (src.stat().st_mtime + 5, src.stat().st_mtime + 5))
    assert P.kernels_cached(src)
    os.utime(src, (idx.stat().st_mtime + 5, idx.stat().st_mtime + 5))  # source edited since
    assert not P.kernels_cached(src)


def test_stage_kernel_modules_exist_and_are_cached_functions() -> None:
    root = Path(P.__file__).resolve().parent.parent
    for mods in P.STAGE_KERNELS.values():
        for m in mods:
            assert P._cached_functions(root / m), m


def test_first_run_note_once_when_kernels_are_not_cached(
    monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    monkeypatch.setattr(P, "kernels_cached", lambda _src: False)
    assert P.first_run_note("plan", "solve")
    assert (
        capsys.readouterr().err
        == "compiling kernels (first run only, about half a minute; gatsbi warm-up does it once)\n"
    )
    monkeypatch.setattr(P, "kernels_cached", lambda _src: True)
    assert not P.first_run_note("plan") and capsys.readouterr().err == ""


def test_first_run_note_ignores_kernels_whose_c_twin_runs(
    monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    """With the install's C extensions, map, plan and the route's grid need no numba kernel:
    no note for them on an empty cache; the solver's kernels are numba's. With
    GATSBI_KERNELS=numba the plan stage's kernels are numba's again."""
    monkeypatch.setattr(P, "kernels_cached", lambda _src: False)
    monkeypatch.delenv("GATSBI_KERNELS", raising=False)
    assert not P.first_run_note("map", "plan") and capsys.readouterr().err == ""
    assert P.first_run_note("route")  # the lazy loop's re-solves: the solver's kernels
    capsys.readouterr()
    monkeypatch.setenv("GATSBI_KERNELS", "numba")
    assert P.first_run_note("plan")


def _solve_cli(args: list[str], tmp_path: Path, tty: bool) -> str:
    """``gatsbi [args] solve`` on a 40-vertex instance with stderr a (fake) terminal or a pipe."""
    import contextlib

    import numpy as np

    from gatsbi_cli.cli.main import main
    from gatsbi_cli.gtsp import GtspInstance, write_gtsplib

    rng = np.random.default_rng(5)
    xy = rng.uniform(0, 1000, (40, 2))
    inst = GtspInstance("p40", 40, [np.arange(k, 40, 10) for k in range(10)], "EUC_2D", coords=xy)
    write_gtsplib(inst, tmp_path / "p40.gtsp")
    err: io.StringIO = Tty() if tty else io.StringIO()
    with (
        contextlib.redirect_stderr(err),
        contextlib.redirect_stdout(io.StringIO()),
        contextlib.suppress(SystemExit),
    ):
        main(
            [
                *args,
                "solve",
                str(tmp_path / "p40.gtsp"),
                "--mode",
                "fast",
                "-o",
                str(tmp_path / "t"),
            ]
        )
    return err.getvalue()


def test_solve_draws_its_bar_only_on_a_terminal_and_not_with_quiet(
    monkeypatch: pytest.MonkeyPatch, tmp_path: Path
) -> None:
    monkeypatch.setattr(P, "SHOW_AFTER_S", 0.0)
    monkeypatch.setattr(P, "TICK_S", 0.001)
    monkeypatch.setattr(P, "kernels_cached", lambda _src: True)
    assert "solve  [" in _solve_cli([], tmp_path, tty=True)
    piped = _solve_cli([], tmp_path, tty=False)
    assert "tour cost" in piped and "\r" not in piped and "\x1b[K" not in piped
    assert _solve_cli(["-q"], tmp_path, tty=True) == ""

"""Start-up cost of gatsbi: ``--help``/``--version`` against ``import click``, and the cold start.

Run: ``python bench/startup.py [--runs 15]``: the median wall time of each command over
``--runs`` fresh interpreter starts and the ratio to the click baseline (target: at most 3x).

``python bench/startup.py --cold [--log sample_data/box_girder.mcap]`` measures the first run
after installing, with numba's cache empty (``NUMBA_CACHE_DIR`` pointing at a new folder): the
first ``gatsbi run LOG`` on its own (it compiles every kernel it meets), then, on a second empty
cache, ``gatsbi warm-up`` followed by two ``gatsbi run LOG`` (the first after the warm-up and
a repeat). Printed side by side: wall and CPU seconds of each, the load average, and how many
compiled kernel files each step added to the cache (0 after the warm-up: nothing left to
compile). Takes several minutes.
"""

from __future__ import annotations

import argparse
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
RUN_ARGS = ["--bridge-label-field", "label", "--bridge-label", "1"]


def _median_time(cmd: list[str], runs: int) -> float:
    times = []
    for _ in range(runs):
        t0 = time.perf_counter()
        subprocess.run(cmd, check=True, capture_output=True)
        times.append(time.perf_counter() - t0)
    return statistics.median(times)


def _timed(args: list[str], cache: Path) -> dict[str, float]:
    """``python -m gatsbi_cli ARGS`` with numba's cache in ``cache``: wall, CPU, files added."""
    env = dict(os.environ, NUMBA_CACHE_DIR=str(cache))
    before = sum(1 for _ in cache.rglob("*.nbc"))
    cmd = [sys.executable, "-m", "gatsbi_cli", "-q", *args]
    t0 = time.perf_counter()
    proc = subprocess.Popen(cmd, cwd=ROOT, env=env, stdout=subprocess.DEVNULL)
    _, status, ru = os.wait4(proc.pid, 0)
    wall = time.perf_counter() - t0
    if os.waitstatus_to_exitcode(status) != 0:
        sys.exit(f"{' '.join(args[:2])} failed (exit {os.waitstatus_to_exitcode(status)})")
    return {
        "wall_s": wall,
        "cpu_s": ru.ru_utime + ru.ru_stime,
        "compiled": sum(1 for _ in cache.rglob("*.nbc")) - before,
        "load": os.getloadavg()[0],
    }


def cold(log: Path) -> None:
    """The first run with an empty cache, against warm-up + first run + repeat."""
    run = ["run", str(log), *RUN_ARGS]
    with tempfile.TemporaryDirectory(prefix="gatsbi-cold-") as d:
        tmp = Path(d)
        (tmp / "a").mkdir()
        (tmp / "b").mkdir()
        rows = [("first run, empty cache", _timed([*run, "-o", str(tmp / "o1")], tmp / "a"))]
        for label, args in (
            ("gatsbi warm-up, empty cache", ["warm-up"]),
            ("first run after warm-up", [*run, "-o", str(tmp / "o2")]),
            ("second run", [*run, "-o", str(tmp / "o3")]),
        ):
            rows.append((label, _timed(args, tmp / "b")))
    print(f"cold start on {log.name} ({os.cpu_count()} cores)")
    print(f"{'step':30s} {'wall s':>8s} {'CPU s':>8s} {'kernels compiled':>17s} {'load':>5s}")
    for label, r in rows:
        print(
            f"{label:30s} {r['wall_s']:8.1f} {r['cpu_s']:8.1f} {r['compiled']:17d} {r['load']:5.1f}"
        )
    first, after, again = rows[0][1], rows[2][1], rows[3][1]
    print(
        f"compiling in the first run: {first['cpu_s'] - again['cpu_s']:.1f} CPU-s; first run after "
        f"the warm-up / second run: {after['cpu_s'] / again['cpu_s']:.2f} (CPU)"
    )


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--runs", type=int, default=15)
    ap.add_argument("--cold", action="store_true", help="Measure the first run after install.")
    ap.add_argument("--log", type=Path, default=ROOT / "sample_data" / "box_girder.mcap")
    args = ap.parse_args()
    if args.cold:
        cold(args.log.resolve())
        return
    py = sys.executable
    base = _median_time([py, "-c", "import click"], args.runs)
    print(f"{'command':32s} {'median s':>9s} {'x click':>8s}")
    print(f"{'python -c import click':32s} {base:9.3f} {1.0:8.2f}")
    for label, cmd in (
        ("gatsbi --help", [py, "-m", "gatsbi_cli", "--help"]),
        ("gatsbi --version", [py, "-m", "gatsbi_cli", "--version"]),
    ):
        t = _median_time(cmd, args.runs)
        print(f"{label:32s} {t:9.3f} {t / base:8.2f}")


if __name__ == "__main__":
    main()

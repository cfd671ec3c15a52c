"""Start-up cost of ``gatsbi --help`` / ``--version`` against ``python -c "import click"``.

Run: ``python bench/startup.py [--runs 15]``. Prints the median wall time of each command over
``--runs`` fresh interpreter starts and the ratio to the click baseline (target: at most 3x).
"""

from __future__ import annotations

import argparse
import statistics
import subprocess
import sys
import time


def _median_time(cmd: list[str], runs: int) -> float:
    times = []
    for _ in range(runs):
        t0 = time.perf_counter()
        subprocess.run(cmd, check=True, capture_output=True)
        times.append(time.perf_counter() - t0)
    return statistics.median(times)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--runs", type=int, default=15)
    args = ap.parse_args()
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

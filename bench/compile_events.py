"""Count numba's compile events of gatsbi commands: what a cold start compiles, and what is left.

    python bench/compile_events.py                       # fresh cache: warm-up --jobs 2, then
                                                         # the README's main command
    python bench/compile_events.py --jobs 1 2            # both warm-ups, side by side
    python bench/compile_events.py --after run sample_data/box_girder.mcap \\
        --bridge-label-field label --bridge-label 1 --model paper -o /tmp/p

Each measurement starts from an empty numba cache (a temporary ``NUMBA_CACHE_DIR``): it times
``gatsbi warm-up --jobs J`` for every J asked, counting the kernels each of its processes
compiled (numba's ``numba:compile`` events: a cache miss that compiled) and their compile
seconds (each kernel's own, its callees' excluded), and the kernels compiled by more than one
process. Then it runs the command given after ``--after`` (default: the README's main command)
on the filled cache and counts its compile events: after a warm-up there should be none.
"""

from __future__ import annotations

import argparse
import collections
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "bench"))
from readme_main import COMMAND  # noqa: E402 - the README's main command, beside this script

#: the README's main command without its ``-o`` (each measurement gives its own folder)
MAIN = [a for a in COMMAND if a != "-o"]

#: Runs in the measured process: numba's compile events to the file $GATSBI_COMPILE_EVENTS
#: (one line per event: pid, kernel, own seconds), then the gatsbi command in argv.
CHILD = r"""
import os, runpy, sys, time
from numba.core import event as ev
out = open(os.environ["GATSBI_COMPILE_EVENTS"], "a", buffering=1)
stack = []
class Listener(ev.Listener):
    def on_start(self, event):
        d = event.data["dispatcher"]
        stack.append([time.perf_counter(), 0.0, f"{d.py_func.__module__}.{d.py_func.__qualname__}"])
    def on_end(self, event):
        t0, child, name = stack.pop()
        dt = time.perf_counter() - t0
        out.write(f"{os.getpid()}\t{name}\t{dt - child:.4f}\n")
        if stack:
            stack[-1][1] += dt
ev.register("numba:compile", Listener())
sys.argv = ["gatsbi", *sys.argv[1:]]
try:
    runpy.run_module("gatsbi_cli", run_name="__main__")
except SystemExit as e:
    if e.code:
        raise
"""


def measured(args: list[str], cache: Path, events: Path) -> tuple[float, float]:
    """Run ``gatsbi ARGS`` with the listener; (wall seconds, CPU seconds of it and its children)."""
    env = dict(os.environ, NUMBA_CACHE_DIR=str(cache), GATSBI_COMPILE_EVENTS=str(events))
    before = os.times()
    t = time.perf_counter()
    r = subprocess.run(
        [sys.executable, "-c", CHILD, *args], cwd=ROOT, env=env, capture_output=True, text=True
    )
    wall = time.perf_counter() - t
    after = os.times()
    if r.returncode != 0:
        sys.exit(f"gatsbi {' '.join(args)} failed:\n{r.stderr[-2000:]}")
    cpu = (after.children_user - before.children_user) + (
        after.children_system - before.children_system
    )
    return wall, cpu


def reference_s() -> float:
    """Seconds of a fixed pure-Python loop (10 million additions): this machine's speed of the
    moment, printed beside the figures (a shared virtual machine's speed varies 1.5-2x)."""
    t = time.perf_counter()
    s = 0
    for i in range(10_000_000):
        s += i
    return time.perf_counter() - t


def read_events(path: Path) -> list[tuple[str, str, float]]:
    if not path.exists():
        return []
    rows = []
    for line in path.read_text().splitlines():
        pid, name, sec = line.split("\t")
        rows.append((pid, name, float(sec)))
    return rows


def summary(rows: list[tuple[str, str, float]]) -> dict[str, object]:
    by_pid: dict[str, list[tuple[str, float]]] = collections.defaultdict(list)
    for pid, name, sec in rows:
        by_pid[pid].append((name, sec))
    procs = []
    for ev in by_pid.values():
        own = [(n, s) for n, s in ev if n.startswith("gatsbi_cli.")]
        procs.append(
            {
                "events": len(ev),
                "compile_s": round(sum(s for _, s in ev), 1),
                "gatsbi_kernels": len({n for n, _ in own}),
                "gatsbi_compilations": len(own),  # a kernel compiled for two signatures: two
                "gatsbi_s": round(sum(s for _, s in own), 1),
            }
        )
    seen: dict[str, set[str]] = collections.defaultdict(set)
    for pid, name, _ in rows:
        if name.startswith("gatsbi_cli."):
            seen[name].add(pid)
    twice = sorted(n for n, p in seen.items() if len(p) > 1)
    return {"processes": procs, "gatsbi_kernels_compiled_twice": twice}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    ap.add_argument("--jobs", type=int, nargs="+", default=[2], choices=[1, 2])
    ap.add_argument("--after", nargs=argparse.REMAINDER, default=None)
    a = ap.parse_args()
    after = a.after or [*MAIN]
    print(
        f"# {os.cpu_count()} cores, load average {os.getloadavg()[0]:.2f} at start; "
        f"reference loop {reference_s():.2f} s"
    )
    out: dict[str, object] = {}
    for jobs in a.jobs:
        with tempfile.TemporaryDirectory(prefix="gatsbi-compile-") as d:
            cache, ev1, ev2 = Path(d) / "cache", Path(d) / "warm.tsv", Path(d) / "after.tsv"
            wall, cpu = measured(["-q", "warm-up", "--jobs", str(jobs)], cache, ev1)
            s = summary(read_events(ev1))
            run_dir = Path(d) / "out"
            extra = [] if "-o" in after else ["-o", str(run_dir)]
            wall2, _ = measured(["-q", *after, *extra], cache, ev2)
            left = read_events(ev2)
            print(
                f"warm-up --jobs {jobs}: {wall:.1f} s wall, {cpu:.1f} CPU-s; "
                + "; ".join(
                    f"process {i + 1}: {p['gatsbi_kernels']} gatsbi kernels compiled "
                    f"({p['gatsbi_compilations']} compilations, {p['gatsbi_s']} s), "
                    f"{p['events']} events in all ({p['compile_s']} s)"
                    for i, p in enumerate(s["processes"])  # type: ignore[attr-defined]
                )
            )
            print(
                f"  gatsbi kernels compiled by two processes: "
                f"{', '.join(s['gatsbi_kernels_compiled_twice']) or 'none'}"  # type: ignore[arg-type]
            )
            print(
                f"  then gatsbi {' '.join(after)}: {wall2:.1f} s, {len(left)} compile events"
                + (f" ({', '.join(sorted({n for _, n, _ in left}))})" if left else "")
            )
            out[f"jobs{jobs}"] = {
                "wall_s": round(wall, 1),
                "cpu_s": round(cpu, 1),
                **s,
                "after_wall_s": round(wall2, 1),
                "after_events": len(left),
            }
    print(f"# load average {os.getloadavg()[0]:.2f} at end; reference loop {reference_s():.2f} s")
    print(json.dumps(out))


if __name__ == "__main__":
    main()

"""How ``gatsbi run`` scales with the bridge: the same bridge type at 50, 100, 200 and 500 m span.

    python bench/scale.py [--bridge box_girder] [--spans 50,100,200,500] [--out DIR]

For each span ``gatsbi sim`` writes a flight like the committed samples (``--decimate 10
--azimuth-step 1.5``, seed 0) and ``gatsbi run LOG --bridge-label-field label --bridge-label 1``
maps, segments, plans, solves, routes and exports it with its defaults, in a child process
whose peak RSS is read from its own resource usage (``wait4``; solver processes included).
Printed per span: the inspection targets (bridge voxels, inspectable faces, GTSP vertices and
photos), the time of every stage from ``report.json``, the total wall and CPU time and the peak
memory; then, between successive spans, each stage's growth exponent ``log(t2/t1) / log(n2/n1)``
against the GTSP vertices (1 is linear, about 1.1 is n log n over these sizes). A run that
fails is reported with its error line and the table goes on. Runs one span after the other
(never in parallel): the machine's load average is printed with every row.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parents[1]
SIM = ["--decimate", "10", "--azimuth-step", "1.5", "--seed", "0"]
RUN = ["--bridge-label-field", "label", "--bridge-label", "1"]


def _child(args: list[str]) -> dict[str, Any]:
    """``python -m gatsbi_cli ARGS``: exit status, output, wall and CPU time, peak RSS.

    The child is reaped with ``wait4``, so its CPU time and peak RSS are its own (with the
    processes it waited for, such as the solver's jobs), not a maximum over earlier children.
    """
    cmd = [sys.executable, "-m", "gatsbi_cli", "-q", *args]
    with tempfile.TemporaryFile("w+") as fo, tempfile.TemporaryFile("w+") as fe:
        t0 = time.perf_counter()
        proc = subprocess.Popen(cmd, cwd=ROOT, stdout=fo, stderr=fe, text=True)
        _, status, ru = os.wait4(proc.pid, 0)
        wall = time.perf_counter() - t0
        proc.returncode = os.waitstatus_to_exitcode(status)
        fo.seek(0)
        fe.seek(0)
        out, err = fo.read(), fe.read().strip()
    return {
        "code": proc.returncode,
        "stdout": out,
        "stderr": err,
        "wall_s": wall,
        "cpu_s": ru.ru_utime + ru.ru_stime,
        "peak_rss": ru.ru_maxrss * 1024,
    }


def measure_span(bridge: str, span: float, tmp: Path) -> dict[str, Any]:
    log = tmp / f"{bridge}-{span:g}.mcap"
    out = tmp / f"run-{span:g}"
    row: dict[str, Any] = {"span_m": span, "load_before": os.getloadavg()[0]}
    sim = _child(["sim", "--bridge", bridge, "--span", f"{span:g}", *SIM, "-o", str(log)])
    row["sim_s"] = sim["wall_s"]
    if sim["code"] != 0:
        row["error"] = f"sim: {sim['stderr'].splitlines()[-1] if sim['stderr'] else sim['code']}"
        return row
    row["log_mb"] = log.stat().st_size / 1e6
    run = _child(["run", str(log), *RUN, "-o", str(out), "--json"])
    row.update(
        {"run_wall_s": run["wall_s"], "run_cpu_s": run["cpu_s"], "peak_rss": run["peak_rss"]}
    )
    row["load_after"] = os.getloadavg()[0]
    if run["code"] != 0:
        row["error"] = f"run: {run['stderr'].splitlines()[-1] if run['stderr'] else run['code']}"
        return row
    doc = json.loads(run["stdout"])
    plan, mp = doc.get("plan", {}), doc.get("map", {})
    row.update(
        {
            "stages_s": doc.get("stages_s", {}),
            "total_s": doc.get("total_s"),
            "known_voxels": mp.get("known_voxels"),
            "bridge_voxels": mp.get("bridge_voxels"),
            "inspectable": plan.get("inspectable"),
            "gtsp_vertices": plan.get("gtsp_vertices"),
            "gtsp_sets": plan.get("gtsp_sets"),
            "photos": (doc.get("route") or {}).get("photos", plan.get("photos")),
        }
    )
    return row


def growth(rows: list[dict[str, Any]], key: str = "gtsp_vertices") -> list[str]:
    """Per pair of successive finished spans: each stage's exponent against ``key``."""
    done = [r for r in rows if "stages_s" in r and r.get(key)]
    lines = []
    for a, b in zip(done, done[1:], strict=False):
        ratio = b[key] / a[key]
        if ratio <= 1.0:
            continue
        parts = []
        for stage, t2 in b["stages_s"].items():
            t1 = a["stages_s"].get(stage)
            if t1 and t2 and t1 > 0.05:
                parts.append(f"{stage} {math.log(t2 / t1) / math.log(ratio):.2f}")
        nlogn = math.log(ratio * math.log(b[key]) / math.log(a[key])) / math.log(ratio)
        lines.append(
            f"  {a['span_m']:g} -> {b['span_m']:g} m ({key} x{ratio:.2f}; n log n = {nlogn:.2f}): "
            + ", ".join(parts)
        )
    return lines


def _print_row(r: dict[str, Any]) -> None:
    if "error" in r:
        print(f"{r['span_m']:>6g} m  failed: {r['error']}", flush=True)
        return
    st = ", ".join(f"{k} {v:.1f}" for k, v in r["stages_s"].items())
    print(
        f"{r['span_m']:>6g} m  bridge voxels {r['bridge_voxels']:>6}  inspectable {r['inspectable']:>7}  "
        f"GTSP {r['gtsp_vertices']:>6} vertices / {r['gtsp_sets']:>5} sets  | {st} | "
        f"total {r['total_s']:.1f} s (wall {r['run_wall_s']:.1f} s, CPU {r['run_cpu_s']:.1f} s)  "
        f"peak RSS {r['peak_rss'] / 2**30:.2f} GiB  | sim {r['sim_s']:.0f} s  "
        f"load {r['load_before']:.1f}->{r['load_after']:.1f}",
        flush=True,
    )


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--bridge", default="box_girder")
    ap.add_argument("--spans", default="50,100,200,500")
    ap.add_argument("--out", type=Path, default=None, help="Keep logs and runs here.")
    ap.add_argument("--json", action="store_true", help="Also print every row as JSON.")
    ns = ap.parse_args()
    spans = [float(s) for s in ns.spans.split(",")]
    print(
        f"gatsbi run on {ns.bridge} at spans {', '.join(f'{s:g}' for s in spans)} m; "
        f"{os.cpu_count()} cores, load {os.getloadavg()[0]:.1f}",
        flush=True,
    )
    rows = []
    with tempfile.TemporaryDirectory(prefix="gatsbi-scale-") as d:
        tmp = ns.out or Path(d)
        tmp.mkdir(parents=True, exist_ok=True)
        for span in spans:
            rows.append(measure_span(ns.bridge, span, tmp))
            _print_row(rows[-1])
    print("growth exponent of each stage's time against the GTSP vertices:")
    print("\n".join(growth(rows)) or "  (fewer than two finished spans)")
    if ns.json:
        print(json.dumps(rows, indent=1))


if __name__ == "__main__":
    main()

"""Both planning models side by side on the sample flights: surface coverage (true mesh and
map, read back from the written mission), photos, tour length, flight time and wall time.

    python bench/coverage.py                      # both samples, both models
    python bench/coverage.py --sample box_girder  # one sample
    python bench/coverage.py --log X.mcap --truth X_truth.npz -- --bridge-label-field label --bridge-label 1

Each model runs ``gatsbi run LOG --truth TRUTH --model M`` in a fresh process (numba caches warm
after the first run); the figures come from its ``report.json``: ``truth`` and its classes count
the true surface some known free voxel centre at least 1 m from the mesh can photograph, ``any``
the share out of the surface seen from any known free voxel centre, ``map`` the map's faces. The
load average is printed before and after (the machine may be shared).
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
SAMPLES = {
    "box_girder": (
        "sample_data/box_girder.mcap",
        "sample_data/box_girder_truth.npz",
        ["--bridge-label-field", "label", "--bridge-label", "1"],
    ),
    "arch": (
        "sample_data/arch.bag",
        "sample_data/arch_truth.npz",
        ["--cloud-topic", "/lidar/points", "--bridge-label-field", "label", "--bridge-label", "1"],
    ),
}


def run(log: str, truth: str, extra: list[str], model: str, out: Path) -> dict[str, object]:
    cmd = [sys.executable, "-m", "gatsbi_cli", "run", log, "--truth", truth, "--model", model]
    cmd += [*extra, "--no-pictures", "-o", str(out)]
    t0 = time.perf_counter()
    p = subprocess.run(cmd, cwd=ROOT, capture_output=True, text=True)
    wall = time.perf_counter() - t0
    if p.returncode != 0:
        raise SystemExit(f"{' '.join(cmd)} failed:\n{p.stderr[-2000:]}")
    rep = json.loads((out / "report.json").read_text())
    return {"report": rep, "wall_s": wall}


def row(name: str, model: str, r: dict[str, object]) -> str:
    rep = r["report"]
    assert isinstance(rep, dict)
    t = rep["coverage"]["truth"]
    m = rep["coverage"]["map"]
    by = t["by_class"]

    def pct(v: object) -> str:
        return "   -  " if v is None else f"{100 * float(v):5.1f}%"  # type: ignore[arg-type]

    any_spot = (t.get("any_spot") or {}).get("fraction")
    return (
        f"{name:<11} {model:<6} {pct(t['fraction'])} {pct(by['top'])} {pct(by['side'])} "
        f"{pct(by['underside'])} {pct(any_spot)} {pct(m['fraction'])} {rep['route']['photos']:>6} "
        f"{rep['route']['flown_length_m']:>8.0f} {rep['flight']['estimated_time_s'] / 60:>6.1f} "
        f"{t.get('min_clearance_m', float('nan')):>6.2f} {rep['stages_s'].get('plan', 0):>6.1f} "
        f"{float(r['wall_s']):>7.1f}"  # type: ignore[arg-type]
    )


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sample", choices=sorted(SAMPLES), action="append")
    ap.add_argument("--log")
    ap.add_argument("--truth")
    ap.add_argument("--models", default="cover,paper")
    ap.add_argument("extra", nargs="*", help="options passed to gatsbi run (after --)")
    a = ap.parse_args()
    jobs = []
    if a.log:
        if not a.truth:
            ap.error("--log needs --truth")
        jobs.append((Path(a.log).stem, a.log, a.truth, list(a.extra)))
    else:
        for s in a.sample or sorted(SAMPLES):
            log, truth, extra = SAMPLES[s]
            jobs.append((s, log, truth, extra + list(a.extra)))
    print(
        f"{'bridge':<11} {'model':<6} {'truth':>6} {'top':>6} {'sides':>6} {'under':>6} "
        f"{'any':>6} {'map':>6} {'photos':>6} {'flown m':>8} {'min':>6} {'clr m':>6} {'plan s':>6} {'wall s':>7}"
    )
    print(f"load average {os.getloadavg()}", flush=True)
    with tempfile.TemporaryDirectory() as tmp:
        for name, log, truth, extra in jobs:
            for model in a.models.split(","):
                r = run(log, truth, extra, model, Path(tmp) / f"{name}_{model}")
                print(row(name, model, r), flush=True)
    print(f"load average {os.getloadavg()}")


if __name__ == "__main__":
    main()

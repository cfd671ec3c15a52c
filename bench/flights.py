"""A sim bridge inspected in two stages, and a flight cut short: `python bench/flights.py OUT`.

1. `gatsbi sim` surveys the bridge (flight 1), `gatsbi run` plans mission 1 on it;
2. `gatsbi sim --fly-mission mission.plan` flies mission 1 with photo events (flight 2),
   `gatsbi run flight2 --previous out1` inserts it and plans mission 2 for what is left;
3. the same with flight 2 cut at half its duration (`--duration`), as a resumed inspection.

Prints, per case, the photos of flight 2 and of mission 2, how many mission-2 photos see no
face flight 2 did not already see (on the final map, with the report's camera and limits), and
the coverage per flight and cumulative from report.json (map and true mesh).
Options: --kind box_girder --span 10 --width 4 --height 6 (the tests' small bridge by default).
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
# this worktree's gatsbi_cli, not bench/coverage.py as 'coverage' (numba imports coverage)
sys.path[:] = [str(ROOT), *(p for p in sys.path if Path(p or ".").resolve() != ROOT / "bench")]
SENSOR = ["--decimate", "10", "--azimuth-step", "1.0", "--seed", "1"]
LABELS = ["--bridge-label-field", "label", "--bridge-label", "1"]


def gatsbi(*args: str) -> float:
    """Run gatsbi (skipped when its ``-o`` output exists already: a re-run reuses the stages)."""
    if Path(args[-1]).exists():
        return 0.0
    t = time.perf_counter()
    r = subprocess.run(
        [sys.executable, "-m", "gatsbi_cli", *args], cwd=ROOT, capture_output=True, text=True
    )
    if r.returncode != 0:
        sys.exit(f"gatsbi {' '.join(args)} failed:\n{r.stderr[-3000:]}")
    return time.perf_counter() - t


def redundant_photos(out: Path) -> tuple[int, int, float]:
    """Mission photos of ``out`` that see only faces the earlier flights' photos saw; the
    mission's photos; the least new area (m^2) a mission photo sees."""
    from gatsbi_cli.inspect.surface import bridge_surface, faces_seen
    from gatsbi_cli.mission.score import judge_of, mission_photos, readback_geo
    from gatsbi_cli.sitemap import SiteMap

    sm = SiteMap.load(out / "site.gmap")
    meta = json.loads((out / "site.gtsp.json").read_text())
    judge, _ = judge_of(meta)
    lim = (judge.hfov_deg, judge.vfov_deg, judge.near, judge.far, judge.max_incidence_deg)
    surf = bridge_surface(sm, judge.far + 1.0)
    ph = sm.photos
    done, _ = faces_seen(surf, ph[:, 3:6], ph[:, 6], ph[:, 7], *lim)
    launch = meta["takeoff_ground"]
    mp = mission_photos(out / "mission.plan", readback_geo(out / "mission.plan", launch))
    _, per = faces_seen(surf, mp.position, mp.yaw, mp.pitch, *lim)
    new = np.array([float(surf.area[fs[~done[fs]]].sum()) for fs in per])
    return int((new <= 0).sum()), len(new), float(new.min()) if len(new) else 0.0


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("out", type=Path)
    ap.add_argument("--kind", default="box_girder")
    ap.add_argument("--span", default="10")
    ap.add_argument("--width", default="4")
    ap.add_argument("--height", default="6")
    ap.add_argument("--survey", type=Path, default=None, help="a survey log with its --truth world")
    ap.add_argument("--truth", type=Path, default=None)
    ap.add_argument("--decimate", default="10", help="of the mission flights' LiDAR sweeps")
    ap.add_argument("--cases", default="full,cut", help="full, cut or both")
    a = ap.parse_args()
    SENSOR[1] = a.decimate
    d = a.out
    d.mkdir(parents=True, exist_ok=True)
    world = ["--span", a.span, "--width", a.width, "--deck-height", a.height, "--no-obstacles"]
    if a.survey is not None:  # e.g. sample_data/box_girder.mcap + box_girder_truth.npz
        for src, name in ((a.survey, "survey.mcap"), (a.truth, "truth.npz")):
            if not (d / name).exists():
                (d / name).write_bytes(Path(src).read_bytes())
    t = {"survey": gatsbi("sim", "--bridge", a.kind, *world, "--standoff", "6", *SENSOR,
                          "--truth", str(d / "truth.npz"), "-o", str(d / "survey.mcap"))}  # fmt: skip
    run = [*LABELS, "--truth", str(d / "truth.npz"), "--no-pictures"]
    t["run 1"] = gatsbi("run", str(d / "survey.mcap"), *run, "-o", str(d / "out1"))
    dur = json.loads((d / "out1" / "report.json").read_text())
    print(f"mission 1: {dur['mission']['items']} items; run 1 {t['run 1']:.0f} s")
    for case, extra in (("full", []), ("cut", ["--duration", "half"])):
        if case not in a.cases.split(","):
            continue
        if extra:
            est = float(dur["flight"]["estimated_time_s"])
            extra = ["--duration", f"{0.5 * est:.0f}"]
        log = d / f"flight2_{case}.mcap"
        t[f"fly {case}"] = gatsbi("sim", "--fly-mission", str(d / "out1" / "mission.plan"),
                                  "--world", str(d / "truth.npz"), *SENSOR, *extra, "-o", str(log))  # fmt: skip
        out = d / f"out2_{case}"
        t[f"run 2 {case}"] = gatsbi(
            "run", str(log), *run, "--previous", str(d / "out1"), "-o", str(out)
        )
        rep = json.loads((out / "report.json").read_text())
        fl = rep["flights"]
        bad, n, least = redundant_photos(out)
        print(
            f"\n{case}: flight 2 {' '.join(extra) or '(whole mission)'}; run 2 {t[f'run 2 {case}']:.0f} s"
        )
        for f in fl["flights"]:
            print(f"  flight {f['flight']} {f['log']}: {f['photos']} photos, map {f['map']['fraction']:.3f}, "
                  f"truth {f.get('truth', {}).get('fraction')}")  # fmt: skip
        print(
            f"  flights together: map {fl['flown']['map']['fraction']:.3f}, truth {fl['flown'].get('truth', {}).get('fraction')}"
        )
        wp = fl["with_plan"]
        print(f"  + mission 2 ({wp['photos'] - fl['flown']['photos']} photos): map {wp['map']['fraction']:.3f}, "
              f"truth {wp.get('truth', {}).get('fraction')}")  # fmt: skip
        print(
            f"  mission-2 photos seeing only faces flight 2 saw: {bad} of {n} (least new area {least:.2f} m2)"
        )
    print("\nwall seconds:", {k: round(v, 1) for k, v in t.items()})


if __name__ == "__main__":
    main()

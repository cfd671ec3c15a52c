"""Silent wrong output from run folders: a run folder holds one run's artifacts or is refused.

'gatsbi run' locks its folder (a second run into it is refused), stages every artifact and
moves them in only when all stages succeeded (a failed run leaves the previous run intact),
and stamps them in run.json; 'gatsbi report' refuses a folder whose artifacts are a mix."""

from __future__ import annotations

import fcntl
import hashlib
from pathlib import Path

import pytest

from gatsbi_cli.fileio import write_json_artifact
from gatsbi_cli.runfolder import LOCK_FILE, RUN_FILE, RUN_KIND, RUN_VERSION
from tests.hostile.harness import refused, write_json
from tests.mission.routes import route_body


def previous_run(d: Path, art: dict[str, Path], complete: bool = True) -> Path:
    """A run folder as 'gatsbi run' commits it: artifacts plus run.json with their sha256."""
    d.mkdir()
    (d / "site.gmap").write_bytes(art["gmap"].read_bytes())
    write_json(d / "site.route", route_body())
    write_json(d / "params.json", {"gatsbi": "test", "mission": {"speed": 3.0, "hold_s": 1.0}})
    files = {
        p.name: {"sha256": hashlib.sha256(p.read_bytes()).hexdigest(), "bytes": p.stat().st_size}
        for p in sorted(d.iterdir())
    }
    body = {"run_id": "abc123", "complete": complete}
    if complete:
        body["files"] = files
    write_json_artifact(d / RUN_FILE, RUN_KIND, RUN_VERSION, body)
    return d


def test_a_second_run_into_a_locked_folder_is_refused(art: dict[str, Path]) -> None:
    d = previous_run(art["dir"] / "out", art)
    with open(d / LOCK_FILE, "w") as fh:
        fcntl.flock(fh.fileno(), fcntl.LOCK_EX)
        refused(
            ["run", art["r2"], "-o", d],
            1,
            "another 'gatsbi run' is writing into",
            [d],
        )
        refused(["report", d], 1, "still writing", [d])


def test_a_failed_run_leaves_the_previous_run_intact(art: dict[str, Path]) -> None:
    """The map stage fails (the log is not a readable bag): no new file, no staging folder, no
    lock, the old artifacts and stamps untouched."""
    d = previous_run(art["dir"] / "out", art)
    refused(["run", art["r2"], "-o", d, "--home", "38.9,-76.9,10"], 1, "cannot open", [d])


def test_report_refuses_a_mix_of_runs(art: dict[str, Path]) -> None:
    d = previous_run(art["dir"] / "out", art)
    body = route_body()
    body["summary"]["flown_length_m"] = 99.0  # another run's route
    write_json(d / "site.route", body)
    refused(["report", d], 1, ["site.route is not the file run abc123 wrote", "mixes runs"], [d])


def test_report_refuses_a_missing_stamped_artifact(art: dict[str, Path]) -> None:
    d = previous_run(art["dir"] / "out", art)
    (d / "site.gmap").unlink()
    refused(["report", d], 1, "site.gmap of run abc123 is missing", [d])


def test_report_refuses_a_half_committed_run(art: dict[str, Path]) -> None:
    d = previous_run(art["dir"] / "out", art, complete=False)
    refused(["report", d], 1, "incomplete run", [d])


@pytest.mark.parametrize(
    "body",
    ["[]", '{"format": "gatsbi-run", "version": 1, "complete": true, "files": {"../x": {}}}'],
)
def test_report_refuses_a_forged_manifest(art: dict[str, Path], body: str) -> None:
    d = previous_run(art["dir"] / "out", art)
    (d / RUN_FILE).write_text(body)
    refused(["report", d], 1, "run.json", [d])

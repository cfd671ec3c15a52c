"""A ``gatsbi run`` folder: one run's artifacts, locked while written, stamped in ``run.json``.

Every artifact is written into a fresh hidden staging folder inside the run folder and moved into
place only when every stage succeeded (:func:`commit`); ``run.json`` (the run's id and the sha256 of
every artifact but the report's own files) is rewritten last. :func:`check_run_folder` is what
``gatsbi report`` runs first: it refuses a folder whose artifacts are a mix of runs.
"""

from __future__ import annotations

import contextlib
import hashlib
import os
from collections.abc import Iterator
from pathlib import Path

from gatsbi_cli._version import __version__
from gatsbi_cli.errors import GatsbiError
from gatsbi_cli.fileio import parse_json, write_json_artifact
from gatsbi_cli.report import ARTIFACTS
from gatsbi_cli.viz.view3d import VIEW_NAME

MISSION_SUFFIX = {
    "plan": ".plan",
    "wpl": ".waypoints",
    "kml": ".kml",
    "geojson": ".geojson",
    "csv": ".csv",
    "kmz": ".kmz",
    "litchi": "_litchi.csv",
}

RUN_KIND = "gatsbi-run"
RUN_VERSION = 1
RUN_FILE = "run.json"
SORTIES_FILE = "sorties.json"
LOCK_FILE = ".gatsbi-run.lock"
#: Files ``gatsbi report`` rewrites: not stamped, since a report may legitimately change them
#: (the report, the two pictures and the 3D view).
REPORT_FILES = ("report.json", "top.png", "side.png", VIEW_NAME)


def _sha256(path: Path) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as fh:
        for chunk in iter(lambda: fh.read(1 << 20), b""):
            h.update(chunk)
    return h.hexdigest()


@contextlib.contextmanager
def locked(out: Path) -> Iterator[None]:
    """Hold an exclusive lock on ``out`` for a run (a crashed run's lock dies with it)."""
    import fcntl

    lock = out / LOCK_FILE
    fd = os.open(lock, os.O_RDWR | os.O_CREAT, 0o644)
    try:
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            raise GatsbiError(
                f"another 'gatsbi run' is writing into {str(out)!r}; wait for it or give "
                "another -o folder"
            ) from None
        os.ftruncate(fd, 0)
        os.write(fd, f"{os.getpid()}\n".encode())
        try:
            yield
        finally:
            with contextlib.suppress(OSError):
                os.unlink(lock)
    finally:
        os.close(fd)


def _stale(out: Path) -> list[Path]:
    """Artifacts of an earlier run in ``out`` (replaced or removed when a new run commits)."""
    names = set(ARTIFACTS.values()) | {ARTIFACTS["plan"] + ".json", *REPORT_FILES}
    names |= {f"mission{sfx}" for sfx in MISSION_SUFFIX.values()}
    names |= {p.name for p in out.glob("mission_*.plan")} | {SORTIES_FILE}  # sorties
    return [out / n for n in sorted(names) if (out / n).is_file()]


def commit(stage: Path, out: Path, run_id: str) -> list[Path]:
    """Move every staged file into ``out`` and stamp them in ``run.json`` (written last)."""
    staged = sorted(p for p in stage.iterdir() if p.is_file())
    files = {
        p.name: {"sha256": _sha256(p), "bytes": p.stat().st_size}
        for p in staged
        if p.name not in REPORT_FILES
    }
    manifest = out / RUN_FILE
    # first mark the folder incomplete: a crash while moving leaves a folder 'report' refuses
    write_json_artifact(manifest, RUN_KIND, RUN_VERSION, {"run_id": run_id, "complete": False})
    names = {p.name for p in staged}
    for old in _stale(out):
        if old.name not in names:
            old.unlink()
    moved = []
    for p in staged:
        os.replace(p, out / p.name)
        moved.append(out / p.name)
    write_json_artifact(
        manifest,
        RUN_KIND,
        RUN_VERSION,
        {"run_id": run_id, "complete": True, "gatsbi": __version__, "files": files},
    )
    return moved


def check_run_folder(outdir: str | os.PathLike[str]) -> str | None:
    """Refuse a run folder that is being written, was left half-committed, or whose stamped
    artifacts are not the ones its run wrote (a mix of runs). Returns the run id (None for a
    folder without ``run.json``: made by hand or by a gatsbi before run stamps)."""
    d = Path(outdir)
    lock = d / LOCK_FILE
    if lock.is_file():
        import fcntl

        with open(lock, "rb") as fh:
            try:
                fcntl.flock(fh.fileno(), fcntl.LOCK_SH | fcntl.LOCK_NB)
            except OSError:
                raise GatsbiError(
                    f"a 'gatsbi run' is still writing into {str(outdir)!r}; wait for it to finish"
                ) from None
    params = d / ARTIFACTS["params"]
    if params.is_file():
        body = parse_json(params.read_text(encoding="utf-8", errors="replace"), str(params))
        if not isinstance(body, dict):
            raise GatsbiError(
                f"{str(params)!r} holds a JSON {type(body).__name__}, not the parameters object "
                "'gatsbi run' writes"
            )
    manifest = d / RUN_FILE
    if not manifest.is_file():
        return None
    from gatsbi_cli.fileio import read_json_artifact

    doc = read_json_artifact(manifest, RUN_KIND, RUN_VERSION)
    if doc.get("complete") is not True or not isinstance(doc.get("files"), dict):
        raise GatsbiError(
            f"{str(outdir)!r} holds an incomplete run (interrupted while its files were moved "
            "into place); re-run 'gatsbi run'"
        )
    for name, want in doc["files"].items():
        p = d / str(name)
        if Path(str(name)).name != name or not isinstance(want, dict):
            raise GatsbiError(f"{str(manifest)!r} lists the odd entry {name!r}")
        if not p.is_file():
            raise GatsbiError(
                f"{str(outdir)!r}: {name} of run {doc.get('run_id')} is missing; re-run 'gatsbi run'"
            )
        if p.stat().st_size != want.get("bytes") or _sha256(p) != want.get("sha256"):
            raise GatsbiError(
                f"{str(outdir)!r}: {name} is not the file run {doc.get('run_id')} wrote (changed "
                "or from another run); the folder mixes runs, re-run 'gatsbi run'"
            )
    return str(doc.get("run_id"))

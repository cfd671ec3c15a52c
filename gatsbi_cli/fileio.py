"""Atomic output and versioned JSON artifacts shared by every stage.

Bad input must never leave a half-written output: every writer goes through
:func:`atomic_write`, which writes a temporary file beside the target and renames it.
``-`` as a path means standard output (text artifacts only).
"""

from __future__ import annotations

import contextlib
import json
import os
import sys
import tempfile
from collections.abc import Iterator
from pathlib import Path
from typing import IO, Any

from gatsbi_cli.errors import GatsbiError


@contextlib.contextmanager
def atomic_write(path: str | os.PathLike[str], mode: str = "w") -> Iterator[IO[Any]]:
    """Open ``path`` for writing through a temporary file renamed into place on success.

    ``path == "-"`` yields standard output (text mode only). On any exception the temporary
    file is removed and the target is left untouched.
    """
    if str(path) == "-":
        if "b" in mode:
            yield sys.stdout.buffer
        else:
            yield sys.stdout
        sys.stdout.flush()
        return
    target = Path(path)
    directory = target.parent if str(target.parent) else Path(".")
    if not directory.is_dir():
        raise GatsbiError(f"output directory {str(directory)!r} does not exist; create it first")
    fd, tmp = tempfile.mkstemp(prefix=f".{target.name}.", suffix=".tmp", dir=directory)
    try:
        os.chmod(tmp, 0o666 & ~_umask())
        with os.fdopen(fd, mode) as fh:
            yield fh
        os.replace(tmp, target)
    except BaseException:
        with contextlib.suppress(OSError):
            os.unlink(tmp)
        raise


def _umask() -> int:
    # mkstemp creates 0600 files; outputs should get the usual permissions.
    mask = os.umask(0)
    os.umask(mask)
    return mask


def write_json_artifact(
    path: str | os.PathLike[str], kind: str, version: int, body: dict[str, Any]
) -> None:
    """Write ``body`` as a JSON artifact tagged ``{"format": kind, "version": version}``."""
    doc = {"format": kind, "version": version, **body}
    with atomic_write(path) as fh:
        json.dump(doc, fh, indent=1, allow_nan=False)
        fh.write("\n")


def read_json_artifact(
    path: str | os.PathLike[str],
    kind: str,
    max_version: int,
    error: type[GatsbiError] = GatsbiError,
) -> dict[str, Any]:
    """Read a JSON artifact written by :func:`write_json_artifact`, checking kind and version."""
    p = Path(path)
    if str(path) == "-":
        text = sys.stdin.read()
    else:
        if not p.is_file():
            raise error(f"{str(path)!r} does not exist or is not a file")
        text = p.read_text(encoding="utf-8", errors="replace")
    try:
        doc = json.loads(text)
    except json.JSONDecodeError as exc:
        raise error(
            f"{str(path)!r} is not a {kind} file (not valid JSON: {exc.msg} at line {exc.lineno}); "
            "it may be truncated or of another kind"
        ) from None
    if not isinstance(doc, dict) or doc.get("format") != kind:
        found = doc.get("format") if isinstance(doc, dict) else type(doc).__name__
        raise error(f"{str(path)!r} is not a {kind} file (format {found!r})")
    ver = doc.get("version")
    if not isinstance(ver, int) or ver < 1 or ver > max_version:
        raise error(
            f"{str(path)!r} has {kind} version {ver!r}; this gatsbi reads versions 1..{max_version}, "
            "upgrade gatsbi or regenerate the file"
        )
    return doc

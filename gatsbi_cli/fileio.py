"""Atomic output, the shared output guard, and versioned JSON artifacts of every stage.

Bad input must never leave a half-written output: every writer goes through
:func:`atomic_write`, which writes a temporary file beside the target and renames it (a
character device or FIFO such as ``/dev/null`` is written through, never renamed over; any
other non-regular target is refused). ``-`` as a path means standard output (text artifacts
only). Every command calls :func:`check_output` on its destinations *before* any work, so an
output can never land on one of its inputs, inside an input log folder, or on an input's
``.json`` sidecar, and an unwritable destination is reported before minutes of work are spent.
"""

from __future__ import annotations

import contextlib
import errno
import json
import os
import stat
import sys
import tempfile
from collections.abc import Iterator, Mapping, Sequence
from pathlib import Path
from typing import IO, Any

from gatsbi_cli.errors import GatsbiError, UsageError

PathLike = str | os.PathLike[str]


def _write_through(st: os.stat_result) -> bool:
    # /dev/null, /dev/stdout, a terminal, a named pipe: stream into it, never replace it
    return stat.S_ISCHR(st.st_mode) or stat.S_ISFIFO(st.st_mode)


def _os_error(path: PathLike, exc: OSError) -> GatsbiError:
    why = exc.strerror or type(exc).__name__
    hint = {
        errno.ENOSPC: "; free some space or write elsewhere",
        errno.EDQUOT: "; free some space or write elsewhere",
        errno.EROFS: "; the file system is read-only, write elsewhere",
        errno.EACCES: "; check the permissions or write elsewhere",
        errno.EPERM: "; check the permissions or write elsewhere",
    }.get(exc.errno or 0, "")
    return GatsbiError(f"cannot write {str(path)!r}: {why}{hint}; nothing was written")


@contextlib.contextmanager
def atomic_write(path: PathLike, mode: str = "w") -> Iterator[IO[Any]]:
    """Open ``path`` for writing through a temporary file renamed into place on success.

    ``path == "-"`` yields standard output (text mode only). A character device or FIFO
    (``/dev/null``) is written through; a directory or other non-regular file is refused. A
    symbolic link is kept and its target replaced. On any exception the temporary file is
    removed and the target is left untouched.

    Parameters
    ----------
    path : str or os.PathLike
        The file.
    mode : {"w", "wb"}
        Text or binary.

    Yields
    ------
    file object

    Raises
    ------
    UsageError
        ``path`` is a directory or another non-regular file, or its folder is missing or not
        writable.
    GatsbiError
        An ``OSError`` while writing (disk full, read-only), as one line.
    """
    if str(path) == "-":
        if "b" in mode:
            yield sys.stdout.buffer
        else:
            yield sys.stdout
        sys.stdout.flush()
        return
    target = Path(os.path.realpath(path))
    try:
        st: os.stat_result | None = target.stat()
    except OSError:
        st = None
    if st is not None and not stat.S_ISREG(st.st_mode):
        if not _write_through(st):
            raise UsageError(
                f"output {str(path)!r} exists and is not a regular file; give a file name"
            )
        try:
            with open(target, mode) as fh:
                yield fh
        except OSError as exc:
            raise _os_error(path, exc) from None
        return
    directory = target.parent
    if not directory.is_dir():
        raise GatsbiError(f"output directory {str(directory)!r} does not exist; create it first")
    try:
        fd, tmp = tempfile.mkstemp(prefix=f".{target.name}.", suffix=".tmp", dir=directory)
    except OSError as exc:
        raise _os_error(path, exc) from None
    try:
        os.chmod(tmp, 0o666 & ~_umask())
        with os.fdopen(fd, mode) as fh:
            yield fh
        os.replace(tmp, target)
    except BaseException as exc:
        with contextlib.suppress(OSError):
            os.unlink(tmp)
        if isinstance(exc, OSError) and not isinstance(exc, BrokenPipeError):
            raise _os_error(path, exc) from None
        raise


@contextlib.contextmanager
def atomic_group(*paths: PathLike) -> Iterator[list[Path]]:
    """Temporary paths beside each of ``paths``, all renamed into place only if the block ends
    without an exception (else all removed): files that belong together (an instance and its
    sidecar) appear together or not at all.

    Parameters
    ----------
    *paths : str or os.PathLike
        The files to write.

    Yields
    ------
    list of Path
        One temporary path per file, in the same order.

    Raises
    ------
    GatsbiError
        A file cannot be written or renamed.
    """
    targets = [Path(os.path.realpath(p)) for p in paths]
    through = [t.exists() and not t.is_file() for t in targets]  # /dev/null: write through
    tmps = [
        t if th else t.parent / f".{t.name}.{os.getpid()}.group.tmp"
        for t, th in zip(targets, through, strict=True)
    ]
    try:
        yield tmps
        for tmp, target, th in zip(tmps, targets, through, strict=True):
            if not th:
                os.replace(tmp, target)
    except OSError as exc:
        raise _os_error(targets[0], exc) from None
    finally:
        for tmp, th in zip(tmps, through, strict=True):
            if not th:
                with contextlib.suppress(OSError):
                    os.unlink(tmp)


def _is_within(child: Path, folder: Path) -> bool:
    try:
        child.relative_to(folder)
    except ValueError:
        return False
    return True


def _same(a: Path, b: Path) -> bool:
    if a == b:
        return True
    try:
        return os.path.samefile(a, b)
    except OSError:
        return False


def check_output(
    output: PathLike | None,
    inputs: Sequence[PathLike | None] = (),
    *,
    sidecars: Sequence[PathLike] = (),
    option: str = "-o",
    folder: bool = False,
) -> None:
    """Refuse, before any work, an output that would destroy an input or cannot be written.

    The output and the extra files the command writes beside it must not be any of the inputs,
    a ``.json`` sidecar of an input, or lie inside an input that is a folder (a ROS 2 bag
    directory). The destination's folder must exist and be writable, and an existing
    destination must be a regular file (or a device such as ``/dev/null``, written through).

    Parameters
    ----------
    output : str or os.PathLike, optional
        The output (``None`` or ``-``: stdout, nothing to check).
    inputs : sequence of str or os.PathLike
        The command's inputs (None entries are skipped).
    sidecars : sequence of str or os.PathLike
        Files written beside the output, e.g. a plan's ``.json``.
    option : str
        The option that named the output, for the message.
    folder : bool
        The output is a folder (``gatsbi run``).

    Raises
    ------
    UsageError
        The first rule broken (exit status 2).
    """
    if output is None or str(output) == "-":
        return
    outs = [Path(output), *(Path(s) for s in sidecars)]
    ins: list[tuple[Path, str]] = []
    for p in inputs:
        if p is None or str(p) in ("", "-"):
            continue
        ip = Path(os.path.realpath(p))
        ins += [(ip, "an input"), (Path(str(ip) + ".json"), "the .json sidecar of an input")]
    for out in outs:
        real = Path(os.path.realpath(out))
        for ip, what in ins:
            if _same(real, ip):
                raise UsageError(
                    f"{option} {str(out)!r} is {what} ({str(ip)!r}) and would be destroyed; "
                    "choose another name"
                )
            if ip.is_dir() and _is_within(real, ip):
                raise UsageError(
                    f"{option} {str(out)!r} lies inside the input folder {str(ip)!r} "
                    "(a recorded log); write elsewhere"
                )
        _check_destination(out, real, option, folder)


def _check_destination(out: Path, real: Path, option: str, folder: bool) -> None:
    if folder:
        if real.exists() and not real.is_dir():
            raise UsageError(
                f"{option} {str(out)!r} exists and is not a folder; give a folder name"
            )
        base = real
        while not base.exists():
            base = base.parent
        if not base.is_dir():
            raise UsageError(f"{option} {str(out)!r}: {str(base)!r} is not a folder")
        if not os.access(base, os.W_OK | os.X_OK):
            raise UsageError(f"{option} {str(out)!r}: folder {str(base)!r} is not writable")
        return
    if real.is_dir():
        raise UsageError(f"{option} {str(out)!r} is a folder; give a file name")
    if real.exists():
        st = real.stat()
        if not stat.S_ISREG(st.st_mode):
            if _write_through(st):
                return
            raise UsageError(
                f"{option} {str(out)!r} exists and is not a regular file; give a file name"
            )
    parent = real.parent
    if not parent.is_dir():
        raise UsageError(
            f"{option} {str(out)!r}: directory {str(out.parent) or '.'!r} does not exist; create it first"
        )
    if not os.access(parent, os.W_OK | os.X_OK):
        raise UsageError(
            f"{option} {str(out)!r}: directory {str(out.parent) or '.'!r} is not writable"
        )


def _umask() -> int:
    # mkstemp creates 0600 files; outputs should get the usual permissions.
    mask = os.umask(0)
    os.umask(mask)
    return mask


def write_json_artifact(
    path: str | os.PathLike[str], kind: str, version: int, body: Mapping[str, object]
) -> None:
    """Write ``body`` as a JSON artifact tagged ``{"format": kind, "version": version}``,
    atomically.

    Parameters
    ----------
    path : str or os.PathLike
        The file; ``-`` writes standard output.
    kind : str
        The artifact kind, e.g. ``gatsbi-plan``.
    version : int
        Its format version.
    body : mapping
        JSON-ready values (no NaN).

    Raises
    ------
    GatsbiError
        The file cannot be written.
    ValueError
        ``body`` holds NaN or infinity.
    """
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
    """Read a JSON artifact written by :func:`write_json_artifact`, checking kind and version.

    Parameters
    ----------
    path : str or os.PathLike
        The file; ``-`` reads standard input.
    kind : str
        The kind it must be.
    max_version : int
        The newest version this gatsbi reads.
    error : type of GatsbiError
        The error raised (a stage's own, e.g. :class:`PlanError`).

    Returns
    -------
    dict
        The whole document, ``format`` and ``version`` included.

    Raises
    ------
    GatsbiError
        Of type ``error``: missing, unreadable, not JSON, another kind or an unknown version.
    """
    p = Path(path)
    if str(path) == "-":
        text = sys.stdin.read()
    else:
        if not p.is_file():
            raise error(f"{str(path)!r} does not exist or is not a file")
        try:
            text = p.read_text(encoding="utf-8", errors="replace")
        except OSError as exc:
            raise error(f"cannot read {str(path)!r}: {exc.strerror or exc}") from None
    doc = parse_json(text, str(path), kind, error)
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


def json_default(o: object) -> object:
    """The ``default=`` of :func:`json.dump` for gatsbi's documents: numpy integers, floats and
    arrays become their Python values.

    Parameters
    ----------
    o : object
        A value :mod:`json` cannot write by itself.

    Returns
    -------
    object
        ``int(o)``, ``float(o)`` or ``o.tolist()`` (nested lists, or a scalar for a 0-d array).

    Raises
    ------
    TypeError
        Any other type, as :mod:`json` itself would (a document never turns an unknown object
        into a string silently).
    """
    import numpy as np

    if isinstance(o, np.integer):
        return int(o)
    if isinstance(o, np.floating):
        return float(o)
    if isinstance(o, np.ndarray):
        return o.tolist()
    raise TypeError(f"not JSON serialisable: {type(o).__name__}")


def parse_json(
    text: str, where: str, kind: str = "JSON", error: type[GatsbiError] = GatsbiError
) -> Any:
    """``json.loads`` whose every failure (syntax, absurd nesting, huge integers) is one line.

    Parameters
    ----------
    text : str
        The document.
    where : str
        Where it came from, for the message.
    kind : str
        What it should be, for the message.
    error : type of GatsbiError
        The error raised.

    Returns
    -------
    Any
        What the JSON holds (any JSON value).

    Raises
    ------
    GatsbiError
        Of type ``error``, naming the line of a syntax error.
    """
    try:
        return json.loads(text)
    except json.JSONDecodeError as exc:
        raise error(
            f"{where!r} is not a {kind} file (not valid JSON: {exc.msg} at line {exc.lineno}); "
            "it may be truncated or of another kind"
        ) from None
    except RecursionError:
        raise error(f"{where!r} is not a {kind} file (JSON nested too deeply)") from None
    except ValueError as exc:  # e.g. an integer of more than 4300 digits
        raise error(f"{where!r} is not a {kind} file ({exc})") from None


def available_memory() -> int:
    """Bytes this process can still allocate: the smaller of the kernel's ``MemAvailable`` and
    the head room under its address-space and data limits (``ulimit -v``, ``-d``).

    Returns
    -------
    int
        Bytes; very large when nothing can be read.
    """
    import resource

    avail = 1 << 62
    try:
        with open("/proc/meminfo", encoding="ascii") as fh:
            for line in fh:
                if line.startswith("MemAvailable:"):
                    avail = int(line.split()[1]) * 1024
                    break
    except (OSError, ValueError, IndexError):
        pass
    used = {"VmSize": 0, "VmData": 0}
    try:
        with open("/proc/self/status", encoding="ascii") as fh:
            for line in fh:
                key = line.split(":", 1)[0]
                if key in used:
                    used[key] = int(line.split()[1]) * 1024
    except (OSError, ValueError, IndexError):
        pass
    for lim, key in ((resource.RLIMIT_AS, "VmSize"), (resource.RLIMIT_DATA, "VmData")):
        soft = resource.getrlimit(lim)[0]
        if soft != resource.RLIM_INFINITY:
            avail = min(avail, max(0, soft - used[key]))
    return avail


def gib(n: float) -> str:
    """Bytes as a short human figure ("3.2 GiB", "512 MiB").

    Parameters
    ----------
    n : float
        Bytes.

    Returns
    -------
    str
    """
    if n >= 1 << 30:
        g = n / (1 << 30)
        return f"{g:.1f} GiB" if g < 1e4 else f"{g:.2g} GiB"
    return f"{n / (1 << 20):.0f} MiB"

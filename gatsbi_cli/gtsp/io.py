"""GTSPLIB instance files and GLNS-style tour files.

Reader: every TSPLIB/GTSPLIB variant the benchmark set uses (EUC_2D, CEIL_2D, ATT, GEO, EUC_3D
with NODE_COORD_SECTION; EXPLICIT with FULL_MATRIX, UPPER_ROW, LOWER_ROW, UPPER_DIAG_ROW,
LOWER_DIAG_ROW and their column twins), sets as ``GTSP_SET_SECTION`` lines ``k v1 v2 ... -1``.
Writer: EXPLICIT FULL_MATRIX, or EUC_3D/EUC_2D NODE_COORD_SECTION for coordinate instances
(always for more than 3000 vertices), which GLNS reads unchanged.
"""

from __future__ import annotations

import math
import os
import re
import sys
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from gatsbi_cli.errors import InstanceError, UsageError
from gatsbi_cli.fileio import atomic_write
from gatsbi_cli.gtsp.instance import COORD_TYPES, FORBIDDEN, GtspInstance

if TYPE_CHECKING:
    from gatsbi_cli.gtsp.result import SolveResult

SECTIONS = (
    "NODE_COORD_SECTION",
    "EDGE_WEIGHT_SECTION",
    "GTSP_SET_SECTION",
    "DISPLAY_DATA_SECTION",
    "FIXED_EDGES_SECTION",
    "TOUR_SECTION",
    "DEPOT_SECTION",
)
MATRIX_FORMATS = (
    "FULL_MATRIX",
    "UPPER_ROW",
    "LOWER_ROW",
    "UPPER_DIAG_ROW",
    "LOWER_DIAG_ROW",
    "UPPER_COL",
    "LOWER_COL",
    "UPPER_DIAG_COL",
    "LOWER_DIAG_COL",
)
# Column formats of a symmetric matrix equal the transposed row formats.
_COL_TWIN = {
    "UPPER_COL": "LOWER_ROW",
    "LOWER_COL": "UPPER_ROW",
    "UPPER_DIAG_COL": "LOWER_DIAG_ROW",
    "LOWER_DIAG_COL": "UPPER_DIAG_ROW",
}
DENSE_WRITE_MAX = 3000


def _read_text(path: str | os.PathLike[str]) -> tuple[str, str]:
    if str(path) == "-":
        return sys.stdin.read(), "<stdin>"
    p = Path(path)
    try:
        data = p.read_bytes()
    except FileNotFoundError:
        raise InstanceError(f"instance file {str(p)!r} does not exist") from None
    except IsADirectoryError:
        raise InstanceError(
            f"instance path {str(p)!r} is a directory, not a GTSPLIB file"
        ) from None
    except OSError as exc:
        raise InstanceError(f"cannot read instance file {str(p)!r}: {exc.strerror}") from None
    try:
        return data.decode("utf-8"), str(p)
    except UnicodeDecodeError:
        raise InstanceError(
            f"{str(p)!r} is not a GTSPLIB text file (binary content); expected 'NAME : ...' headers"
        ) from None


def _split_sections(text: str, where: str) -> tuple[dict[str, str], dict[str, list[str]]]:
    headers: dict[str, str] = {}
    sections: dict[str, list[str]] = {}
    current: list[str] | None = None
    for raw in text.splitlines():
        line = raw.strip()
        if not line:
            continue
        word = line.split(None, 1)[0].rstrip(":").upper()
        if word == "EOF":
            break
        if word in SECTIONS:
            current = sections.setdefault(word, [])
            rest = line[len(line.split(None, 1)[0]) :].strip().lstrip(":").strip()
            if rest:
                current.append(rest)
            continue
        m = re.match(r"^([A-Za-z_][A-Za-z0-9_]*)\s*:\s*(.*)$", line)
        if m and (current is None or not _numeric_start(line)):
            key = m.group(1).upper()
            headers[key] = m.group(2).strip()
            current = None
            continue
        if current is None:
            raise InstanceError(
                f"{where}: unexpected line {raw[:60]!r} outside any section; "
                "is this a GTSPLIB file ('NAME : ...', 'DIMENSION : ...', ... 'GTSP_SET_SECTION')?"
            )
        current.append(line)
    return headers, sections


def _numeric_start(line: str) -> bool:
    c = line[0]
    return c.isdigit() or c in "+-."


def _int_header(headers: dict[str, str], key: str, where: str) -> int:
    if key not in headers:
        raise InstanceError(f"{where}: header {key} missing; add e.g. '{key} : 10'")
    try:
        v = int(headers[key].split()[0])
    except (ValueError, IndexError):
        raise InstanceError(f"{where}: {key} {headers[key]!r} is not an integer") from None
    if v < 1:
        raise InstanceError(f"{where}: {key} {v!r} must be at least 1")
    return v


def _numbers(lines: list[str], where: str, what: str) -> np.ndarray:
    try:
        return np.array(" ".join(lines).split(), dtype=np.float64)
    except ValueError:
        bad = next(t for t in " ".join(lines).split() if not _is_float(t))
        raise InstanceError(f"{where}: {what} holds a non-number {bad!r}") from None


def _is_float(t: str) -> bool:
    try:
        float(t)
    except ValueError:
        return False
    return True


def _read_matrix(vals: np.ndarray, n: int, fmt: str, where: str) -> np.ndarray:
    fmt = _COL_TWIN.get(fmt, fmt)
    need = {
        "FULL_MATRIX": n * n,
        "UPPER_ROW": n * (n - 1) // 2,
        "LOWER_ROW": n * (n - 1) // 2,
        "UPPER_DIAG_ROW": n * (n + 1) // 2,
        "LOWER_DIAG_ROW": n * (n + 1) // 2,
    }[fmt]
    if vals.size < need:
        raise InstanceError(
            f"{where}: EDGE_WEIGHT_SECTION ({fmt}) is truncated: {vals.size} numbers, "
            f"{need} needed for DIMENSION {n}"
        )
    if vals.size > need:
        raise InstanceError(
            f"{where}: EDGE_WEIGHT_SECTION ({fmt}) has {vals.size} numbers, {need} expected for "
            f"DIMENSION {n}; check DIMENSION and EDGE_WEIGHT_FORMAT"
        )
    if not np.all(np.isfinite(vals)) or np.any(vals != np.round(vals)):
        raise InstanceError(f"{where}: EDGE_WEIGHT_SECTION must hold integers")
    _check_weight_range(vals, where)
    w = vals.astype(np.int64)
    if fmt == "FULL_MATRIX":
        return w.reshape(n, n).copy()
    mat = np.zeros((n, n), dtype=np.int64)
    if fmt == "UPPER_ROW":
        iu = np.triu_indices(n, 1)
    elif fmt == "LOWER_ROW":
        iu = np.tril_indices(n, -1)
    elif fmt == "UPPER_DIAG_ROW":
        iu = np.triu_indices(n, 0)
    else:
        iu = np.tril_indices(n, 0)
    mat[iu] = w
    mat.T[iu] = w
    return mat


#: Largest edge weight the solver takes: its forbidden-edge cost. Sums of n such weights stay
#: far inside int64, so a tour cost is never wrapped around.
MAX_WEIGHT = FORBIDDEN


def _check_weight_range(vals: np.ndarray, where: str) -> None:
    if vals.size == 0:
        return
    lo, hi = float(vals.min()), float(vals.max())
    if lo < 0:
        raise InstanceError(
            f"{where}: EDGE_WEIGHT_SECTION holds the negative weight {int(lo)}; "
            "the solver needs weights >= 0"
        )
    if hi > MAX_WEIGHT:
        raise InstanceError(
            f"{where}: EDGE_WEIGHT_SECTION holds the weight {hi:.6g}, above the solver's integer "
            f"range (0..{MAX_WEIGHT}, where {MAX_WEIGHT} marks a forbidden edge); rescale the weights"
        )


def _check_coord_range(coords: np.ndarray, wt: str, where: str) -> None:
    if wt == "GEO" or coords.size == 0:
        return  # great-circle distances are bounded by the Earth's size
    span = float(np.linalg.norm(coords.max(axis=0) - coords.min(axis=0)))
    if wt == "ATT":
        span /= math.sqrt(10.0)
    if not span < MAX_WEIGHT:
        raise InstanceError(
            f"{where}: NODE_COORD_SECTION spans {span:.6g} ({wt} distance), above the solver's "
            f"integer range (edge costs 0..{MAX_WEIGHT}); rescale the coordinates"
        )


def _read_sets(lines: list[str], n: int, m: int, where: str) -> list[np.ndarray]:
    vals = _numbers(lines, where, "GTSP_SET_SECTION")
    if np.any(vals != np.round(vals)):
        raise InstanceError(f"{where}: GTSP_SET_SECTION must hold integers")
    tok = vals.astype(np.int64)
    ends = np.flatnonzero(tok == -1)
    if ends.size == 0 or ends[-1] != tok.size - 1:
        raise InstanceError(
            f"{where}: GTSP_SET_SECTION is truncated: every set line must end with -1 "
            "('k v1 v2 ... -1')"
        )
    sets: dict[int, np.ndarray] = {}
    start = 0
    for e in ends.tolist():
        row = tok[start:e]
        start = e + 1
        if row.size == 0:
            raise InstanceError(f"{where}: GTSP_SET_SECTION has a line with only -1 (no set id)")
        k = int(row[0])
        if not 1 <= k <= m:
            raise InstanceError(f"{where}: set id {k!r} outside 1..GTSP_SETS={m}")
        if k in sets:
            raise InstanceError(f"{where}: set {k} is listed twice in GTSP_SET_SECTION")
        members = row[1:]
        bad = members[(members < 1) | (members > n)]
        if bad.size:
            raise InstanceError(
                f"{where}: set {k} names vertex {int(bad[0])!r}, outside 1..DIMENSION={n}"
            )
        sets[k] = members - 1
    if len(sets) != m:
        missing = sorted(set(range(1, m + 1)) - set(sets))
        raise InstanceError(
            f"{where}: GTSP_SETS says {m} sets but GTSP_SET_SECTION lists {len(sets)} "
            f"(first missing set id: {missing[0]})"
        )
    return [sets[k] for k in range(1, m + 1)]


def read_gtsplib(path: str | os.PathLike[str]) -> GtspInstance:
    """Read a GTSPLIB file (``TYPE : GTSP``; EXPLICIT matrices or coordinates).

    Parameters
    ----------
    path : str or os.PathLike
        The file; ``-`` reads standard input.

    Returns
    -------
    GtspInstance

    Raises
    ------
    InstanceError
        The file is missing or unreadable, a header is missing or malformed, a section holds a
        non-number, or the sets do not partition the vertices.
    """
    text, where = _read_text(path)
    if not text.strip():
        raise InstanceError(f"{where}: empty file; expected a GTSPLIB instance")
    headers, sections = _split_sections(text, where)
    if "DIMENSION" not in headers and "GTSP_SET_SECTION" not in sections:
        raise InstanceError(
            f"{where}: not a GTSPLIB file (no DIMENSION header, no GTSP_SET_SECTION)"
        )
    name = (
        headers.get("NAME", "").split()[0] if headers.get("NAME", "").split() else Path(where).stem
    )
    n = _int_header(headers, "DIMENSION", where)
    if "GTSP_SETS" not in headers:
        raise InstanceError(
            f"{where}: header GTSP_SETS missing; add 'GTSP_SETS : <number of sets>'"
        )
    m = _int_header(headers, "GTSP_SETS", where)
    if "GTSP_SET_SECTION" not in sections:
        raise InstanceError(
            f"{where}: GTSP_SET_SECTION missing; a GTSP instance must list its sets as "
            "'k v1 v2 ... -1' lines after 'GTSP_SET_SECTION'"
        )
    wtype = headers.get("EDGE_WEIGHT_TYPE", "").split()
    if not wtype:
        raise InstanceError(f"{where}: EDGE_WEIGHT_TYPE missing; e.g. 'EDGE_WEIGHT_TYPE : EUC_2D'")
    wt = wtype[0].upper()
    sets = _read_sets(sections["GTSP_SET_SECTION"], n, m, where)
    comment = headers.get("COMMENT", "")
    if wt == "EXPLICIT":
        fmt = headers.get("EDGE_WEIGHT_FORMAT", "").split()
        if not fmt or fmt[0].upper() not in MATRIX_FORMATS:
            raise InstanceError(
                f"{where}: EDGE_WEIGHT_FORMAT {headers.get('EDGE_WEIGHT_FORMAT', '')!r} unsupported; "
                f"use one of {', '.join(MATRIX_FORMATS)}"
            )
        if "EDGE_WEIGHT_SECTION" not in sections:
            raise InstanceError(f"{where}: EXPLICIT weights but no EDGE_WEIGHT_SECTION")
        vals = _numbers(sections["EDGE_WEIGHT_SECTION"], where, "EDGE_WEIGHT_SECTION")
        mat = _read_matrix(vals, n, fmt[0].upper(), where)
        sym = bool(np.array_equal(mat, mat.T))
        return GtspInstance(name, n, sets, "EXPLICIT", matrix=mat, comment=comment, symmetric=sym)
    if wt not in COORD_TYPES:
        raise InstanceError(
            f"{where}: EDGE_WEIGHT_TYPE {wt!r} unsupported; use EXPLICIT, {', '.join(COORD_TYPES)}"
        )
    if "NODE_COORD_SECTION" not in sections:
        raise InstanceError(f"{where}: EDGE_WEIGHT_TYPE {wt} needs a NODE_COORD_SECTION")
    dim = COORD_TYPES[wt]
    vals = _numbers(sections["NODE_COORD_SECTION"], where, "NODE_COORD_SECTION")
    if vals.size != n * (dim + 1):
        raise InstanceError(
            f"{where}: NODE_COORD_SECTION has {vals.size} numbers; {n * (dim + 1)} expected for "
            f"{n} vertices of {wt} ('id x y{' z' if dim == 3 else ''}' per line) - truncated?"
        )
    rows = vals.reshape(n, dim + 1)
    ids = rows[:, 0].astype(np.int64)
    if not np.array_equal(np.sort(ids), np.arange(1, n + 1)):
        bad = ids[(ids < 1) | (ids > n)]
        what = f"id {int(bad[0])!r} outside 1..{n}" if bad.size else "a repeated id"
        raise InstanceError(f"{where}: NODE_COORD_SECTION has {what}")
    coords = np.empty((n, dim), dtype=np.float64)
    coords[ids - 1] = rows[:, 1:]
    if not np.all(np.isfinite(coords)):
        raise InstanceError(f"{where}: NODE_COORD_SECTION holds a non-finite coordinate")
    _check_coord_range(coords, wt, where)
    return GtspInstance(name, n, sets, wt, coords=coords, comment=comment, symmetric=True)


def write_gtsplib(inst: GtspInstance, path: str | os.PathLike[str]) -> None:
    """Write an instance as GTSPLIB (EXPLICIT FULL_MATRIX, or a NODE_COORD_SECTION),
    atomically.

    Parameters
    ----------
    inst : GtspInstance
        The instance.
    path : str or os.PathLike
        The file; ``-`` writes standard output.

    Raises
    ------
    GatsbiError
        The file cannot be written.
    """
    use_coords = inst.coords is not None and not inst.overrides
    with atomic_write(path) as fh:
        fh.write(f"NAME : {inst.name}\n")
        fh.write(f"TYPE : {'GTSP' if inst.symmetric else 'AGTSP'}\n")
        if inst.comment:
            fh.write(f"COMMENT : {' '.join(inst.comment.split())}\n")
        fh.write(f"DIMENSION : {inst.n}\n")
        fh.write(f"GTSP_SETS : {inst.m}\n")
        if use_coords:
            assert inst.coords is not None
            fh.write(f"EDGE_WEIGHT_TYPE : {inst.weight_type}\n")
            fh.write("NODE_COORD_SECTION\n")
            for k, row in enumerate(inst.coords):
                fh.write(f"{k + 1} " + " ".join(repr(float(x)) for x in row) + "\n")
        else:
            mat = inst.dense_matrix()
            fh.write("EDGE_WEIGHT_TYPE : EXPLICIT\n")
            fh.write("EDGE_WEIGHT_FORMAT : FULL_MATRIX\n")
            fh.write("EDGE_WEIGHT_SECTION\n")
            for row in mat:
                fh.write(" ".join(map(str, row.tolist())) + "\n")
        fh.write("GTSP_SET_SECTION\n")
        for k, s in enumerate(inst.sets):
            fh.write(f"{k + 1} " + " ".join(str(int(v) + 1) for v in s) + " -1\n")
        fh.write("EOF\n")


@dataclass
class TourFile:
    """A tour read from a GLNS-style tour file: cost, 0-based tour, the instance it names.

    ``instance_path`` is the ``Instance File`` line resolved against the tour's folder;
    ``source`` the tour file it was read from.
    """

    cost: int
    tour: list[int]
    instance_path: Path | None
    source: str = "<stdin>"

    def checked_instance(self) -> Path:
        """The named instance, refused unless it lies in the tour's own folder (or below).

        A tour file is data: its ``Instance File`` line must not send gatsbi to read (and a
        route stage to trust) a file anywhere on disk. Pass ``--instance`` to use another one.

        Returns
        -------
        Path

        Raises
        ------
        UsageError
            The tour names no instance, was read from stdin, or names one outside its folder.
        """
        if self.instance_path is None:
            raise UsageError(
                f"tour {self.source!r} names no 'Instance File'; pass --instance site.gtsp "
                "(the plan it was solved from)"
            )
        if self.source == "<stdin>":
            raise UsageError(
                "a tour read from stdin cannot name its instance; pass --instance site.gtsp"
            )
        folder = Path(os.path.realpath(self.source)).parent
        target = Path(os.path.realpath(self.instance_path))
        try:
            target.relative_to(folder)
        except ValueError:
            raise UsageError(
                f"tour {self.source!r} names instance {str(self.instance_path)!r}, outside the "
                f"tour's folder {str(folder)!r}; pass --instance {str(self.instance_path)!r} "
                "if that is really the plan"
            ) from None
        return self.instance_path


def write_tour(
    path: str | os.PathLike[str],
    result: SolveResult,
    instance_path: str | os.PathLike[str] | None = None,
    name: str = "",
) -> None:
    """Write a tour in GLNS's format (1-based vertices) plus an ``Instance File`` line.

    The instance path is written relative to the tour file's folder (absolute for stdout).

    Parameters
    ----------
    path : str or os.PathLike
        The tour file; ``-`` writes standard output.
    result : SolveResult
        The tour and its cost.
    instance_path : str or os.PathLike, optional
        The instance it solves.
    name : str
        The instance's name, for the header.
    """
    lines = []
    if name:
        lines.append(f"Problem Instance : {name}")
    if instance_path is not None and str(instance_path) != "-":
        ip = Path(instance_path).resolve()
        rel = str(ip) if str(path) == "-" else os.path.relpath(ip, Path(path).resolve().parent)
        lines.append(f"Instance File : {rel}")
    lines.append(f"Solver Settings : gatsbi mode={result.mode} seed={result.seed}")
    lines.append(f"Solver Time : {result.time_s:.3f} sec")
    lines.append(f"Tour Cost : {int(result.cost)}")
    lines.append("Tour : [" + ", ".join(str(int(v) + 1) for v in result.tour) + "]")
    with atomic_write(path) as fh:
        fh.write("\n".join(lines) + "\n")


def read_tour(path: str | os.PathLike[str]) -> TourFile:
    """Read a GLNS-style tour file (``Tour Cost : c``, ``Tour : [v1, ...]`` 1-based).

    Parameters
    ----------
    path : str or os.PathLike
        The tour file; ``-`` reads standard input.

    Returns
    -------
    TourFile
        Cost, 0-based tour and the instance it names.

    Raises
    ------
    InstanceError
        No ``Tour`` line, or vertices that are not positive integers.
    """
    text, where = _read_text(path)
    cost: int | None = None
    tour: list[int] | None = None
    inst: Path | None = None
    for line in text.splitlines():
        if ":" not in line:
            continue
        key, _, value = line.partition(":")
        key = key.strip().lower()
        value = value.strip()
        if key == "tour cost":
            try:
                cost = int(float(value))
            except ValueError:
                raise InstanceError(f"{where}: 'Tour Cost' {value!r} is not a number") from None
        elif key == "tour":
            body = value.strip().lstrip("[").rstrip("]")
            try:
                tour = [int(t) - 1 for t in body.replace(",", " ").split()]
            except ValueError:
                raise InstanceError(
                    f"{where}: 'Tour' {value[:40]!r} must be a list of vertex ids '[1, 5, 9]'"
                ) from None
            if any(v < 0 for v in tour):
                raise InstanceError(f"{where}: tour vertex ids must be 1-based (>= 1)")
        elif key == "instance file" and value:
            p = Path(value)
            if not p.is_absolute() and where != "<stdin>":
                p = Path(where).resolve().parent / p
            inst = p
    if tour is None or cost is None:
        raise InstanceError(
            f"{where}: not a tour file; expected 'Tour Cost : c' and 'Tour : [v1, v2, ...]' lines"
        )
    return TourFile(cost=cost, tour=tour, instance_path=inst, source=where)

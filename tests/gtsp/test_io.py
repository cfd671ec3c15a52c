"""GTSPLIB reading/writing, tour files, and clear errors from bad files."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from gatsbi_cli.errors import InstanceError
from gatsbi_cli.gtsp import (
    FORBIDDEN,
    GtspInstance,
    SolveResult,
    read_gtsplib,
    read_tour,
    write_gtsplib,
    write_tour,
)
from tests.conftest import run_cli, run_gatsbi

TINY = """NAME : tiny
TYPE : GTSP
DIMENSION : 5
GTSP_SETS : 3
EDGE_WEIGHT_TYPE : EUC_2D
NODE_COORD_SECTION
1 0 0
2 3 4
3 10 0
4 0 10
5 6 8
GTSP_SET_SECTION
1 1 -1
2 2 3 -1
3 4 5 -1
EOF
"""


def best_known(shared: Path) -> dict[str, tuple[int, int, int]]:
    rows = (shared / "gtsplib" / "best_known.tsv").read_text().splitlines()[1:]
    return {r.split("\t")[0]: tuple(int(x) for x in r.split("\t")[1:4]) for r in rows}  # type: ignore[misc]


def test_reads_every_shared_instance(shared_dir: Path) -> None:
    bk = best_known(shared_dir)
    seen_types = set()
    for name, (n, m, _) in bk.items():
        inst = read_gtsplib(shared_dir / "gtsplib" / f"{name}.gtsp")
        assert (inst.n, inst.m) == (n, m), name
        assert sum(s.size for s in inst.sets) == n
        seen_types.add(inst.weight_type)
        if name == "65rbg323":
            assert not inst.symmetric
        if inst.coords is not None:
            assert inst.matrix is None  # coordinate instances keep no dense matrix
    assert seen_types == {"EUC_2D", "CEIL_2D", "ATT", "GEO", "EXPLICIT"}


def test_tsplib_rounding_rules() -> None:
    xy = np.array([[0.0, 0.0], [3.0, 4.4], [1.0, 1.0]])
    sets = [np.array([0]), np.array([1]), np.array([2])]
    assert GtspInstance("e", 3, sets, "EUC_2D", coords=xy).cost(0, 1) == 5  # nint(5.37)
    assert GtspInstance("c", 3, sets, "CEIL_2D", coords=xy).cost(0, 1) == 6
    # ATT: r = sqrt(29.36/10) = 1.713, nint 2 >= r -> 2
    assert GtspInstance("a", 3, sets, "ATT", coords=xy).cost(0, 1) == 2
    xyz = np.array([[0.0, 0.0, 0.0], [1.0, 2.0, 2.0], [0.0, 0.0, 0.4]])
    assert GtspInstance("z", 3, sets, "EUC_3D", coords=xyz).cost(0, 1) == 3
    # GEO: two points one degree of latitude apart on a meridian (TSPLIB formula)
    geo = np.array([[10.0, 20.0], [11.0, 20.0], [10.3, 20.0]])
    g = GtspInstance("g", 3, sets, "GEO", coords=geo)
    rrr, pi = 6378.388, 3.141592
    assert g.cost(0, 1) == int(rrr * (pi / 180.0) + 1.0)
    # 10.3 is 10 deg 30 min = 10.5 degrees
    assert g.cost(0, 2) == int(rrr * (0.5 * pi / 180.0) + 1.0)


@pytest.mark.parametrize(
    "fmt",
    ["FULL_MATRIX", "UPPER_ROW", "LOWER_ROW", "UPPER_DIAG_ROW", "LOWER_DIAG_ROW"],
)
def test_explicit_formats(tmp_path: Path, fmt: str) -> None:
    rng = np.random.default_rng(3)
    n = 6
    a = rng.integers(1, 99, (n, n))
    mat = np.triu(a, 1) + np.triu(a, 1).T
    if fmt == "FULL_MATRIX":
        vals = mat.ravel()
    elif fmt == "UPPER_ROW":
        vals = mat[np.triu_indices(n, 1)]
    elif fmt == "LOWER_ROW":
        vals = mat[np.tril_indices(n, -1)]
    elif fmt == "UPPER_DIAG_ROW":
        vals = mat[np.triu_indices(n, 0)]
    else:
        vals = mat[np.tril_indices(n, 0)]
    body = "\n".join(" ".join(map(str, vals[k : k + 7])) for k in range(0, vals.size, 7))
    text = (
        f"NAME : m\nTYPE : GTSP\nDIMENSION : {n}\nGTSP_SETS : 3\nEDGE_WEIGHT_TYPE : EXPLICIT\n"
        f"EDGE_WEIGHT_FORMAT : {fmt}\nEDGE_WEIGHT_SECTION\n{body}\n"
        "GTSP_SET_SECTION\n1 1 2 -1\n2 3 4 -1\n3 5 6 -1\nEOF\n"
    )
    p = tmp_path / "m.gtsp"
    p.write_text(text)
    inst = read_gtsplib(p)
    assert np.array_equal(inst.dense_matrix(), mat)
    assert inst.symmetric


def test_asymmetric_full_matrix_round_trip(tmp_path: Path) -> None:
    rng = np.random.default_rng(5)
    mat = rng.integers(0, 50, (7, 7))
    inst = GtspInstance(
        "asym",
        7,
        [np.array([0, 1]), np.array([2]), np.array([3, 4, 5, 6])],
        matrix=mat,
        symmetric=False,
    )
    p = tmp_path / "a.gtsp"
    write_gtsplib(inst, p)
    back = read_gtsplib(p)
    assert "TYPE : AGTSP" in p.read_text()
    assert np.array_equal(back.matrix, mat)
    assert not back.symmetric
    assert [s.tolist() for s in back.sets] == [s.tolist() for s in inst.sets]


def test_euc3d_round_trip_keeps_coordinates(tmp_path: Path) -> None:
    rng = np.random.default_rng(1)
    xyz = rng.uniform(-500, 500, (40, 3))
    sets = [np.arange(k, 40, 8) for k in range(8)]
    inst = GtspInstance("c3", 40, sets, "EUC_3D", coords=xyz)
    p = tmp_path / "c3.gtsp"
    write_gtsplib(inst, p)
    text = p.read_text()
    assert "EDGE_WEIGHT_TYPE : EUC_3D" in text and "NODE_COORD_SECTION" in text
    back = read_gtsplib(p)
    assert back.matrix is None
    assert np.array_equal(back.coords, xyz)
    t = [int(s[0]) for s in sets]
    assert back.tour_cost(t) == inst.tour_cost(t)


def test_overrides_forbid_and_replace() -> None:
    xy = np.array([[0.0, 0.0], [3.0, 4.0], [6.0, 8.0]])
    sets = [np.array([0]), np.array([1]), np.array([2])]
    inst = GtspInstance("o", 3, sets, "EUC_2D", coords=xy)
    o = inst.with_overrides({(0, 1): None, (1, 2): 7})
    assert o.cost(0, 1) == FORBIDDEN and o.cost(1, 0) == FORBIDDEN
    assert o.cost(1, 2) == 7 and o.cost(2, 1) == 7
    assert inst.cost(0, 1) == 5  # the original is untouched
    one_way = inst.with_overrides({(0, 1): 2}, symmetric=False)
    assert one_way.cost(0, 1) == 2 and one_way.cost(1, 0) == 5 and not one_way.symmetric
    with pytest.raises(InstanceError, match="outside"):
        inst.with_overrides({(0, 9): 1})


def test_tour_file_round_trip_relative_instance(tmp_path: Path) -> None:
    (tmp_path / "inst").mkdir()
    (tmp_path / "out").mkdir()
    ip = tmp_path / "inst" / "tiny.gtsp"
    ip.write_text(TINY)
    res = SolveResult(cost=25, tour=[0, 1, 4], time_s=0.1, seed=3, mode="fast")
    tp = tmp_path / "out" / "tiny.tour"
    write_tour(tp, res, instance_path=ip, name="tiny")
    text = tp.read_text()
    assert "Tour Cost : 25" in text
    assert "Tour : [1, 2, 5]" in text
    assert "Instance File : ../inst/tiny.gtsp" in text
    tf = read_tour(tp)
    assert tf.cost == 25 and tf.tour == [0, 1, 4]
    assert tf.instance_path is not None and tf.instance_path.resolve() == ip.resolve()


def test_stdin_instance() -> None:
    code, out, err = run_cli(["solve", "-", "--mode", "fast", "--json"], stdin=TINY)
    assert code == 0, err
    import json

    doc = json.loads(out)
    # tiny: vertex 1 fixed; best is 1 -> 2 (5) -> 5 (5) -> 1 (10) = 20
    assert doc["cost"] == 20
    assert sorted(doc["tour"]) == [1, 2, 5]
    assert set(doc) == {"cost", "tour", "time_s", "seed", "mode"}


def _bad(text: str, old: str, new: str) -> str:
    assert old in text
    return text.replace(old, new)


BAD_FILES = {
    "missing set section": (
        TINY.split("GTSP_SET_SECTION")[0] + "EOF\n",
        "GTSP_SET_SECTION missing",
    ),
    "vertex in two sets": (
        _bad(TINY, "3 4 5 -1", "3 4 5 2 -1"),
        "vertex 2 is in set 2 and in set 3",
    ),
    "set count mismatch": (_bad(TINY, "GTSP_SETS : 3", "GTSP_SETS : 4"), "GTSP_SETS says 4 sets"),
    "empty set": (
        _bad(_bad(TINY, "GTSP_SETS : 3", "GTSP_SETS : 4"), "3 4 5 -1", "3 4 5 -1\n4 -1"),
        "set 4 is empty",
    ),
    "unknown weight type": (
        _bad(TINY, "EUC_2D", "MAN_9D"),
        "EDGE_WEIGHT_TYPE 'MAN_9D' unsupported",
    ),
    "vertex out of range": (_bad(TINY, "2 2 3 -1", "2 2 3 9 -1"), "outside 1..DIMENSION=5"),
    "truncated coordinates": (_bad(TINY, "5 6 8\n", ""), "NODE_COORD_SECTION has 12 numbers"),
    "set line without -1": (TINY.replace("3 4 5 -1", "3 4 5"), "must end with -1"),
    "foreign file": ('{"format": "gatsbi-plan"}\n', "outside any section"),
    "empty file": ("", "empty file"),
}


def _matrix_text(values: str) -> str:
    return (
        "NAME : t\nTYPE : GTSP\nDIMENSION : 3\nGTSP_SETS : 2\nEDGE_WEIGHT_TYPE : EXPLICIT\n"
        f"EDGE_WEIGHT_FORMAT : UPPER_ROW\nEDGE_WEIGHT_SECTION\n{values}\n"
        "GTSP_SET_SECTION\n1 1 -1\n2 2 3 -1\nEOF\n"
    )


BAD_FILES["truncated matrix"] = (
    _matrix_text("4 5"),
    "EDGE_WEIGHT_SECTION (UPPER_ROW) is truncated",
)


@pytest.mark.parametrize("case", sorted(BAD_FILES))
def test_bad_files_clear_error(tmp_path: Path, case: str) -> None:
    text, msg = BAD_FILES[case]
    p = tmp_path / "bad.gtsp"
    p.write_text(text)
    with pytest.raises(InstanceError, match=msg.replace("(", r"\(").replace(")", r"\)")):
        read_gtsplib(p)


@pytest.mark.parametrize("case", ["vertex in two sets", "truncated matrix", "foreign file"])
def test_bad_files_exit_status_1(tmp_path: Path, case: str) -> None:
    text, msg = BAD_FILES[case]
    p = tmp_path / "bad.gtsp"
    p.write_text(text)
    out = tmp_path / "bad.tour"
    r = run_gatsbi(["solve", str(p), "-o", str(out)])
    assert r.returncode == 1
    assert r.stderr.startswith("error: ") and msg in r.stderr
    assert "Traceback" not in r.stderr
    assert not out.exists()


def test_missing_file_error(tmp_path: Path) -> None:
    code, _, err = run_cli(["solve", str(tmp_path / "nope.gtsp")])
    assert code == 1 and "does not exist" in err


def test_binary_file_error(tmp_path: Path) -> None:
    p = tmp_path / "x.gtsp"
    p.write_bytes(bytes(range(256)))
    with pytest.raises(InstanceError, match="not a GTSPLIB text file"):
        read_gtsplib(p)


def test_geo_matches_formula_on_shared_instance(shared_dir: Path) -> None:
    inst = read_gtsplib(shared_dir / "gtsplib" / "41gr202.gtsp")
    c = inst.coords
    assert c is not None

    def rad(x: float) -> float:
        deg = math.trunc(x)
        return 3.141592 * (deg + 5.0 * (x - deg) / 3.0) / 180.0

    i, j = 3, 150
    la1, lo1, la2, lo2 = rad(c[i, 0]), rad(c[i, 1]), rad(c[j, 0]), rad(c[j, 1])
    q1, q2, q3 = math.cos(lo1 - lo2), math.cos(la1 - la2), math.cos(la1 + la2)
    want = int(6378.388 * math.acos(0.5 * ((1 + q1) * q2 - (1 - q1) * q3)) + 1.0)
    assert inst.cost(i, j) == want

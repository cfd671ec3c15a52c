"""OctoMap .bt/.ot interchange: the real geb079.bt, OctoMap reading what we write, bad files."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from gatsbi_cli.errors import MapError
from gatsbi_cli.grid import octomap_io
from gatsbi_cli.grid.occupancy import OccupancyGrid, SensorModel
from gatsbi_cli.sitemap import SiteMap
from tests.conftest import run_gatsbi
from tests.grid.helpers import assert_same_voxels, octomap_voxels, random_scans

GEB = "geb079.bt"


@pytest.fixture(scope="module")
def geb(real_logs: Path) -> Path:
    return real_logs / GEB


def small_map(res: float = 0.2) -> SiteMap:
    g = OccupancyGrid(res, max_range=6.0)
    for pts, o in random_scans(seed=11, n_scans=3, n_points=1200, reach=8.0, res=res):
        g.insert_scan(pts, o)
    keys, vals = g.to_arrays()
    return SiteMap(res=res, keys=keys, logodds=vals, source="test")


def test_geb079_tree_counts(geb: Path) -> None:
    tree = octomap_io.read_tree(geb)
    assert tree.res == pytest.approx(0.08)
    assert tree.leaf_counts() == {
        "nodes": 532566,
        "inner": 532566 - 143729 - 284415,
        "leaves": 143729 + 284415,
        "occupied_leaves": 143729,
        "free_leaves": 284415,
    }


def test_geb079_as_sitemap_expands_pruned_leaves(geb: Path) -> None:
    """SiteMap stores finest-level voxels: a pruned leaf at depth d counts 8**(16-d) voxels
    (counts as OctoMap's own leaf iterator gives them)."""
    sm = SiteMap.load(geb)
    assert sm.res == pytest.approx(0.08)
    assert int(sm.occupied.sum()) == 185673
    assert int((~sm.occupied).sum()) == 950759
    assert set(np.unique(sm.logodds).tolist()) == {
        np.float32(SensorModel().clamp_min_log),
        np.float32(SensorModel().clamp_max_log),
    }
    assert octomap_io.read_tree(geb).voxel_counts() == {"occupied": 185673, "free": 950759}


def test_geb079_rewritten_byte_for_byte(geb: Path) -> None:
    """Our .bt writer (bottom-up tree, OctoMap's pruning, pre-order by Morton code) gives the
    very bytes OctoMap wrote."""
    raw = geb.read_bytes()
    ours = octomap_io.bt_bytes(SiteMap.load(geb))
    body = lambda b: b[b.index(b"\ndata\n") + 6 :]  # noqa: E731
    assert body(ours) == body(raw)
    assert b"size 532566\nres 0.08\n" in ours


def test_octomap_reads_our_bt_and_ot_voxel_by_voxel(tmp_path: Path) -> None:
    import octomap

    sm = small_map()
    octomap_io.write_bt(sm, tmp_path / "m.bt")
    octomap_io.write_ot(sm, tmp_path / "m.ot")
    bt = octomap.OcTree(0.1)
    assert bt.readBinary(str(tmp_path / "m.bt").encode())
    assert bt.getResolution() == pytest.approx(0.2)
    assert_same_voxels((sm.keys, sm.logodds), octomap_voxels(bt), exact=False)
    ot = octomap.OcTree.read(str(tmp_path / "m.ot").encode())
    assert ot is not None and ot.size() == octomap_io.read_tree(tmp_path / "m.ot").size
    assert_same_voxels((sm.keys, sm.logodds), octomap_voxels(ot), exact=True)


def test_we_read_octomaps_own_files(tmp_path: Path) -> None:
    import octomap

    t = octomap.OcTree(0.25)
    for pts, o in random_scans(seed=4, n_scans=3, n_points=800, reach=6.0, res=0.25):
        t.insertPointCloud(pts, o, maxrange=5.0)
    theirs = octomap_voxels(t)
    t.write(str(tmp_path / "o.ot").encode())
    ot = SiteMap.load(tmp_path / "o.ot")
    assert_same_voxels((ot.keys, ot.logodds), theirs, exact=True)
    t.writeBinary(str(tmp_path / "o.bt").encode())
    bt = SiteMap.load(tmp_path / "o.bt")
    assert_same_voxels((bt.keys, bt.logodds), theirs, exact=False)
    assert octomap_io.read_tree(tmp_path / "o.bt").size == t.size()


def test_ot_round_trip_is_lossless(tmp_path: Path) -> None:
    sm = small_map(0.5)
    octomap_io.write_ot(sm, tmp_path / "m.ot")
    back = SiteMap.load(tmp_path / "m.ot")
    assert_same_voxels((back.keys, back.logodds), (sm.keys, sm.logodds), exact=True)


def test_empty_map_round_trip(tmp_path: Path) -> None:
    sm = SiteMap(res=0.5, keys=np.zeros((0, 3), np.int32), logodds=np.zeros(0, np.float32))
    octomap_io.write_bt(sm, tmp_path / "e.bt")
    assert len(SiteMap.load(tmp_path / "e.bt").keys) == 0


def test_truncated_bt_is_a_map_error(geb: Path, tmp_path: Path) -> None:
    raw = geb.read_bytes()
    cut = tmp_path / "cut.bt"
    cut.write_bytes(raw[: len(raw) // 2])
    with pytest.raises(MapError, match="truncated"):
        SiteMap.load(cut)
    head = tmp_path / "head.bt"
    head.write_bytes(raw[:100])
    with pytest.raises(MapError, match="truncated: its header"):
        SiteMap.load(head)


def test_not_an_octomap(tmp_path: Path) -> None:
    bad = tmp_path / "x.bt"
    bad.write_bytes(b"hello\nworld\n")
    with pytest.raises(MapError, match="not an OctoMap file"):
        octomap_io.read_tree(bad)
    with pytest.raises(MapError, match="does not exist"):
        octomap_io.read_tree(tmp_path / "none.bt")


def test_cli_truncated_bt_one_line_no_output(geb: Path, tmp_path: Path) -> None:
    cut = tmp_path / "cut.bt"
    cut.write_bytes(geb.read_bytes()[:50000])
    for args in (
        ["export-map", str(cut), "-o", str(tmp_path / "o.ply")],
        ["segment", str(cut), "--box", "0,0,0:1,1,1", "-o", str(tmp_path / "o.gmap")],
    ):
        r = run_gatsbi(args)
        assert r.returncode == 1, r.stderr
        assert (
            r.stderr.count("\n") == 1 and r.stderr.startswith("error: ") and "truncated" in r.stderr
        )
        assert "Traceback" not in r.stderr
    assert sorted(p.name for p in tmp_path.iterdir()) == ["cut.bt"]


def test_color_and_stamped_ot_trees(tmp_path: Path) -> None:
    """octomap_server's ColorOcTree (3 RGB bytes per node) and OcTreeStamped (4 stamp bytes)."""
    sm = small_map(0.5)
    raw = octomap_io.ot_bytes(sm)
    head, body = raw[: raw.index(b"\ndata\n") + 6], raw[raw.index(b"\ndata\n") + 6 :]
    rec = np.frombuffer(body, dtype=[("v", "<f4"), ("m", "u1")])
    for tree_id, extra in (("ColorOcTree", 3), ("OcTreeStamped", 4)):
        out = np.zeros(len(rec), dtype=[("v", "<f4"), ("x", "u1", (extra,)), ("m", "u1")])
        out["v"], out["m"], out["x"] = rec["v"], rec["m"], 7
        p = tmp_path / f"{tree_id}.ot"
        p.write_bytes(head.replace(b"id OcTree", f"id {tree_id}".encode()) + out.tobytes())
        back = SiteMap.load(p)
        assert_same_voxels((back.keys, back.logodds), (sm.keys, sm.logodds), exact=True)
    bad = tmp_path / "odd.ot"
    bad.write_bytes(head.replace(b"id OcTree", b"id CountingOcTree") + body)
    with pytest.raises(MapError, match="CountingOcTree"):
        SiteMap.load(bad)


@pytest.mark.parametrize("kind", ["bt", "ot"])
def test_compiled_parser_agrees_with_python(geb: Path, tmp_path: Path, kind: str) -> None:
    """Large files go through the numba parser: same leaves as the pure-Python walk; same errors."""
    src = geb
    if kind == "ot":
        src = tmp_path / "geb.ot"
        octomap_io.write_ot(SiteMap.load(geb), src)
    slow = octomap_io.read_tree(src, compiled_above=1 << 40)
    fast = octomap_io.read_tree(src, compiled_above=0)
    assert fast.leaf_counts() == slow.leaf_counts() and fast.leaf_counts()["nodes"] == 532566
    a, b = slow.expand(), fast.expand()
    assert np.array_equal(a[0], b[0]) and np.array_equal(a[1], b[1])
    cut = tmp_path / f"cut.{kind}"
    raw = src.read_bytes()
    cut.write_bytes(raw[: len(raw) * 2 // 3])
    with pytest.raises(MapError, match="truncated"):
        octomap_io.read_tree(cut, compiled_above=0)


@pytest.mark.parametrize("kind", ["bt", "ot"])
def test_c_parser_matches_numba_on_damaged_bodies(geb: Path, tmp_path: Path, kind: str) -> None:
    """The grid's C parsers and their numba twins (``_io_kernels``): the same status, leaves,
    inner-node count and arrays on the real file, cut short at many points and with bytes
    flipped at random (truncations, voxel-level children, more leaves than the header's size)."""
    from gatsbi_cli.grid import _io_kernels
    from gatsbi_cli.grid._cgrid import parse_bt, parse_ot

    src = geb
    if kind == "ot":
        src = tmp_path / "geb.ot"
        octomap_io.write_ot(SiteMap.load(geb), src)
    raw = src.read_bytes()
    _k, _t, _r, size, pos = octomap_io._read_header(raw, src)
    body = np.frombuffer(raw[pos:], dtype=np.uint8)
    rng = np.random.default_rng(8)
    bodies = [body] + [body[: int(n)] for n in rng.integers(0, len(body), 6)]
    for _ in range(6):
        b = body.copy()
        b[rng.integers(0, len(b), 40)] = rng.integers(0, 256, 40)
        bodies.append(b)
    statuses = set()
    for b in bodies:
        for cap in (size, size // 3):
            got = []
            for fn in (
                (parse_bt, _io_kernels.parse_bt)
                if kind == "bt"
                else (parse_ot, _io_kernels.parse_ot)
            ):
                keys = np.zeros((cap, 3), dtype=np.int64)
                depth = np.zeros(cap, dtype=np.int8)
                vals = np.zeros(cap, dtype=np.int8 if kind == "bt" else np.float32)
                args = (b, keys, depth, vals) if kind == "bt" else (b, 0, keys, depth, vals)
                got.append((tuple(int(x) for x in fn(*args)), keys, depth, vals))
            (sa, *arr_a), (sb, *arr_b) = got
            assert sa == sb
            assert all(np.array_equal(x, y) for x, y in zip(arr_a, arr_b, strict=True))
            statuses.add(sa[0])
    assert {0, -1, -3} <= statuses


def test_c_parser_refuses_bad_arrays() -> None:
    from gatsbi_cli.grid._cgrid import parse_bt

    keys = np.zeros((4, 3), dtype=np.int64)
    with pytest.raises(TypeError, match="element type"):
        parse_bt(np.zeros(4, np.uint8), keys, np.zeros(4, np.int16), np.zeros(4, np.int8))
    with pytest.raises(ValueError, match="same length"):
        parse_bt(np.zeros(4, np.uint8), keys, np.zeros(3, np.int8), np.zeros(4, np.int8))

"""The grid's C kernels (``grid._cgrid``) against its numba kernels: the same maps, bit for bit.

The C extension is built by the README's install; the numba kernels are its fallback, chosen
here with ``GATSBI_GRID_KERNELS=numba`` in a child process.
"""

from __future__ import annotations

import hashlib
import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from tests.conftest import ROOT, SAMPLE_DATA

#: Child: the same seeded scans into a grid; prints the SHA-256 of its voxels and its counts.
CHILD = r"""
import hashlib, json, sys
import numpy as np
from gatsbi_cli.grid.occupancy import OccupancyGrid, kernel_backend
from tests.grid.helpers import random_scans, scene_scans

out = {"backend": kernel_backend()}
for threads in (1, 2):
    for res, reach, max_range, min_range in ((0.2, 9.0, 8.0, 0.0), (0.5, 30.0, None, 0.7)):
        g = OccupancyGrid(res, max_range=max_range, min_range=min_range, threads=threads,
                          initial_blocks=1)
        for pts, o in random_scans(11, 6, 3000, reach, res) + scene_scans(5, res)[:4]:
            g.insert_scan(pts, o)
        # rays that returned nothing, cleared for 6 m in the last scan
        g.clear_rays(pts[:500] * 3.0, o, 6.0)
        k, v = g.to_arrays()
        probe = np.concatenate([k[::97], k[:50] + 1000]).astype(np.int64)
        h = hashlib.sha256(k.tobytes() + v.tobytes() + g.logodds_at_keys(probe).tobytes())
        out[f"{threads}/{res}"] = [h.hexdigest(), g.counts.tolist(), len(v)]
print(json.dumps(out))
"""


def _child(grid: str) -> dict:
    env = dict(os.environ, GATSBI_GRID_KERNELS=grid)
    r = subprocess.run(
        [sys.executable, "-c", CHILD], capture_output=True, text=True, cwd=ROOT, env=env,
        timeout=600,
    )  # fmt: skip
    assert r.returncode == 0, r.stderr
    return json.loads(r.stdout.splitlines()[-1])


def test_the_install_built_the_c_kernels() -> None:
    from gatsbi_cli.grid.occupancy import kernel_backend

    assert kernel_backend() == "c", "the README's install should build gatsbi_cli.grid._cgrid"


def test_c_and_numba_kernels_give_the_same_maps() -> None:
    """Growth from one block, two threads, min and max range, cleared rays, look-ups: the same
    voxels, log-odds and counts from both kernels."""
    c, nb = _child("c"), _child("numba")
    assert c.pop("backend") == "c" and nb.pop("backend") == "numba"
    assert c == nb
    assert c["1/0.2"] == c["2/0.2"] and c["1/0.5"] == c["2/0.5"]  # threads change nothing
    assert all(n > 20000 for _, _, n in c.values())


def test_gmap_of_a_sample_log_is_byte_identical(tmp_path: Path) -> None:
    """``gatsbi map`` on a committed log writes the same ``.gmap`` with either kernel."""
    log = Path(SAMPLE_DATA) / "box_girder.mcap"
    if not log.is_file():
        pytest.skip("sample_data/box_girder.mcap is missing")
    digests = []
    for grid in ("c", "numba"):
        out = tmp_path / f"{grid}.gmap"
        r = subprocess.run(
            [sys.executable, "-m", "gatsbi_cli", "map", str(log), "--res", "0.5", "-o", str(out)],
            capture_output=True, text=True, cwd=ROOT, timeout=300,
            env=dict(os.environ, GATSBI_GRID_KERNELS=grid),
        )  # fmt: skip
        assert r.returncode == 0, r.stderr
        digests.append(hashlib.sha256(out.read_bytes()).hexdigest())
    assert digests[0] == digests[1]


def test_map_command_loads_no_numba(tmp_path: Path) -> None:
    """With the C kernels, ``gatsbi map`` never imports numba (its import and first dispatch
    cost about a second, more than the mapping itself)."""
    log = Path(SAMPLE_DATA) / "box_girder.mcap"
    if not log.is_file():
        pytest.skip("sample_data/box_girder.mcap is missing")
    code = (
        "import sys\nfrom gatsbi_cli.cli.main import main\n"
        "try:\n    main(sys.argv[1:])\nexcept SystemExit as e:\n    assert not e.code, e.code\n"
        "print('numba' in sys.modules, 'scipy' in sys.modules)\n"
    )
    args = ["map", str(log), "--res", "0.5", "-o", str(tmp_path / "m.gmap")]
    r = subprocess.run(
        [sys.executable, "-c", code, *args], capture_output=True, text=True, cwd=ROOT, timeout=300
    )
    assert r.returncode == 0, r.stderr
    assert r.stdout.split()[-2:] == ["False", "False"]


def test_c_kernels_refuse_wrong_arrays() -> None:
    """A wrong dtype or shape is a TypeError/ValueError, never a read past an array."""
    from gatsbi_cli.grid import _cgrid

    keys = np.zeros((4, 3), dtype=np.int64)
    htab = np.full(16, -1, dtype=np.int32)
    bkeys = np.zeros(2, dtype=np.int64)
    lo = np.zeros((2, 4096), dtype=np.float32)
    out = np.zeros(4, dtype=np.float32)
    _cgrid.lookup(keys, htab, bkeys, lo, out)
    assert np.isnan(out).all()
    with pytest.raises(TypeError, match="keys has the wrong element type"):
        _cgrid.lookup(keys.astype(np.float64), htab, bkeys, lo, out)
    with pytest.raises(ValueError, match="lo has the wrong shape"):
        _cgrid.lookup(keys, htab, bkeys, np.zeros((2, 100), dtype=np.float32), out)
    with pytest.raises(ValueError, match="inconsistent"):
        _cgrid.lookup(keys, htab, bkeys, lo, np.zeros(3, dtype=np.float32))
    with pytest.raises(TypeError, match="C-contiguous"):
        _cgrid.lookup(np.zeros((3, 4), dtype=np.int64)[:, :3], htab, bkeys, lo, out[:3])


def test_integrate_scan_refuses_a_bad_resume_state() -> None:
    """A resume index past the points (or a negative one) is a ValueError, not a read outside
    the points."""
    from gatsbi_cli.grid import _cgrid
    from gatsbi_cli.grid.occupancy import _Store

    st = _Store(4)
    pts = np.zeros((2, 3), dtype=np.float32) + 1.0
    o = np.zeros(3, dtype=np.float32)
    for bad in ([0, 3, 0], [0, -1, 0], [5, 0, 0]):
        st.resume[:] = bad
        with pytest.raises(ValueError, match="resume is out of range"):
            _cgrid.integrate_scan(
                pts, o, 0.5, -1.0, 0.0, 0.85, -0.4, -2.0, 3.5, 1, -1, st.resume, st.htab,
                st.bkeys, st.lo, st.bits, st.tags, st.nb, st.counts,
            )  # fmt: skip
    st.resume[:] = 0
    assert _cgrid.integrate_scan(
        pts, o, 0.5, -1.0, 0.0, 0.85, -0.4, -2.0, 3.5, 1, -1, st.resume, st.htab,
        st.bkeys, st.lo, st.bits, st.tags, st.nb, st.counts,
    ) == _cgrid.DONE  # fmt: skip
    assert st.counts[0] == 2 and st.nb[0] >= 1


def test_c_kernels_refuse_arguments_that_would_overflow() -> None:
    """Arguments found by an AddressSanitizer run to crash the kernels (an empty hash table, a
    negative resolution, an .ot record size near 2**63) are errors now."""
    from gatsbi_cli.grid import _cgrid
    from gatsbi_cli.grid.occupancy import _Store

    keys = np.zeros((4, 3), dtype=np.int64)
    lo = np.zeros((2, 4096), dtype=np.float32)
    with pytest.raises(ValueError, match="inconsistent"):
        _cgrid.lookup(
            keys, np.zeros(0, np.int32), np.zeros(2, np.int64), lo, np.zeros(4, np.float32)
        )
    # a table naming blocks the arrays do not hold: unknown, not a read past bkeys
    out = np.zeros(4, np.float32)
    _cgrid.lookup(keys + 32768, np.full(16, 5, np.int32), np.zeros(2, np.int64), lo, out)
    assert np.isnan(out).all()
    st = _Store(4)
    pts = np.ones((2, 3), dtype=np.float32)
    for res in (-0.5, 0.0, float("nan"), 1e-320):
        with pytest.raises(ValueError, match="res must be > 0"):
            _cgrid.integrate_scan(
                pts, np.zeros(3, np.float32), res, -1.0, 0.0, 0.85, -0.4, -2.0, 3.5, 1, -1,
                st.resume, st.htab, st.bkeys, st.lo, st.bits, st.tags, st.nb, st.counts,
            )  # fmt: skip
    leaves = np.zeros((1, 3), np.int64), np.zeros(1, np.int8), np.zeros(1, np.float32)
    for extra in (2**63 - 5, 2**21):
        with pytest.raises(ValueError, match="extra must be between"):
            _cgrid.parse_ot(b"\0" * 16, extra, *leaves)


def test_c_kernels_refuse_a_corrupt_hash_table() -> None:
    """A table that names a block beyond the store's count, or one with no empty slot, is a
    ValueError from integrate_scan (not a read past the block arrays, not an endless probe);
    lookup gives unknown for a full table; rehash refuses a table that is not empty."""
    from gatsbi_cli.grid import _cgrid
    from gatsbi_cli.grid.occupancy import _Store

    pts = np.array([[3.0, 0.2, 0.1], [0.3, 2.9, 0.4]], dtype=np.float32)
    o = np.zeros(3, dtype=np.float32)

    def run(st: _Store) -> int:
        st.resume[:] = 0
        return int(
            _cgrid.integrate_scan(
                pts, o, 0.5, -1.0, 0.0, 0.85, -0.4, -2.0, 3.5, 1, -1, st.resume, st.htab,
                st.bkeys, st.lo, st.bits, st.tags, st.nb, st.counts,
            )
        )  # fmt: skip

    st = _Store(8)
    st.htab[:] = 0  # names block 0, and the store has none
    with pytest.raises(ValueError, match="beyond nb or has no empty slot"):
        run(st)
    st = _Store(8)
    st.nb[0] = 1
    st.bkeys[0] = 12345  # no point's block
    st.tags[0] = -1
    st.htab[:] = 0  # every slot names block 0: no empty one
    with pytest.raises(ValueError, match="beyond nb or has no empty slot"):
        run(st)
    out = np.zeros(2, dtype=np.float32)
    keys = np.array([[32768, 32768, 32768], [32800, 32768, 32768]], dtype=np.int64)
    _cgrid.lookup(keys, st.htab, st.bkeys, st.lo, out)
    assert np.isnan(out).all()
    with pytest.raises(ValueError, match="must be empty"):
        _cgrid.rehash(st.htab, st.bkeys, 1)
    st = _Store(8)  # a consistent store: the same scan goes in
    assert run(st) == _cgrid.DONE and st.counts[0] == 2
    htab = np.full(len(st.htab), -1, dtype=np.int32)
    _cgrid.rehash(htab, st.bkeys, st.n_blocks)
    assert sorted(htab[htab >= 0].tolist()) == list(range(st.n_blocks))


@pytest.mark.parametrize("kernels", ["c", "numba"])
def test_far_points_do_not_grow_the_grid(kernels: str) -> None:
    """Points far outside the tree's keys (1e7 m, 1e30 m: a corrupt return) with no max range
    leave the map as the scan without them makes it, and the store small: it used to reserve
    room for the blocks between the origin and the point (20 GB for 1e7 m), and 1e30 m was
    undefined behaviour in the key."""
    code = (
        "import json, numpy as np\n"
        "from gatsbi_cli.grid.occupancy import OccupancyGrid, kernel_backend\n"
        "rng = np.random.default_rng(3)\n"
        "near = rng.uniform(-20, 20, (2000, 3))\n"
        "far = np.array([[1e7, 0, 0], [0, -1e7, 5], [1e30, 1, 1], [-3e38, 0, 0]])\n"
        "out = {'backend': kernel_backend()}\n"
        "for name, pts in (('near', near), ('both', np.concatenate([near[:1000], far, near[1000:]]))):\n"
        "    g = OccupancyGrid(0.5, max_range=None, initial_blocks=1)\n"
        "    g.insert_scan(pts, np.zeros(3))\n"
        "    k, v = g.to_arrays()\n"
        "    out[name] = [k.tolist(), v.tolist(), int(g.nbytes)]\n"
        "print(json.dumps(out))\n"
    )
    env = dict(os.environ, GATSBI_GRID_KERNELS=kernels)
    r = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, cwd=ROOT, env=env, timeout=600
    )
    assert r.returncode == 0, r.stderr
    out = json.loads(r.stdout.splitlines()[-1])
    assert out["backend"] == kernels
    assert out["both"][:2] == out["near"][:2]
    assert out["both"][2] < 64 * 2**20 and out["both"][2] <= 2 * out["near"][2]


def _map_with(paths: tuple[int, int], scans: list, **kw: object) -> tuple[str, list[int], int]:
    """Insert scans with the C kernel's window and SIMD switched as given; the voxels' SHA-256,
    the counts and the window's size in bytes."""
    from gatsbi_cli.grid import _cgrid
    from gatsbi_cli.grid.occupancy import OccupancyGrid

    before = _cgrid.paths()
    try:
        _cgrid.paths(*paths)
        g = OccupancyGrid(**kw)  # type: ignore[arg-type]
        for pts, o in scans:
            g.insert_scan(pts, o)
        k, v = g.to_arrays()
        win = sum(st.win.nbytes for st in g._stores)
        return hashlib.sha256(k.tobytes() + v.tobytes()).hexdigest(), g.counts.tolist(), win
    finally:
        _cgrid.paths(before[0], before[1])


@pytest.mark.parametrize(
    "res,max_range,min_range,threads",
    [(0.5, 12.0, 0.0, 1), (0.2, 7.3, 0.4, 1), (0.37, 9.0, 0.0, 2), (0.1, 3.0, 0.0, 1)],
)
def test_the_scan_window_gives_the_maps_of_the_block_by_block_rays(
    res: float, max_range: float, min_range: float, threads: int
) -> None:
    """The C kernel's scan window (a dense bitmap around the origin, rays traced eight at a
    time with AVX2 or one at a time without) marks exactly the voxels ray() marks block by
    block: the same voxels, log-odds and counts, from one block of room up (so the store grows
    in the middle of moving the window into blocks), for points at, beyond and inside the max
    range, on voxel corners, along an axis and in the origin voxel."""
    from gatsbi_cli.grid import _cgrid
    from tests.grid.helpers import random_scans

    scans = random_scans(3, 5, 2500, max_range * 1.4, res)
    # origins on voxel boundaries and points exactly at the max range
    o = np.array([1.0, -2.0, 0.5]) * res
    d = np.random.default_rng(4).normal(size=(800, 3))
    scans.append((o + max_range * d / np.linalg.norm(d, axis=1)[:, None], o))
    kw = dict(res=res, max_range=max_range, min_range=min_range, threads=threads, initial_blocks=1)
    blocks = _map_with((0, 1), scans, **kw)
    assert blocks[2] == 0  # no window on that path
    scalar = _map_with((1, 0), scans, **kw)
    assert scalar[2] > 0 and scalar[:2] == blocks[:2]
    if not _cgrid.paths()[2]:
        pytest.skip("this CPU has no AVX2: the vector path is not built into its use")
    assert _map_with((1, 1), scans, **kw)[:2] == blocks[:2]


def test_the_scan_window_is_bounded() -> None:
    """A window larger than 32 MiB (0.05 m at 100 m: 64 GB of voxels) is never allocated: those
    scans go block by block; at 0.5 m / 40 m the window and its ray pool take about 1.0 MB."""
    from tests.grid.helpers import random_scans

    scans = random_scans(5, 2, 400, 30.0, 0.05)
    big = _map_with((1, 1), scans, res=0.05, max_range=100.0)
    assert big[2] == 0
    assert big[:2] == _map_with((0, 1), scans, res=0.05, max_range=100.0)[:2]
    small = _map_with((1, 1), scans, res=0.5, max_range=40.0)
    assert 0 < small[2] < 2_000_000
    # no max range (OctoMap's -1): block by block
    assert _map_with((1, 1), scans, res=0.5)[2] == 0
    from gatsbi_cli.grid import _cgrid
    from gatsbi_cli.grid.occupancy import kernel_paths

    simd = ", AVX2" if _cgrid.paths()[2] else ", no AVX2"
    assert kernel_paths() == "c, scan window" + simd


def test_the_scan_window_starts_clean_after_an_unfinished_scan() -> None:
    """A window left with marks by a scan that did not finish (an error, an interrupt between
    two calls) is cleared before the next scan traces into it: no stale voxel is freed."""
    from gatsbi_cli.grid import _cgrid
    from gatsbi_cli.grid.occupancy import OccupancyGrid
    from tests.grid.helpers import random_scans

    scans = random_scans(6, 3, 1500, 10.0, 0.5)
    clean = OccupancyGrid(0.5, max_range=8.0)
    dirty = OccupancyGrid(0.5, max_range=8.0)
    before = _cgrid.paths()
    try:
        _cgrid.paths(1, 1)
        for i, (pts, o) in enumerate(scans):
            clean.insert_scan(pts, o)
            dirty.insert_scan(pts, o)
            if i == 0:
                w = dirty._stores[0].win
                w[0] = 1  # the "unfinished" flag
                w[-len(w) // 2 :] = np.uint64(0xFFFF_FFFF_FFFF_FFFF)  # stale marks
                # the next call's window is smaller (a 2 m reach): it must clear them all,
                # not only its own part, or the next scan's larger window finds them
                for g in (clean, dirty):
                    g.clear_rays(pts[:200] * 3.0, o, 2.0)
    finally:
        _cgrid.paths(before[0], before[1])
    ka, va = clean.to_arrays()
    kb, vb = dirty.to_arrays()
    assert np.array_equal(ka, kb) and np.array_equal(va, vb)

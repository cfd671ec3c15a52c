"""The surface model's C kernels (``inspect._csurface``, called through ``inspect._surface_c``)
against their numba twins (``inspect._surface_kernels``): the same results, bit for bit.

Seeded random scenes (walls with holes, unknown voxels, faces with centres on the half-voxel grid
and off it, points on voxel corners, edges and faces, so lines of sight graze edges and corners),
the empty cases, a scene mapped from ``sample_data/box_girder.mcap`` (the kernels on its surface,
and ``gatsbi plan`` writing the same files with either), threads, and the argument checks. The C
extension is built by the README's install.
"""

from __future__ import annotations

import importlib
import json
from pathlib import Path
from types import ModuleType

import numpy as np
import pytest

from gatsbi_cli.inspect import _surface_kernels as K
from gatsbi_cli.inspect._surface_kernels import NORMALS, SightFaces
from tests.conftest import SAMPLE_DATA, run_cli


def test_the_install_built_the_surface_kernels() -> None:
    ext = importlib.import_module("gatsbi_cli.inspect._csurface")
    assert ext.GRACE == K.GRACE


@pytest.fixture(scope="module")
def C() -> ModuleType:
    from gatsbi_cli.inspect import _surface_c

    _surface_c._ext()  # the README's install builds it (an ImportError here if not)
    return _surface_c


def same(a: tuple[np.ndarray, ...], b: tuple[np.ndarray, ...]) -> None:
    assert len(a) == len(b)
    for x, y in zip(a, b, strict=True):
        assert x.dtype == y.dtype and x.shape == y.shape
        assert np.array_equal(x, y)
        assert x.tobytes() == y.tobytes()  # the float bits too (signed zeros)


# -- random scenes -------------------------------------------------------------------------------


def bucket(fc: np.ndarray, shape: tuple[int, ...], size: float) -> tuple[np.ndarray, ...]:
    """Surface.bucket's cells."""
    cells = np.floor(fc / size).astype(np.int64)
    cshape = np.maximum(np.ceil(np.asarray(shape) / size).astype(np.int64) + 1, 1)
    cells = np.clip(cells, 0, cshape - 1)
    lin = (cells[:, 0] * cshape[1] + cells[:, 1]) * cshape[2] + cells[:, 2]
    order = np.argsort(lin, kind="stable").astype(np.int64)
    ptr = np.searchsorted(lin[order], np.arange(int(np.prod(cshape)) + 1)).astype(np.int64)
    return ptr, order, cshape


def scene(seed: int, n_faces: int = 300, shape: tuple[int, int, int] | None = None) -> dict:
    """A passable grid (0 blocking, 1 unknown, 2 free) with a holed wall and a slab, faces of
    blocking voxels (a fifth of them moved off the half-voxel grid, some by half voxels along
    it), normals near the face axes (some exactly on them), spot_ok."""
    rng = np.random.default_rng(seed)
    if shape is None:
        shape = tuple(int(v) for v in rng.integers(10, 19, 3))
    nx, ny, nz = shape
    r = rng.random(shape)
    passable = np.full(shape, 2, dtype=np.int8)
    passable[r < 0.06] = 0
    passable[(r >= 0.06) & (r < 0.14)] = 1
    x = int(rng.integers(2, nx - 2))
    wall = np.where(rng.random((ny, nz)) < 0.35, 2, 0).astype(np.int8)
    passable[x] = wall
    z = int(rng.integers(1, nz - 1))
    passable[:, :, z] = np.where(rng.random((nx, ny)) < 0.2, 1, 0)
    occ = np.argwhere(passable == 0)
    vox = occ[rng.integers(0, len(occ), n_faces)] if n_faces else np.zeros((0, 3), np.int64)
    fdir = rng.integers(0, 6, n_faces).astype(np.int64)
    fc = vox + 0.5 + 0.5 * NORMALS[fdir]
    off = rng.random(n_faces) < 0.2
    fc[off] += rng.normal(0.0, 0.3, (int(off.sum()), 3))
    half = ~off & (rng.random(n_faces) < 0.2)  # on voxel edges and corners, still half-integers
    fc[half] += 0.5 * rng.integers(-1, 2, (int(half.sum()), 3))
    fc = np.ascontiguousarray(fc, dtype=np.float64)
    nrm = NORMALS[fdir] + rng.normal(0.0, 0.35, (n_faces, 3))
    axis = rng.random(n_faces) < 0.3
    nrm[axis] = NORMALS[fdir[axis]]
    nrm = np.ascontiguousarray(nrm / np.linalg.norm(nrm, axis=1)[:, None])
    spot_ok = np.ascontiguousarray((passable == 2) & (rng.random(shape) < 0.7))
    return dict(passable=passable, fc=fc, fdir=fdir, nrm=nrm, spot_ok=spot_ok, rng=rng)


def points(rng: np.random.Generator, shape: tuple[int, ...], n: int) -> np.ndarray:
    """Points in (and a little around) the box: a quarter on voxel corners, a quarter on edges
    or faces (half-integers), the rest anywhere."""
    hi = np.asarray(shape, dtype=np.float64)
    p = rng.uniform(-1.0, 1.0, (n, 3)) + rng.uniform(0, 1, (n, 3)) * hi
    q = n // 4
    p[:q] = np.round(p[:q])
    p[q : 2 * q] = np.round(p[q : 2 * q] * 2.0) / 2.0
    return np.ascontiguousarray(p)


def sight(s: dict, size: float) -> SightFaces:
    ptr, order, cshape = bucket(s["fc"], s["passable"].shape, size)
    return SightFaces(s["passable"], s["fc"], s["fdir"], s["nrm"], ptr, order, cshape, size)


def offsets(r: float, seed: int) -> np.ndarray:
    from gatsbi_cli.inspect.surface import sphere_offsets

    return sphere_offsets(r, seed)


def test_segment_clear_on_edges_and_corners(C: ModuleType) -> None:
    """Segments between lattice points (integer and half-integer coordinates: through voxel
    edges and corners, along faces) and random points: the same answer."""
    for seed in range(4):
        s = scene(seed, n_faces=1)
        rng, passable = s["rng"], s["passable"]
        a = points(rng, passable.shape, 1500)
        b = points(rng, passable.shape, 1500)
        b[:300] = a[:300] + rng.integers(-4, 5, (300, 3))  # short, axis-aligned or diagonal
        b[300:320] = a[300:320]  # zero length
        got = [C.segment_clear(passable, *a[i], *b[i]) for i in range(len(a))]
        want = [bool(K.segment_clear(passable, *a[i], *b[i])) for i in range(len(a))]
        assert got == want
        assert 50 < sum(got) < len(got) - 50  # both outcomes are exercised


@pytest.mark.parametrize("seed", range(5))
def test_visibility_on_random_scenes(C: ModuleType, seed: int) -> None:
    s = scene(seed)
    rng = s["rng"]
    lims = [(0.0, 5.0, 0.3), (1.5, 6.5, 0.5), (2.0, 30.0, -1.0), (1.0, 4.5, 1.0), (3.0, 7.0, 0.0)]
    near, far, cos_max = lims[seed]
    # and points straight out of faces at the ends of the band (the tests at their limits)
    f = rng.integers(0, len(s["fdir"]), 60)
    ends = np.where(np.arange(60)[:, None] % 2 == 0, near, min(far, 8.0))
    pos = np.vstack(
        [points(rng, s["passable"].shape, 160), s["fc"][f] + ends * NORMALS[s["fdir"][f]]]
    )
    for size in (4.0, 7.5):
        sf = sight(s, size)
        n_seen, on_edge = 0, 0
        for p in pos:
            got = C.visible_from(sf, p, near, far, cos_max)
            same(got, K.visible_from(sf, p, near, far, cos_max))
            n_seen += len(got[0])
            v = p - s["fc"][got[0]]
            d = np.sqrt(v[:, 0] * v[:, 0] + v[:, 1] * v[:, 1] + v[:, 2] * v[:, 2])
            on_edge += int(np.sum((d == near) | (d == far)))
        assert n_seen > 5
        assert on_edge > 0 or seed == 2  # faces exactly at the ends of the band
        want = K.visibility_lists(sf, pos, near, far, cos_max)
        for threads in (1, 2, 3):
            same(C.visibility_lists(sf, pos, near, far, cos_max, threads=threads), want)
        same(C.visibility_lists(sf, pos, near, far, cos_max), want)


@pytest.mark.parametrize("seed", range(5))
def test_find_spots_on_random_scenes(C: ModuleType, seed: int) -> None:
    s = scene(seed)
    rng = s["rng"]
    n = len(s["fdir"])
    todo = np.concatenate([np.arange(n), rng.integers(0, n, 50)]).astype(np.int64)
    rng.shuffle(todo)
    args = (s["passable"], s["spot_ok"], s["fc"], s["fdir"], s["nrm"], todo)
    lims = [
        (1.5, 5.5, 0.5, -1.1, 1.1),
        (2.0, 6.5, 0.0, -1.0, 0.5),
        (0.0, 4.5, -1.0, -0.3, 0.3),
        (1.0, 5.0, 1.0, -1.0, 1.0),  # straight on only: the incidence test at its limit
        (0.5, 3.5, 0.8, 0.0, 1.0),
    ]
    near, far, cos_max, sin_lo, sin_hi = lims[seed]
    offs = offsets(far, seed)
    for max_sight in (1, 3, 20000):
        rest = (offs, near, far, cos_max, sin_lo, sin_hi, max_sight)
        want = K.find_spots(*args, *rest)
        assert 0 < want[0].sum() < len(todo)
        for threads in (1, 2, 5):
            same(C.find_spots(*args, *rest, threads=threads), want)
        # an offset beyond 1e12 voxels: no shared tables (see _csurface.c), every face alone
        far_off = np.ascontiguousarray(np.vstack([offs, [[2**41, 0, 0]]]))
        rest = (far_off, near, far, cos_max, sin_lo, sin_hi, max_sight)
        same(C.find_spots(*args, *rest, threads=2), want)
    # offsets in another order, and some beyond the box
    offs2 = np.ascontiguousarray(np.concatenate([offs[::-1], offs[:40] * 5]))
    rest = (offs2, near, far, cos_max, sin_lo, sin_hi, 50)
    same(C.find_spots(*args, *rest), K.find_spots(*args, *rest))


@pytest.mark.parametrize("seed", range(4))
def test_free_candidates_on_random_scenes(C: ModuleType, seed: int) -> None:
    s = scene(seed, n_faces=0)
    rng = s["rng"]
    free = np.ascontiguousarray(s["passable"] == 2)
    res = [0.5, 0.25, 1.0, 0.3][seed]
    origin = np.array([-7.0, 3.0, -2.0]) + seed
    shape = np.asarray(free.shape)
    n = 150
    pts = (origin + rng.uniform(0, 1, (n, 3)) * shape) * res
    pts[: n // 3] = np.round(pts[: n // 3] / res) * res  # on voxel corners
    pts[n // 3 : n // 2] = (np.round(pts[n // 3 : n // 2] / res * 2.0) / 2.0) * res
    nrm = rng.normal(size=(n, 3))
    nrm /= np.linalg.norm(nrm, axis=1)[:, None]
    near, far, cos_max = 0.5, 6.0 * res, [0.5, 0.0, -1.0, 0.9][seed]
    offs = offsets(6.0, seed)
    cursor = np.zeros(n, dtype=np.int64)
    cursor[::7] = rng.integers(0, len(offs) + 1, len(cursor[::7]))
    for kmax in (1, 8, 100000):  # 100000: more than the C side's first buffer
        args = (free, origin, res, pts, nrm, offs, cursor, near, far, cos_max, kmax)
        want = K.free_candidates(*args)
        same(C.free_candidates(*args), want)
        assert len(want[0]) > 0
        cursor = want[2]


def test_empty_inputs(C: ModuleType) -> None:
    s = scene(7)
    sf = sight(s, 4.0)
    none = np.zeros((0, 3))
    same(C.visibility_lists(sf, none, 0.0, 5.0, 0.5), K.visibility_lists(sf, none, 0.0, 5.0, 0.5))
    args = (s["passable"], s["spot_ok"], s["fc"], s["fdir"], s["nrm"])
    rest = (offsets(4.0, 0), 0.0, 4.0, 0.5, -1.0, 1.0, 100)
    empty = np.zeros(0, dtype=np.int64)
    same(C.find_spots(*args, empty, *rest), K.find_spots(*args, empty, *rest))
    todo = np.arange(len(s["fdir"]), dtype=np.int64)
    no_offs = np.zeros((0, 3), dtype=np.int64)
    r2 = (no_offs, *rest[1:])
    same(C.find_spots(*args, todo, *r2), K.find_spots(*args, todo, *r2))
    # no faces at all
    s0 = scene(7, n_faces=0)
    sf0 = sight(s0, 4.0)
    pos = points(s0["rng"], s0["passable"].shape, 10)
    same(C.visible_from(sf0, pos[0], 0.0, 5.0, 0.5), K.visible_from(sf0, pos[0], 0.0, 5.0, 0.5))
    same(C.visibility_lists(sf0, pos, 0.0, 5.0, 0.5), K.visibility_lists(sf0, pos, 0.0, 5.0, 0.5))
    args0 = (s0["passable"], s0["spot_ok"], s0["fc"], s0["fdir"], s0["nrm"], empty)
    same(C.find_spots(*args0, *rest), K.find_spots(*args0, *rest))
    # no points
    free = np.ascontiguousarray(s["passable"] == 2)
    fa = (free, np.zeros(3), 0.5, none, none, offsets(3.0, 0), empty, 0.5, 2.0, 0.5, 8)
    same(C.free_candidates(*fa), K.free_candidates(*fa))


def test_results_are_writable_arrays_of_numbas_types(C: ModuleType) -> None:
    s = scene(3)
    sf = sight(s, 4.0)
    pos = points(s["rng"], s["passable"].shape, 30)
    out = [*C.visible_from(sf, pos[0], 0.0, 8.0, 0.0), *C.visibility_lists(sf, pos, 0.0, 8.0, 0.0)]
    for a in out:
        assert a.flags.writeable and a.flags.c_contiguous and a.flags.aligned
        a[...] = 0  # a bytearray's memory: writable


def test_inputs_of_other_types_are_converted(C: ModuleType) -> None:
    """What numba would take too (a bool spot_ok as int8, float32 points, a Fortran-ordered
    grid, a view with strides): converted exactly, the same results."""
    s = scene(11)
    n = len(s["fdir"])
    todo = np.arange(n, dtype=np.int64)
    rest = (offsets(6.0, 2), 1.0, 6.0, 0.5, -1.0, 1.0, 30)
    want = K.find_spots(s["passable"], s["spot_ok"], s["fc"], s["fdir"], s["nrm"], todo, *rest)
    got = C.find_spots(
        np.asfortranarray(s["passable"]), s["spot_ok"].astype(np.int8) * 3,
        s["fc"].tolist(), s["fdir"].astype(np.int32), s["nrm"], todo[::1].astype(np.uint16),
        *rest,
    )  # fmt: skip
    same(got, want)
    free = np.ascontiguousarray(s["passable"] == 2)
    pts = np.ascontiguousarray(points(s["rng"], free.shape, 40).astype(np.float32) * 0.5)
    nrm = np.tile(np.array([0.0, 0.0, 1.0]), (40, 1))
    fa = (np.zeros(3), 0.5, pts, nrm, offsets(4.0, 0), np.zeros(40, dtype=np.int64), 0.5, 2.0)
    want = K.free_candidates(free, *fa[:2], pts.astype(np.float64), *fa[3:], 0.0, 8)
    same(C.free_candidates(free.astype(np.int8), *fa, 0.0, 8), want)


def test_bad_arguments(C: ModuleType) -> None:
    from gatsbi_cli.inspect import _csurface as X

    s = scene(5)
    p, ok, fc, fd, nr = s["passable"], s["spot_ok"], s["fc"], s["fdir"], s["nrm"]
    n = len(fd)
    todo = np.arange(n, dtype=np.int64)
    offs = offsets(3.0, 0)
    found, spot = np.zeros(n, dtype=bool), np.zeros((n, 3), dtype=np.int64)
    lim = (1.0, 3.0, 0.5, -1.0, 1.0, 10)

    def spots(*a: object, threads: int = 1) -> None:
        X.find_spots(*a, threads)

    spots(p, ok, fc, fd, nr, todo, offs, *lim, found, spot)  # the right ones
    with pytest.raises(TypeError):
        spots(p.astype(bool), ok, fc, fd, nr, todo, offs, *lim, found, spot)
    with pytest.raises(TypeError):
        spots(p, ok, fc.astype(np.float32), fd, nr, todo, offs, *lim, found, spot)
    with pytest.raises(TypeError):
        spots(p, ok, fc, fd, nr, todo.astype(np.int32), offs, *lim, found, spot)
    with pytest.raises(TypeError):  # read-only output
        ro = found.copy()
        ro.flags.writeable = False
        spots(p, ok, fc, fd, nr, todo, offs, *lim, ro, spot)
    with pytest.raises(TypeError):  # not contiguous
        spots(p[:, ::2], ok, fc, fd, nr, todo, offs, *lim, found, spot)
    with pytest.raises(ValueError):
        spots(p[0], ok, fc, fd, nr, todo, offs, *lim, found, spot)
    with pytest.raises(ValueError):
        spots(p, ok[:-1], fc, fd, nr, todo, offs, *lim, found, spot)
    with pytest.raises(ValueError):
        spots(p, ok, fc[:, :2].copy(), fd, nr, todo, offs, *lim, found, spot)
    with pytest.raises(ValueError):
        spots(p, ok, fc, fd[:-1], nr, todo, offs, *lim, found, spot)
    with pytest.raises(ValueError):
        spots(p, ok, fc, fd, nr, todo + 1, offs, *lim, found, spot)
    with pytest.raises(ValueError):
        spots(p, ok, fc, fd + 6, nr, todo, offs, *lim, found, spot)
    with pytest.raises(ValueError):
        spots(p, ok, fc, fd, nr, todo, offs, *lim, found[:-1], spot)
    with pytest.raises(ValueError):
        spots(p, ok, fc, fd, nr, todo, offs, *lim, found, spot, threads=0)
    # through the wrappers (which convert dtypes): the shapes and indices are still checked
    with pytest.raises(ValueError):
        C.find_spots(p[0], ok, fc, fd, nr, todo, offs, *lim)
    with pytest.raises(ValueError):
        C.find_spots(p, ok, fc, fd, nr, todo - 1, offs, *lim)
    sf = sight(s, 4.0)
    pos = points(s["rng"], p.shape, 5)
    with pytest.raises(ValueError):
        C.visible_from(sf, pos[0, :2], 0.0, 5.0, 0.5)
    with pytest.raises(ValueError):
        C.visibility_lists(sf, pos[:, :2], 0.0, 5.0, 0.5)
    with pytest.raises(ValueError):
        C.visibility_lists(sf._replace(cell_faces=sf.cell_faces + n), pos, 0.0, 5.0, 0.5)
    with pytest.raises(ValueError):
        C.visibility_lists(sf._replace(cell_ptr=sf.cell_ptr[:-1]), pos, 0.0, 5.0, 0.5)
    with pytest.raises(ValueError):
        C.visibility_lists(sf._replace(cell_ptr=sf.cell_ptr[::-1].copy()), pos, 0.0, 5.0, 0.5)
    with pytest.raises(ValueError):
        C.visibility_lists(sf._replace(fdir=sf.fdir - 1), pos, 0.0, 5.0, 0.5)
    with pytest.raises(TypeError):
        X.visibility_lists(*sf[:7], 4.0, pos, 0.0, 5.0, 0.5, np.zeros(6, dtype=np.int32), 1)
    free = np.ascontiguousarray(p == 2)
    fa = (np.zeros(3), 0.5, pos, pos, offs)
    cur = np.zeros(5, dtype=np.int64)
    with pytest.raises(ValueError):
        C.free_candidates(free, *fa, cur - 1, 0.5, 2.0, 0.5, 8)
    with pytest.raises(ValueError):
        C.free_candidates(free, *fa, cur[:-1], 0.5, 2.0, 0.5, 8)
    with pytest.raises(ValueError):
        C.free_candidates(free, np.zeros(2), *fa[1:], cur, 0.5, 2.0, 0.5, 8)
    with pytest.raises(TypeError):
        X.free_candidates(p, *fa, cur, 0.5, 2.0, 0.5, 8, cur.copy(), cur.copy())


def test_sight_kernels_follows_the_environment(
    C: ModuleType, monkeypatch: pytest.MonkeyPatch
) -> None:
    from gatsbi_cli.inspect._surface_c import sight_kernels

    monkeypatch.delenv("GATSBI_KERNELS", raising=False)
    assert sight_kernels() is C
    monkeypatch.setenv("GATSBI_KERNELS", "numba")
    assert sight_kernels() is K


# -- a mapped scene ------------------------------------------------------------------------------


@pytest.fixture(scope="module")
def box_girder(tmp_path_factory: pytest.TempPathFactory) -> Path:
    log = SAMPLE_DATA / "box_girder.mcap"
    if not log.is_file():
        pytest.skip("sample_data/box_girder.mcap is missing")
    d = tmp_path_factory.mktemp("csurface")
    raw, seg = d / "raw.gmap", d / "bg.gmap"
    code, _, err = run_cli(
        ["map", str(log), "--bridge-label-field", "label", "--bridge-label", "1", "-o", str(raw)]
    )
    assert code == 0, err
    code, _, err = run_cli(["segment", str(raw), "-o", str(seg)])
    assert code == 0, err
    return seg


def test_kernels_on_a_mapped_bridge(C: ModuleType, box_girder: Path) -> None:
    """The surface of the box girder mapped from its sample flight: the lattice's visibility
    lists, the spots of its faces (as ``plan`` asks for them), the truth samples' candidates (as
    ``score`` asks for them)."""
    from gatsbi_cli.inspect.candidates import dense_box
    from gatsbi_cli.inspect.cover import lattice_positions
    from gatsbi_cli.inspect.surface import bridge_surface, sphere_offsets
    from gatsbi_cli.mission.score import truth_samples
    from gatsbi_cli.sim import World
    from gatsbi_cli.sitemap import STATE_FREE, SiteMap, keys_of

    sm = SiteMap.load(box_girder)
    res, near, far, cos_max = sm.res, 2.0, 10.0, 0.5
    surf = bridge_surface(sm, far + 1.5)
    surf.bucket(far / res)
    sf = surf.sight_faces()
    assert surf.n > 5000
    lat = lattice_positions(surf.free, surf.grid.origin_key, 4).astype(np.float64) + 0.5
    lat = np.ascontiguousarray(lat[:: max(1, len(lat) // 600)])
    want = K.visibility_lists(sf, lat, near / res, far / res, cos_max)
    same(C.visibility_lists(sf, lat, near / res, far / res, cos_max), want)
    assert len(want[1]) > 10000
    for p in lat[::60]:
        a = (sf, np.ascontiguousarray(p), near / res, far / res, cos_max)
        same(C.visible_from(*a), K.visible_from(*a))
    todo = np.arange(0, surf.n, 3, dtype=np.int64)
    args = (surf.passable, surf.free, surf.center_v, surf.fdir, surf.normal, todo)
    rest = (sphere_offsets(far / res, 0), near / res, far / res, cos_max, -1.0, 0.5, 2000)
    want = K.find_spots(*args, *rest)
    assert 0.5 * len(todo) < want[0].sum() < len(todo)
    same(C.find_spots(*args, *rest), want)

    world = World.load(SAMPLE_DATA / "box_girder_truth.npz")
    pts, nrm, _ = truth_samples(world, 1.0, 0)
    pts, nrm = pts[::4], nrm[::4]
    m = int(np.ceil(far / res)) + 2
    k = keys_of(pts, res)
    dv = dense_box(sm, k.min(axis=0) - m, k.max(axis=0) + m)
    free = np.ascontiguousarray(dv.state == STATE_FREE)
    origin = dv.origin_key.astype(np.float64)
    offs = sphere_offsets(far / res, 0)
    cursor = np.zeros(len(pts), dtype=np.int64)
    for kmax in (8, 56):
        fa = (free, origin, res, pts, nrm, offs, cursor, near, far, cos_max, kmax)
        want = K.free_candidates(*fa)
        same(C.free_candidates(*fa), want)
        cursor = want[2]
    assert len(want[0]) > 1000


def test_plan_writes_the_same_files_with_either_kernel(
    C: ModuleType, box_girder: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """The GTSP instance and its JSON (but the stage timings) are the same files."""
    out = {}
    for kernels in ("c", "numba"):
        monkeypatch.setenv("GATSBI_KERNELS", kernels)
        o = tmp_path / kernels / "plan.json"
        o.parent.mkdir()
        code, _, err = run_cli(["plan", str(box_girder), "-o", str(o)])
        assert code == 0, err
        meta = json.loads(o.with_name("plan.json.json").read_text())
        meta["counts"].pop("time_s")  # the stage timings: all that may differ
        out[kernels] = (o.read_bytes(), meta)
    assert out["c"] == out["numba"]

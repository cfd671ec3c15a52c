"""The safe grid's C kernels (``motion._cmotion``) against their numba twins (``motion._edt``,
``motion._gridpath``): the same distances, codes, components, floods and A* paths, bit for bit.

The C extension is built by the README's install; the numba kernels are its fallback (and the
reference here, called directly).
"""

from __future__ import annotations

import numpy as np
import pytest
from scipy import ndimage

from gatsbi_cli.motion import kernels as K
from gatsbi_cli.motion.grid import build_safe_grid
from gatsbi_cli.motion.gridpath import GridPaths
from tests.motion.scenes import WALL, box_map
from tests.motion.test_reach import POCKET, holed_wall

C = K.c_extension("motion._cmotion")


def test_the_install_built_the_c_kernels() -> None:
    assert C is not None, "the README's install should build gatsbi_cli.motion._cmotion"
    assert K.backend() == "c"


def _masks() -> list[np.ndarray]:
    rng = np.random.default_rng(11)
    out = [
        np.zeros((4, 5, 6), dtype=bool),  # no site at all
        np.ones((3, 2, 4), dtype=bool),
        np.zeros((1, 1, 1), dtype=bool),
        np.ones((1, 1, 1), dtype=bool),
        rng.random((1, 17, 3)) < 0.1,
        rng.random((23, 1, 9)) < 0.05,
    ]
    for shape, p in (((9, 13, 7), 0.02), ((20, 11, 16), 0.005), ((31, 8, 40), 0.2)):
        out.append(rng.random(shape) < p)
    lone = np.zeros((15, 15, 15), dtype=bool)
    lone[7, 3, 11] = True
    out.append(lone)
    return out


@pytest.mark.parametrize("i", range(10))
def test_distance_transforms_match_numba_and_scipy(i: int) -> None:
    from gatsbi_cli.motion import _edt

    obst = _masks()[i]
    node_c = K.node_sq_distance(obst)
    node_n = _edt.node_sq_distance(obst)
    assert node_c.dtype == np.float32 and node_c.shape == tuple(2 * n + 1 for n in obst.shape)
    assert np.array_equal(node_c, node_n)
    vox_c = K.voxel_sq_distance(obst)
    assert np.array_equal(vox_c, _edt.voxel_sq_distance(obst))
    if obst.any():  # the exact EDT: scipy's, squared
        want = ndimage.distance_transform_edt(~obst) ** 2
        assert np.allclose(vox_c, want, rtol=1e-6, atol=0)
    else:
        assert np.all(vox_c == np.float32(1e20))
    for thr2, sure2 in ((0.0, 0.5), (3.0, 7.25), (2.0, 2.0)):
        assert np.array_equal(
            K.node_codes(node_c, thr2, sure2), _edt.node_codes(node_n, thr2, sure2)
        )


def test_distance_transform_is_the_same_on_any_number_of_threads() -> None:
    obst = np.random.default_rng(5).random((24, 30, 18)) < 0.03
    base = np.where(obst, np.float32(0.0), np.float32(1e20)).astype(np.float32)
    outs = []
    for threads in (1, 2, 3, 7):
        out = base.copy()
        C.sq_edt_inplace(out, threads)
        outs.append(out)
    assert all(np.array_equal(outs[0], o) for o in outs[1:])


def _grids():
    size = np.array([20.0, 12.0, 8.0])
    for sm, clear in (
        (box_map(walls=[WALL]), 0.5),
        (box_map(walls=holed_wall(2), shells=[(POCKET, 2)]), 0.5),
        (box_map(walls=holed_wall(4)), 1.0),
    ):
        yield GridPaths.of(build_safe_grid(sm, np.zeros(3), size, clear))


def test_graph_kernels_match_numba() -> None:
    from gatsbi_cli.motion import _gridpath

    rng = np.random.default_rng(23)
    for gp in _grids():
        nx, ny, nz = gp.grid.shape
        graph = (gp._code, gp._d2[0], gp._d2[1], gp._twice(), nx, ny, nz)
        lab_c = K.label_graph(*graph, K.OFFSETS, K.LENGTHS)
        lab_n = _gridpath.label_graph(*graph, K.OFFSETS, K.LENGTHS)
        assert lab_c.dtype == np.int32 and np.array_equal(lab_c, lab_n)
        assert lab_c.max() >= 1
        nodes = np.flatnonzero(lab_c > 0)
        n_all = nx * ny * nz
        # floods: seed sets in one component, in two, with blocked seeds, and limits that stop
        for limit in (5, 400, 10**7):
            for _ in range(6):
                sa = rng.choice(nodes, 3).astype(np.int64)
                sb = np.concatenate([rng.choice(nodes, 2), rng.integers(0, n_all, 2)]).astype(
                    np.int64
                )
                args = (*graph, sa, sb, K.OFFSETS, K.LENGTHS, limit)
                assert C.flood_meet(*args) == _gridpath.flood_meet(*args)
        # A*: one sequence of searches, each on its own state arrays per kernel
        state = {
            k: (
                np.zeros(n_all, dtype=np.float32),
                np.full(n_all, -1, dtype=np.int32),
                np.zeros(n_all, dtype=np.int32),
            )
            for k in ("c", "numba")
        }
        for sid in range(1, 15):
            src = np.unique(rng.choice(nodes, 2)).astype(np.int64)
            dst = np.unique(rng.choice(nodes, 3)).astype(np.int64)
            src_g = rng.uniform(0.0, 2.0, len(src))
            dst_g = rng.uniform(0.0, 2.0, len(dst))
            target = np.array(np.unravel_index(dst[0], (nx, ny, nz)), dtype=np.float64)
            weight = 1.0 if sid % 2 else 1.5
            max_expand = 10**8 if sid % 5 else 50
            got = {}
            for k, fn in (("c", C.astar), ("numba", _gridpath.astar)):
                g, parent, stamp = state[k]
                got[k] = fn(
                    *graph, src, src_g, dst, dst_g, target, g, parent, stamp, sid, max_expand,
                    K.OFFSETS, K.LENGTHS, weight, 40.0,
                )  # fmt: skip
            assert tuple(got["c"]) == tuple(got["numba"])
            for a, b in zip(state["c"], state["numba"], strict=True):
                assert np.array_equal(a, b)


def test_edge_test_adds_float32_square_roots_as_numba_does() -> None:
    """numba types ``math.sqrt`` of a float32 as float32: a pair of distances whose float32 and
    float64 sums straddle the requirement is joined by both kernels (the float64 sum is not)."""
    from gatsbi_cli.motion import _gridpath

    rng = np.random.default_rng(0)
    while True:
        a, b = rng.uniform(1.0, 50.0, 2).astype(np.float32)
        s32 = float(np.sqrt(a) + np.sqrt(b))
        s64 = float(np.sqrt(np.float64(a)) + np.sqrt(np.float64(b)))
        if s32 > s64:
            break
    tw = np.array([(s32 + s64) / 2.0 - 1.0, -1e9])
    d2 = np.array([a, b], dtype=np.float32)
    args = (np.ones(2, np.uint8), d2, d2, tw, 2, 1, 1, np.array([[1, 0, 0]]), np.array([1.0]))
    assert _gridpath.label_graph(*args).tolist() == [1, 1]
    assert K.label_graph(*args).tolist() == [1, 1]


def test_bad_arrays_are_refused() -> None:
    out = np.zeros((3, 3, 3), dtype=np.float64)
    with pytest.raises(TypeError, match="element type"):
        C.sq_edt_inplace(out)
    with pytest.raises(TypeError, match="C-contiguous"):
        C.sq_edt_inplace(np.zeros((6, 6, 6), dtype=np.float32)[::2])
    with pytest.raises(ValueError, match="shape"):
        C.sq_edt_inplace(np.zeros((3, 3), dtype=np.float32))
    with pytest.raises(ValueError, match="2nx"):
        C.mark_sites(np.zeros((2, 2, 2), dtype=bool), np.zeros((4, 5, 5), dtype=np.float32))
    code = np.ones(8, dtype=np.uint8)
    d2 = np.full(8, 100.0, dtype=np.float32)
    tw = np.zeros(2)
    with pytest.raises(ValueError, match="shape"):  # 8 nodes are not a 3 x 3 x 3 grid
        C.label_graph(code, d2, d2, tw, 3, 3, 3, K.OFFSETS, K.LENGTHS, np.zeros(27, np.int32))
    with pytest.raises(ValueError, match="outside the grid"):
        C.flood_meet(
            code, d2, d2, tw, 2, 2, 2, np.array([9]), np.array([0]), K.OFFSETS, K.LENGTHS, 9
        )
    with pytest.raises(TypeError, match="writable"):
        C.label_graph(code, d2, d2, tw, 2, 2, 2, K.OFFSETS, K.LENGTHS, np.zeros(8, np.int32)[:0:-1])
    # found crashing by an AddressSanitizer run: a shape whose product overflows, a node limit
    # whose queue size overflowed, more neighbour offsets than the 26 the queue was sized for
    with pytest.raises(ValueError, match="32-bit node numbers"):
        C.label_graph(
            code, d2, d2, tw, 3, 6148914691236517206, 1, K.OFFSETS, K.LENGTHS, np.zeros(8, np.int32)
        )
    seeds = np.array([0]), np.array([7])
    for limit in (2**59, 2**62, 2**63 - 1):
        assert C.flood_meet(code, d2, d2, tw, 2, 2, 2, *seeds, K.OFFSETS, K.LENGTHS, limit) == 1
    many = np.array(
        [
            (i, j, k)
            for i in (-2, -1, 0, 1, 2)
            for j in (-2, -1, 0, 1, 2)
            for k in (-2, -1, 0, 1, 2)
            if (i, j, k) != (0, 0, 0)
        ],
        dtype=np.int64,
    )
    lengths = np.linalg.norm(many, axis=1)
    big = np.ones(125, dtype=np.uint8), np.full(125, 100.0, dtype=np.float32)
    far = np.array([0]), np.array([124])
    # 124 offsets: a node queues up to 124 others. Corner (0,0,0) against corner (4,4,4): a's
    # seed is taken first and marks its 2-cube; b's seed is the second node taken, over a limit
    # of 1 (unknown), and within a limit of 3 it reaches (2,2,2), which a marked (they meet)
    for limit, want in ((1, -1), (3, 1)):
        assert C.flood_meet(big[0], big[1], big[1], tw, 5, 5, 5, *far, many, lengths, limit) == want
    with pytest.raises(ValueError, match="offset is larger"):
        C.label_graph(
            code, d2, d2, tw, 2, 2, 2, np.full((1, 3), 2**40), np.ones(1), np.zeros(8, np.int32)
        )

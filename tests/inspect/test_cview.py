"""The viewpoint search's C kernels (``inspect._cview``) against their numba twins
(``inspect._kernels``): the same dilation, visible candidates, sight-line counts and thinning,
bit for bit, on made-up scenes with occluders and unknown space, and through ``find_candidates``.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from gatsbi_cli.inspect import ViewConfig, find_candidates
from gatsbi_cli.inspect import view_kernels as V
from gatsbi_cli.sitemap import CLASS_BRIDGE, CLASS_OBSTACLE
from tests.inspect.test_view import make_map

C = V.c_extension("inspect._cview")


def test_the_install_built_the_view_kernels() -> None:
    assert C is not None, "the README's install should build gatsbi_cli.inspect._cview"


def _scenes() -> list:
    rng = np.random.default_rng(31)
    out = []
    girder = {(x, y, z): CLASS_BRIDGE for x in range(-6, 7) for y in (-1, 0, 1) for z in (0, 1)}
    out.append(make_map(girder))
    pier = dict(girder)
    pier.update({(0, y, z): CLASS_BRIDGE for y in (-1, 0, 1) for z in range(-8, 0)})
    pier.update({(3, 5, z): CLASS_OBSTACLE for z in range(-3, 4)})  # an occluding post
    out.append(make_map(pier))
    noisy = dict(girder)
    for k in rng.integers(-12, 13, (60, 3)):
        noisy.setdefault(tuple(int(v) for v in k), CLASS_OBSTACLE)
    out.append(make_map(noisy))
    # unknown space: only part of the cube known free
    sm = make_map(girder)
    keep = (sm.keys[:, 2] > -6) | (sm.classes != 0)
    out.append(type(sm)(sm.res, sm.keys[keep], sm.logodds[keep], classes=sm.classes[keep],
                        segmented=True, takeoff=sm.takeoff))  # fmt: skip
    return out


CONFIGS = [
    ViewConfig(view_min=1.0, view_max=4.0, cone_deg=30, max_candidates=0),
    ViewConfig(view_min=1.0, view_max=5.0, cone_deg=45, max_candidates=6),
    ViewConfig(view_min=1.5, view_max=4.0, cone_deg=20, gimbal_pitch=(-90, 0), max_candidates=3),
    ViewConfig(view_min=1.0, view_max=4.0, cone_deg=40, unknown_is_free=True),
]


@pytest.mark.parametrize("scene", range(4))
def test_find_candidates_is_the_same_on_both_kernels(scene: int, monkeypatch) -> None:
    sm = _scenes()[scene]
    for cfg in CONFIGS:
        cfg = dataclasses.replace(cfg, clearance=0.6)
        monkeypatch.setenv("GATSBI_KERNELS", "numba")
        want = find_candidates(sm, cfg)
        monkeypatch.delenv("GATSBI_KERNELS")
        got = find_candidates(sm, cfg)
        assert len(got.position) > 0
        for f in dataclasses.fields(want):
            a, b = getattr(got, f.name), getattr(want, f.name)
            if isinstance(a, np.ndarray):
                assert a.dtype == b.dtype and np.array_equal(a, b), f.name
            elif isinstance(a, (int, float, str, list, tuple)) and f.name != "timings":
                assert a == b, f.name


def test_kernels_match_on_random_grids() -> None:
    """Random grids, every face of random voxels, integer offsets (lines through voxel edges and
    corners: the grazing rule), random stages."""
    from gatsbi_cli.inspect import _kernels

    rng = np.random.default_rng(7)
    for trial in range(6):
        shape = tuple(int(v) for v in rng.integers(5, 16, 3))
        state = rng.choice(np.array([-1, 0, 1], np.int8), shape, p=[0.1, 0.8, 0.1])
        free = state == 0
        struct = rng.integers(-2, 3, (int(rng.integers(0, 12)), 3)).astype(np.int64)
        assert np.array_equal(V.dilate(~free, free, struct), _kernels.dilate(~free, free, struct))
        stage = rng.integers(0, 6, shape).astype(np.int8)
        stage[rng.random(shape) < 0.6] = 5
        n_cl = 5
        face_vox, face_dir, cluster = [], [], []
        for c in range(n_cl):
            for _ in range(int(rng.integers(0, 6))):
                face_vox.append(rng.integers(1, np.array(shape) - 1))
                face_dir.append(int(rng.integers(0, 6)))
                cluster.append(c)
        fv = np.array(face_vox, np.int64).reshape(-1, 3)
        fd = np.array(face_dir, np.int64)
        order = np.lexsort((fd, np.array(cluster, np.int64))) if len(fd) else np.zeros(0, np.int64)
        fv, fd = fv[order], fd[order]
        slot = np.array(cluster, np.int64)[order] * 6 + fd
        ptr = np.searchsorted(slot, np.arange(6 * n_cl + 1)).astype(np.int64)
        n_tab = 40
        tab_off = rng.integers(-5, 6, (n_tab, 3)).astype(np.int64)
        tab_dir = rng.integers(0, 6, n_tab).astype(np.int64)
        rows = rng.permutation(n_tab).astype(np.int64)
        passable = np.ascontiguousarray(free | (rng.random(shape) < 0.05 * trial)).reshape(-1)
        args = (state, passable, stage, fv, ptr, tab_off, tab_dir, rows)
        got = V.search_clusters(*args)
        want = _kernels.search_clusters(*args)
        for a, b in zip(got, want, strict=True):
            assert a.dtype == b.dtype and np.array_equal(a, b)
        pos = rng.integers(0, 4, (50, 3)).astype(np.float64)  # many ties
        starts = np.array([0, 3, 3, 20, 50], np.int64)
        for k in (0, 1, 4, 30):
            assert np.array_equal(
                V.farthest_points(pos, starts, k), _kernels.farthest_points(pos, starts, k)
            )


def test_bad_arrays_are_refused() -> None:
    g = np.zeros((3, 3, 3), dtype=bool)
    with pytest.raises(TypeError, match="element type"):
        C.dilate(g, g.astype(np.int8), np.zeros((0, 3), np.int64), g.copy())
    with pytest.raises(ValueError, match="same shape"):
        C.dilate(g, np.zeros((3, 3, 2), bool), np.zeros((0, 3), np.int64), g.copy())
    with pytest.raises(ValueError, match="inconsistent"):
        C.search_clusters(
            (3, 3, 3), g.reshape(-1), np.zeros((3, 3, 3), np.int8), np.zeros((1, 3), np.int64),
            np.array([0, 5], np.int64), np.zeros((1, 3), np.int64), np.zeros(1, np.int64),
            np.zeros(1, np.int64), np.zeros(0, np.int8), np.zeros(0, np.int64), np.zeros(0, np.int64),
        )  # fmt: skip
    with pytest.raises(ValueError, match="starts"):
        C.farthest_points(np.zeros((4, 3)), np.array([0, 5], np.int64), 2, np.zeros(4, np.int64))


def test_no_visible_viewpoint_gives_empty_arrays() -> None:
    shape = (4, 4, 4)
    args = (
        np.zeros(shape, np.int8), np.zeros(64, bool), np.full(shape, 5, np.int8),
        np.array([[1, 1, 1]], np.int64), np.array([0, 1, 1, 1, 1, 1, 1], np.int64),
        np.array([[2, 0, 0]], np.int64), np.zeros(1, np.int64), np.zeros(1, np.int64),
    )  # fmt: skip
    cl, lin, face, row, reach, n_vis, n_los = V.search_clusters(*args)
    assert all(a.dtype == np.int64 and a.shape == (0,) for a in (cl, lin, face, row))
    assert reach.tolist() == [5] and n_vis.tolist() == [0] and n_los.tolist() == [1]

"""Shared helpers of the grid tests: seeded scenes and OctoMap trees expanded to voxels."""

from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import NDArray


def octomap_voxels(tree: Any) -> tuple[NDArray[np.int64], NDArray[np.float32]]:
    """Signed voxel keys ``(K, 3)`` sorted by (x, y, z) and log-odds ``(K,)`` of every known
    voxel of an octomap-python tree (pruned leaves expanded)."""
    res = tree.getResolution()
    rows = [
        (*leaf.getCoordinate(), leaf.getDepth(), leaf.getValue()) for leaf in tree.begin_leafs()
    ]
    a = np.asarray(rows, dtype=np.float64).reshape(-1, 5)
    keys_out, vals_out = [], []
    for depth in np.unique(a[:, 3]):
        sel = a[:, 3] == depth
        n = 1 << (16 - int(depth))
        base = np.floor((a[sel, :3] - n * res / 2) / res + 0.5).astype(np.int64)
        g = np.arange(n)
        off = np.stack(np.meshgrid(g, g, g, indexing="ij"), axis=-1).reshape(-1, 3)
        keys_out.append((base[:, None, :] + off[None]).reshape(-1, 3))
        vals_out.append(np.repeat(a[sel, 4].astype(np.float32), len(off)))
    keys = np.concatenate(keys_out) if keys_out else np.zeros((0, 3), np.int64)
    vals = np.concatenate(vals_out) if vals_out else np.zeros(0, np.float32)
    order = np.lexsort((keys[:, 2], keys[:, 1], keys[:, 0]))
    return keys[order], vals[order]


def sort_voxels(keys: NDArray[Any], vals: NDArray[Any]) -> tuple[NDArray[Any], NDArray[Any]]:
    """Voxels sorted by (x, y, z) key."""
    order = np.lexsort((keys[:, 2], keys[:, 1], keys[:, 0]))
    return keys[order], vals[order]


def assert_same_voxels(
    ours: tuple[NDArray[Any], NDArray[Any]],
    theirs: tuple[NDArray[Any], NDArray[Any]],
    exact: bool = True,
) -> None:
    """Same known voxels (in any order), and bit-identical log-odds (or the same state)."""
    ka, va = sort_voxels(*ours)
    kb, vb = sort_voxels(*theirs)
    assert len(ka) == len(kb), f"{len(ka)} known voxels here, {len(kb)} in OctoMap"
    assert np.array_equal(ka.astype(np.int64), kb.astype(np.int64)), "the known voxel sets differ"
    va, vb = va.astype(np.float32), vb.astype(np.float32)
    bad = (va != vb) if exact else ((va >= 0) != (vb >= 0))
    assert not bad.any(), (
        f"{int(bad.sum())} voxels differ, e.g. {ka[bad][0].tolist()}: {va[bad][0]} vs {vb[bad][0]}"
    )


def random_scans(
    seed: int, n_scans: int, n_points: int, reach: float, res: float
) -> list[tuple[NDArray[np.float64], NDArray[np.float64]]]:
    """Rays in every direction from moving origins, a share of them ending exactly on voxel
    boundaries or along an axis (the cases where float details matter)."""
    rng = np.random.default_rng(seed)
    scans = []
    for _ in range(n_scans):
        o = rng.uniform(-2, 2, 3)
        d = rng.normal(size=(n_points, 3))
        d /= np.linalg.norm(d, axis=1)[:, None]
        r = rng.uniform(0.0, reach, n_points)
        pts = o + d * r[:, None]
        q = n_points // 8
        pts[:q] = np.round(pts[:q] / res) * res  # on voxel corners
        pts[q : 2 * q, 1:] = o[1:]  # along +-x
        pts[2 * q : 2 * q + 5] = o  # end in the origin voxel
        scans.append((pts, o))
    return scans


def scene_scans(seed: int, res: float) -> list[tuple[NDArray[np.float64], NDArray[np.float64]]]:
    """A small built scene: ground plane z=0, a deck slab (x 4..16, z 5..5.6) on two piers,
    scanned from a sensor flying past at 6.5 m; 16-beam rings with 2 deg azimuth steps, rays that
    hit nothing dropped, every ray hitting the first surface (exact ray-box intersections)."""
    rng = np.random.default_rng(seed)
    boxes = [
        (np.array([-50.0, -50.0, -1.0]), np.array([50.0, 50.0, 0.0])),
        (np.array([4.0, -3.0, 5.0]), np.array([16.0, 3.0, 5.6])),
        (np.array([5.0, -1.0, 0.0]), np.array([6.0, 1.0, 5.0])),
        (np.array([14.0, -1.0, 0.0]), np.array([15.0, 1.0, 5.0])),
    ]
    el = np.radians(np.linspace(-50, 10, 16))
    az = np.radians(np.arange(0, 360, 3.0))
    E, A = np.meshgrid(el, az, indexing="ij")
    dirs = np.stack([np.cos(E) * np.cos(A), np.cos(E) * np.sin(A), np.sin(E)], axis=-1).reshape(
        -1, 3
    )
    scans = []
    for x in np.linspace(-4, 24, 5):
        o = np.array([x, -7.0, 6.5]) + rng.normal(0, 0.05, 3)
        t_best = np.full(len(dirs), np.inf)
        with np.errstate(divide="ignore", invalid="ignore"):
            for lo, hi in boxes:
                t1 = (lo - o) / dirs
                t2 = (hi - o) / dirs
                tn = np.nanmax(np.minimum(t1, t2), axis=1)
                tf = np.nanmin(np.maximum(t1, t2), axis=1)
                hit = (tf >= np.maximum(tn, 0)) & (tn > 0)
                t_best = np.where(hit & (tn < t_best), tn, t_best)
        ok = np.isfinite(t_best)
        pts = o + dirs[ok] * (t_best[ok] + rng.normal(0, 0.01, ok.sum()))[:, None]
        scans.append((pts, o))
    return scans

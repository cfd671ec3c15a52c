"""Segmentation: boxes (axis-aligned and yawed), exclusion, the bridge grid, min-hits, errors."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from gatsbi_cli.errors import SegmentError
from gatsbi_cli.grid.occupancy import SensorModel
from gatsbi_cli.segment import Box, SegmentConfig, segment_map
from gatsbi_cli.sitemap import CLASS_BRIDGE, CLASS_FREE, CLASS_INSPECTED, CLASS_OBSTACLE, SiteMap

HIT = np.float32(SensorModel().hit_log)


def plane_map() -> SiteMap:
    """res 1: occupied ground z=0 (x, y in 0..19), occupied deck z=5 (x 4..15, y 8..11), free
    voxels at z=2; bridge grid: the deck (two hits) plus one ground voxel and one free voxel
    (one hit), and one deck voxel the bridge grid saw free."""
    g = np.array([(x, y, 0) for x in range(20) for y in range(20)])
    deck = np.array([(x, y, 5) for x in range(4, 16) for y in range(8, 12)])
    free = np.array([(x, y, 2) for x in range(20) for y in range(20)])
    keys = np.concatenate([g, deck, free]).astype(np.int32)
    lo = np.concatenate([np.full(len(g) + len(deck), 2 * HIT), np.full(len(free), -0.4)]).astype(
        np.float32
    )
    bkeys = np.concatenate([deck, [(0, 0, 0), (3, 3, 2)]]).astype(np.int32)
    blo = np.concatenate([np.full(len(deck), 2 * HIT), [HIT, HIT]]).astype(np.float32)
    blo[0] = -0.4  # deck voxel (4, 8, 5): free in the bridge grid
    return SiteMap(res=1.0, keys=keys, logodds=lo, bridge_keys=bkeys, bridge_logodds=blo)


def keys_of_class(sm: SiteMap, cls: int) -> set[tuple[int, int, int]]:
    return {tuple(k) for k in sm.class_keys(cls).tolist()}


def test_axis_aligned_box() -> None:
    sm = plane_map()
    out = segment_map(
        sm, SegmentConfig(boxes=[((3.9, 7.9, 4.0), (16.1, 12.1, 6.0))], use_bridge_grid=False)
    )
    assert keys_of_class(out, CLASS_BRIDGE) == {
        (x, y, 5) for x in range(4, 16) for y in range(8, 12)
    }
    assert len(keys_of_class(out, CLASS_OBSTACLE)) == 400
    assert len(keys_of_class(out, CLASS_FREE)) == 400
    assert out.segmented and out.segment["counts"]["bridge"] == 48
    assert not sm.segmented and (sm.classes == 0).all()  # the input is not modified


def test_yawed_box_rotates_about_its_centre() -> None:
    sm = plane_map()
    box = ((5.0, 9.0, -0.5), (15.0, 11.0, 0.5), 45.0)  # a 10 m x 2 m strip along the diagonal
    out = segment_map(sm, SegmentConfig(boxes=[box], use_bridge_grid=False))
    got = keys_of_class(out, CLASS_BRIDGE)
    c = math.sqrt(0.5)
    expect = set()
    for x in range(20):
        for y in range(20):
            dx, dy = x + 0.5 - 10, y + 0.5 - 10
            u, v = c * (dx + dy), c * (dy - dx)
            if abs(u) <= 5 and abs(v) <= 1:
                expect.add((x, y, 0))
    assert got == expect
    assert (13, 13, 0) in got and (
        13,
        10,
        0,
    ) not in got  # axis-aligned would be the other way round
    assert len(got) == 22


def test_exclude_and_inspected_boxes() -> None:
    sm = plane_map()
    cfg = SegmentConfig(
        boxes=[((3.9, 7.9, 4.0), (16.1, 12.1, 6.0))],
        exclude_boxes=[((3.9, 7.9, 4.0), (6.0, 12.1, 6.0))],
        inspected_boxes=[((12.0, 7.9, 4.0), (16.1, 12.1, 6.0))],
        use_bridge_grid=False,
    )
    out = segment_map(sm, cfg)
    assert keys_of_class(out, CLASS_BRIDGE) == {
        (x, y, 5) for x in range(6, 12) for y in range(8, 12)
    }
    assert keys_of_class(out, CLASS_INSPECTED) == {
        (x, y, 5) for x in range(12, 16) for y in range(8, 12)
    }
    assert (4, 8, 5) in keys_of_class(out, CLASS_OBSTACLE)


def test_bridge_grid_auto_and_min_hits() -> None:
    sm = plane_map()
    out = segment_map(sm, SegmentConfig())
    bridge = keys_of_class(out, CLASS_BRIDGE)
    deck = {(x, y, 5) for x in range(4, 16) for y in range(8, 12)}
    # occupied in both grids: the deck minus the voxel the bridge grid saw free, plus the ground
    # voxel with one bridge hit; (3, 3, 2) is free in the env grid
    assert bridge == (deck - {(4, 8, 5)}) | {(0, 0, 0)}
    assert out.segment["bridge_grid"] is True
    strict = segment_map(sm, SegmentConfig(min_hits=2))
    assert keys_of_class(strict, CLASS_BRIDGE) == deck - {(4, 8, 5)}
    assert strict.segment["min_logodds"] == pytest.approx(2 * float(HIT), rel=1e-6)
    boxed = segment_map(sm, SegmentConfig(boxes=[((0, 0, -1), (10, 20, 10))]))
    assert keys_of_class(boxed, CLASS_BRIDGE) == {k for k in bridge if k[0] < 10}


def test_min_hits_without_bridge_grid_uses_env_logodds() -> None:
    sm = plane_map()
    sm.logodds[:400] = HIT  # ground seen once
    out = segment_map(
        sm, SegmentConfig(boxes=[((0, 0, -1), (20, 20, 10))], min_hits=2, use_bridge_grid=False)
    )
    assert keys_of_class(out, CLASS_BRIDGE) == {
        (x, y, 5) for x in range(4, 16) for y in range(8, 12)
    }


def test_zero_bridge_voxels_says_what_the_box_held() -> None:
    sm = plane_map()
    with pytest.raises(SegmentError) as exc:
        segment_map(sm, SegmentConfig(boxes=[((0, 0, 1.5), (20, 20, 3))], use_bridge_grid=False))
    msg = str(exc.value)
    assert "contains 400 known voxels, 0 occupied" in msg
    assert "occupied voxels span x 0..20, y 0..20, z 0..6 m" in msg
    with pytest.raises(SegmentError, match="no bridge grid, so give --box"):
        segment_map(SiteMap(res=1.0, keys=sm.keys, logodds=sm.logodds), SegmentConfig())
    with pytest.raises(SegmentError, match="has no bridge grid"):
        segment_map(
            SiteMap(res=1.0, keys=sm.keys, logodds=sm.logodds), SegmentConfig(use_bridge_grid=True)
        )
    with pytest.raises(SegmentError, match="bridge grid has 47 voxels with log-odds >= 1.69"):
        segment_map(sm, SegmentConfig(min_hits=2, boxes=[((0, 0, -1), (3, 3, 1))]))


@pytest.mark.parametrize("box", [((1, 1, 1), (0, 2, 2)), ((1, 1, 1), (1, 2, 2))])
def test_inverted_or_empty_box(box: tuple) -> None:
    with pytest.raises(SegmentError, match="inverted or empty"):
        SegmentConfig(boxes=[box])
    with pytest.raises(SegmentError, match="inverted or empty"):
        Box.of(box)


def test_segmented_map_round_trip(tmp_path: Path) -> None:
    out = segment_map(plane_map(), SegmentConfig())
    out.save(tmp_path / "s.gmap")
    back = SiteMap.load(tmp_path / "s.gmap")
    assert back.segmented and np.array_equal(back.classes, out.classes)
    assert back.counts()["bridge"] == out.segment["counts"]["bridge"]

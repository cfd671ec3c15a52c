"""Voxel centres of a map as point clouds: binary PLY and PCD (x, y, z, colour, log-odds, class).

Colours by class for a quick look in any viewer: bridge (V_BN) red, inspected (V_BI) green,
obstacle grey, free light blue; an unsegmented map colours occupied voxels by height.
"""

from __future__ import annotations

import os
from typing import Any

import numpy as np
from numpy.typing import NDArray

from gatsbi_cli.errors import MapError
from gatsbi_cli.fileio import atomic_write
from gatsbi_cli.sitemap import (
    CLASS_BRIDGE,
    CLASS_FREE,
    CLASS_INSPECTED,
    CLASS_OBSTACLE,
    SiteMap,
    centers_of,
)

SELECTIONS = ("occupied", "bridge", "free", "known", "bridge-grid")

_COLOURS = {
    CLASS_BRIDGE: (220, 40, 40),
    CLASS_INSPECTED: (40, 180, 60),
    CLASS_OBSTACLE: (150, 150, 150),
    CLASS_FREE: (170, 200, 240),
}


def select_voxels(
    sm: SiteMap, what: str = "occupied"
) -> tuple[NDArray[np.int32], NDArray[np.float32], NDArray[np.int8]]:
    """Keys ``(N, 3)``, log-odds ``(N,)`` and classes ``(N,)`` of the chosen voxels.

    ``occupied`` / ``free`` / ``known`` voxels of the environment grid, ``bridge`` (V_BN and V_BI
    of a segmented map), ``bridge-grid`` (occupied voxels of the bridge grid built at map time).
    """
    assert sm.classes is not None
    if what == "bridge-grid":
        m = sm.bridge_occupied
        return sm.bridge_keys[m], sm.bridge_logodds[m], np.full(int(m.sum()), CLASS_BRIDGE, np.int8)
    if what == "occupied":
        m = sm.occupied
    elif what == "free":
        m = ~sm.occupied
    elif what == "known":
        m = np.ones(len(sm.keys), dtype=bool)
    elif what == "bridge":
        if not sm.segmented:
            raise MapError(
                "the map is not segmented; run 'gatsbi segment MAP ... -o MAP' first, or export --select occupied"
            )
        m = (sm.classes == CLASS_BRIDGE) | (sm.classes == CLASS_INSPECTED)
    else:
        raise MapError(f"selection {what!r} must be one of {', '.join(SELECTIONS)}")
    return sm.keys[m], sm.logodds[m], sm.classes[m]


def _colours(sm: SiteMap, keys: NDArray[np.int32], cls: NDArray[np.int8]) -> NDArray[np.uint8]:
    rgb = np.zeros((len(keys), 3), dtype=np.uint8)
    if sm.segmented:
        for code, c in _COLOURS.items():
            rgb[cls == code] = c
        return rgb
    if len(keys):
        z = keys[:, 2].astype(np.float64)
        t = (z - z.min()) / max(1.0, float(z.max() - z.min()))
        rgb[:, 0] = (60 + 190 * t).astype(np.uint8)
        rgb[:, 1] = (90 + 80 * (1 - np.abs(2 * t - 1))).astype(np.uint8)
        rgb[:, 2] = (230 - 190 * t).astype(np.uint8)
    return rgb


def _records(sm: SiteMap, what: str) -> NDArray[Any]:
    keys, lo, cls = select_voxels(sm, what)
    if len(keys) == 0:
        raise MapError(f"the map has no {what} voxels to export; choose another --select")
    c = centers_of(keys, sm.res).astype(np.float32)
    rgb = _colours(sm, keys, cls)
    rec = np.zeros(
        len(keys),
        dtype=[
            ("x", "<f4"),
            ("y", "<f4"),
            ("z", "<f4"),
            ("red", "u1"),
            ("green", "u1"),
            ("blue", "u1"),
            ("logodds", "<f4"),
            ("class", "u1"),
        ],
    )
    rec["x"], rec["y"], rec["z"] = c[:, 0], c[:, 1], c[:, 2]
    rec["red"], rec["green"], rec["blue"] = rgb[:, 0], rgb[:, 1], rgb[:, 2]
    rec["logodds"] = lo
    rec["class"] = cls.astype(np.uint8)
    return rec


def write_ply(sm: SiteMap, path: str | os.PathLike[str], what: str = "occupied") -> int:
    """Binary little-endian PLY of voxel centres; returns the number of points written."""
    rec = _records(sm, what)
    header = (
        "ply\nformat binary_little_endian 1.0\n"
        f"comment gatsbi map voxels ({what}), res {sm.res!r} m, frame {sm.frame}, source {sm.source or '-'}\n"
        f"element vertex {len(rec)}\n"
        "property float x\nproperty float y\nproperty float z\n"
        "property uchar red\nproperty uchar green\nproperty uchar blue\n"
        "property float logodds\nproperty uchar class\nend_header\n"
    ).encode("ascii")
    with atomic_write(path, "wb") as fh:
        fh.write(header)
        fh.write(rec.tobytes())
    return len(rec)


def write_pcd(sm: SiteMap, path: str | os.PathLike[str], what: str = "occupied") -> int:
    """Binary PCD v0.7 of voxel centres (``rgb`` packed as PCL does); returns the point count."""
    rec = _records(sm, what)
    n = len(rec)
    out = np.zeros(
        n,
        dtype=[
            ("x", "<f4"),
            ("y", "<f4"),
            ("z", "<f4"),
            ("rgb", "<u4"),
            ("logodds", "<f4"),
            ("class", "u1"),
        ],
    )
    out["x"], out["y"], out["z"] = rec["x"], rec["y"], rec["z"]
    out["rgb"] = (
        (rec["red"].astype(np.uint32) << 16)
        | (rec["green"].astype(np.uint32) << 8)
        | rec["blue"].astype(np.uint32)
    )
    out["logodds"] = rec["logodds"]
    out["class"] = rec["class"]
    header = (
        f"# .PCD v0.7 - gatsbi map voxels ({what}), res {sm.res!r} m\n"
        "VERSION 0.7\nFIELDS x y z rgb logodds class\nSIZE 4 4 4 4 4 1\nTYPE F F F U F U\n"
        f"COUNT 1 1 1 1 1 1\nWIDTH {n}\nHEIGHT 1\nVIEWPOINT 0 0 0 1 0 0 0\nPOINTS {n}\nDATA binary\n"
    ).encode("ascii")
    with atomic_write(path, "wb") as fh:
        fh.write(header)
        fh.write(out.tobytes())
    return n

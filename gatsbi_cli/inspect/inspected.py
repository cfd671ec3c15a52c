"""The bridge surface earlier flights already photographed (V_BI of the covering model).

A site map that several flights built (:mod:`gatsbi_cli.flights`) carries every photo the
flights took (``SiteMap.photos``: position, ENU yaw, gimbal pitch). The faces those photos saw,
judged by :func:`gatsbi_cli.inspect.surface.faces_seen` with the plan's camera, band and
incidence limit on the current map, are inspected: the planner covers only the rest.
"""

from __future__ import annotations

import dataclasses

import numpy as np
from numpy.typing import NDArray

from gatsbi_cli.inspect.surface import Surface, bridge_surface, faces_seen
from gatsbi_cli.inspect.view import ViewConfig
from gatsbi_cli.sitemap import CLASS_BRIDGE, CLASS_INSPECTED, KEY_HALF, SiteMap


def faces_photographed(sm: SiteMap, surf: Surface, cfg: ViewConfig) -> NDArray[np.bool_]:
    """Which faces of ``surf`` the map's recorded photos saw ``(F,) bool`` (none without photos)."""
    ph = sm.photos
    if len(ph) == 0 or surf.n == 0:
        return np.zeros(surf.n, dtype=bool)
    cam = cfg.camera
    seen, _ = faces_seen(
        surf,
        ph[:, 3:6],
        ph[:, 6],
        ph[:, 7],
        cam.hfov_deg,
        cam.vfov_deg,
        float(cfg.view_min),
        float(cfg.far),
        float(cfg.max_incidence),
    )
    return seen


def _pack(keys: NDArray[np.integer]) -> NDArray[np.int64]:
    k = np.asarray(keys, dtype=np.int64).reshape(-1, 3) + KEY_HALF
    return (k[:, 0] << 32) | (k[:, 1] << 16) | k[:, 2]


def mark_inspected_voxels(sm: SiteMap, cfg: ViewConfig) -> SiteMap:
    """``sm`` with every bridge voxel whose exposed faces the recorded photos all saw classed
    ``CLASS_INSPECTED`` (V_BI, the paper model's unit); ``sm`` itself without photos."""
    if len(sm.photos) == 0 or not sm.segmented:
        return sm
    surf = bridge_surface(sm, float(cfg.far) + 1.0, cfg.unknown_is_free)
    seen = faces_photographed(sm, surf, cfg)
    vox = surf.fvox + surf.grid.origin_key
    uniq, inv = np.unique(vox, axis=0, return_inverse=True)
    all_seen = np.ones(len(uniq), dtype=bool)
    np.logical_and.at(all_seen, inv.reshape(-1), seen)
    done = uniq[all_seen]
    assert sm.classes is not None
    classes = sm.classes.copy()
    if len(done):
        hit = np.isin(_pack(sm.keys), _pack(done)) & (classes == CLASS_BRIDGE)
        classes[hit] = CLASS_INSPECTED
    return dataclasses.replace(sm, classes=classes)


__all__ = ["faces_photographed", "mark_inspected_voxels"]

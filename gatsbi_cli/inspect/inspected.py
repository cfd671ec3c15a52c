"""The bridge surface earlier flights already photographed (V_BI of the covering model).

A site map that several flights built (:mod:`gatsbi_cli.flights`) carries every photo the
flights took (``SiteMap.photos``: position, ENU yaw, gimbal pitch). The faces those photos saw,
judged by :func:`gatsbi_cli.inspect.surface.faces_seen` with the plan's camera, band and
incidence limit on the current map, are inspected: the planner covers only the rest.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from gatsbi_cli.inspect.surface import Surface, faces_seen
from gatsbi_cli.inspect.view import ViewConfig
from gatsbi_cli.sitemap import SiteMap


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


__all__ = ["faces_photographed"]

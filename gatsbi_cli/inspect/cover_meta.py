"""Surface figures of the covering plan (:mod:`gatsbi_cli.inspect.cover`) for its ``counts``.

Which bridge faces are inspectable and which earlier flights' photos already saw (step 1 of the
cover model), why the others are not inspectable, and face-class areas rounded for the sidecar.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from gatsbi_cli.errors import PlanError
from gatsbi_cli.inspect.surface import Surface, inspectable_faces
from gatsbi_cli.inspect.view import ViewConfig
from gatsbi_cli.sitemap import SiteMap

REASON_NO_SPOT = "no camera spot in known free space"
REASON_HIDDEN = "not exposed to known free space"


def _photographed_before(
    sm: SiteMap, surf: Surface, cfg: ViewConfig, near: float, far: float
) -> tuple[NDArray[np.bool_], NDArray[np.bool_]]:
    """The inspectable faces (step 1) and those earlier flights' photos saw
    (:mod:`gatsbi_cli.inspect.inspected`); refuses a map on which they saw every one."""
    insp, _ = inspectable_faces(surf, near, far, cfg.max_incidence)
    from gatsbi_cli.inspect.inspected import faces_photographed

    done = faces_photographed(sm, surf, cfg)
    if len(sm.photos) and insp.any() and not (insp & ~done).any():
        raise PlanError(
            f"nothing left to inspect: the {len(sm.photos)} photos of the earlier flights saw all "
            f"{int(insp.sum())} inspectable bridge faces of the map"
        )
    return insp, done


def _round_dict(d: dict[str, float]) -> dict[str, float]:
    return {k: round(float(v), 3) for k, v in d.items()}


def _reasons(surf: Surface, insp: NDArray[np.bool_]) -> dict[str, int]:
    nb = (
        surf.fvox
        + np.array(
            [[1, 0, 0], [-1, 0, 0], [0, 1, 0], [0, -1, 0], [0, 0, 1], [0, 0, -1]], dtype=np.int64
        )[surf.fdir]
    )
    shape = np.asarray(surf.grid.shape)
    inside = np.all((nb >= 0) & (nb < shape), axis=1)
    open_ = np.zeros(surf.n, dtype=bool)
    open_[inside] = surf.passable[nb[inside, 0], nb[inside, 1], nb[inside, 2]] > 0
    out = {
        REASON_HIDDEN: int((~insp & ~open_).sum()),
        REASON_NO_SPOT: int((~insp & open_).sum()),
    }
    return {k: v for k, v in out.items() if v}

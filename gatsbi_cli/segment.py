"""Voxel classes of a map: free, obstacle, bridge not yet inspected (V_BN), bridge inspected (V_BI).

A bridge voxel is an occupied environment voxel that passes every selector given:

- the bridge grid built at map time (``gatsbi map --bridge-topic`` / ``--bridge-label-field``):
  the voxel's key is occupied in the bridge grid too (used automatically when the map has one);
- ``boxes``: its centre lies in at least one box (axis-aligned, or yawed about the box centre);
- ``exclude_boxes``: its centre lies in none of them;
- ``min_hits`` K: its evidence is at least that of K unopposed LiDAR hits, i.e. log-odds
  ``>= min(K * logodds(prob_hit), clamp_max)`` in the bridge grid when one is used, else in the
  environment grid (K = 0, the default: occupied is enough). ``K = 2`` drops voxels that only a
  single return (or a return later contradicted by passing rays) ever marked.

Bridge voxels inside an ``inspected_boxes`` box become V_BI, the others V_BN. Every other
occupied voxel is an obstacle, every known non-occupied voxel free.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any, Union

import numpy as np
from numpy.typing import ArrayLike, NDArray

from gatsbi_cli.errors import SegmentError
from gatsbi_cli.sitemap import (
    CLASS_BRIDGE,
    CLASS_FREE,
    CLASS_INSPECTED,
    CLASS_OBSTACLE,
    CLASS_UNSET,
    SiteMap,
    centers_of,
)

Vec3 = tuple[float, float, float]


#: a box as the options give it: ``(lo, hi)`` or ``(lo, hi, yaw_deg)`` (or a :class:`Box`)
BoxSpec = Union[
    "Box",
    tuple[Sequence[float], Sequence[float]],
    tuple[Sequence[float], Sequence[float], "float | None"],
]


@dataclass(frozen=True)
class Box:
    """Box with corners ``lo < hi`` (map frame, metres), rotated by ``yaw_deg`` (CCW about +z)
    about its centre."""

    lo: Vec3
    hi: Vec3
    yaw_deg: float = 0.0

    def __post_init__(self) -> None:
        vals = [*self.lo, *self.hi, self.yaw_deg]
        if len(self.lo) != 3 or len(self.hi) != 3 or not all(math.isfinite(float(v)) for v in vals):
            raise SegmentError(f"box {self.lo!r}:{self.hi!r} needs two finite 3-vectors")
        if not all(a < b for a, b in zip(self.lo, self.hi, strict=True)):
            raise SegmentError(
                f"box {_fmt(self.lo)}:{_fmt(self.hi)} is inverted or empty: each of x0,y0,z0 must be below x1,y1,z1"
            )

    @classmethod
    def of(cls, spec: BoxSpec) -> Box:
        """A Box from a Box or a spec tuple.

        Parameters
        ----------
        spec : Box or (lo, hi) or (lo, hi, yaw_deg)
            Corners in the map frame (metres) and the yaw about the centre (degrees).

        Returns
        -------
        Box
            ``spec`` itself when it is a Box.

        Raises
        ------
        SegmentError
            Not two or three parts, corners that are not finite 3-vectors, or an inverted box.
        """
        if isinstance(spec, Box):
            return spec
        if len(spec) not in (2, 3):
            raise SegmentError(f"box spec {spec!r} must be (lo, hi) or (lo, hi, yaw_deg)")
        lo = tuple(float(v) for v in spec[0])
        hi = tuple(float(v) for v in spec[1])
        yaw = float(spec[2]) if len(spec) == 3 and spec[2] is not None else 0.0
        return cls(lo, hi, yaw)  # type: ignore[arg-type]

    @property
    def center(self) -> NDArray[np.float64]:
        """Centre of the box, map frame."""
        return (np.asarray(self.lo) + np.asarray(self.hi)) / 2.0

    def contains(self, points: ArrayLike) -> NDArray[np.bool_]:
        """Which points lie inside the (closed) box, yaw included.

        Parameters
        ----------
        points : array_like, shape (N, 3)
            Map-frame points, metres.

        Returns
        -------
        ndarray of bool, shape (N,)
        """
        p = np.asarray(points, dtype=np.float64).reshape(-1, 3) - self.center
        half = (np.asarray(self.hi) - np.asarray(self.lo)) / 2.0
        if self.yaw_deg:
            c, s = math.cos(math.radians(self.yaw_deg)), math.sin(math.radians(self.yaw_deg))
            x = c * p[:, 0] + s * p[:, 1]
            y = -s * p[:, 0] + c * p[:, 1]
            p = np.column_stack([x, y, p[:, 2]])
        return np.all(np.abs(p) <= half, axis=1)

    def to_json(self) -> dict[str, list[float] | float]:
        """The box as recorded in the map.

        Returns
        -------
        dict
            ``lo``, ``hi`` (metres) and ``yaw_deg``.
        """
        return {"lo": list(self.lo), "hi": list(self.hi), "yaw_deg": self.yaw_deg}

    def __str__(self) -> str:
        yaw = f" yaw {self.yaw_deg:g} deg" if self.yaw_deg else ""
        return f"{_fmt(self.lo)}:{_fmt(self.hi)}{yaw}"


def _fmt(v: Sequence[float]) -> str:
    return ",".join(f"{float(x):g}" for x in v)


@dataclass(frozen=True)
class SegmentConfig:
    """Options of ``gatsbi segment``; boxes as :class:`Box` or ``(lo, hi[, yaw_deg])``.

    ``use_bridge_grid``: ``None``/``"auto"`` uses the map's bridge grid when it has occupied
    voxels; ``True`` requires it; ``False`` ignores it.
    """

    boxes: Sequence[BoxSpec] = ()
    exclude_boxes: Sequence[BoxSpec] = ()
    min_hits: float = 0.0
    use_bridge_grid: bool | str | None = None
    inspected_boxes: Sequence[BoxSpec] = ()

    def __post_init__(self) -> None:
        if not (
            isinstance(self.min_hits, (int, float))
            and math.isfinite(self.min_hits)
            and self.min_hits >= 0
        ):
            raise SegmentError(f"--min-hits {self.min_hits!r} must be a number >= 0, e.g. 2")
        if self.use_bridge_grid not in (None, "auto", True, False):
            raise SegmentError(
                f"use_bridge_grid {self.use_bridge_grid!r} must be True, False or 'auto'"
            )
        for group in (self.boxes, self.exclude_boxes, self.inspected_boxes):
            for b in group:
                Box.of(b)

    def box_list(self, which: str) -> list[Box]:
        """The boxes of one field as :class:`Box` objects.

        Parameters
        ----------
        which : str
            The field name (``boxes``, ``exclude_boxes`` or ``inspected_boxes``).

        Returns
        -------
        list of Box

        Raises
        ------
        SegmentError
            A malformed box spec.
        """
        return [Box.of(b) for b in getattr(self, which)]


def _packed(keys: NDArray[np.integer[Any]]) -> NDArray[np.int64]:
    k = np.asarray(keys, dtype=np.int64) + 32768
    return k[:, 0] | (k[:, 1] << 16) | (k[:, 2] << 32)


def _hit_logodds(sm: SiteMap) -> tuple[float, float]:
    """(hit, clamp_max) log-odds of the sensor model that built ``sm`` (OctoMap defaults otherwise)."""
    from gatsbi_cli.grid.occupancy import SensorModel

    lo = sm.params.get("sensor_logodds") if isinstance(sm.params, dict) else None
    d = SensorModel()
    if isinstance(lo, dict) and "hit" in lo and "clamp_max" in lo:
        return float(lo["hit"]), float(lo["clamp_max"])
    return d.hit_log, d.clamp_max_log


def _describe_bounds(sm: SiteMap) -> str:
    occ = sm.occupied
    if not occ.any():
        return "the map has no occupied voxels at all"
    lo, hi = sm.bounds_keys(occupied_only=True)
    a = lo * sm.res
    b = (hi + 1) * sm.res
    return (
        f"the map's {int(occ.sum())} occupied voxels span x {a[0]:g}..{b[0]:g}, "
        f"y {a[1]:g}..{b[1]:g}, z {a[2]:g}..{b[2]:g} m"
    )


def segment_map(sm: SiteMap, cfg: SegmentConfig) -> SiteMap:
    """Classify every known voxel of ``sm`` as bridge, inspected, obstacle or free.

    Parameters
    ----------
    sm
        The site map (not changed).
    cfg
        Bridge boxes, exclusion and already-inspected boxes, the hit threshold, and whether to
        use the map's bridge grid.

    Returns
    -------
    SiteMap
        A new, segmented map.

    Raises
    ------
    SegmentError
        Nothing selects the bridge, or the selection holds no voxel (the message says what the
        boxes and the bridge grid contained).
    """
    boxes = cfg.box_list("boxes")
    excl = cfg.box_list("exclude_boxes")
    insp = cfg.box_list("inspected_boxes")
    occ = sm.occupied
    centres = centers_of(sm.keys, sm.res)
    hit, cmax = _hit_logodds(sm)
    need = max(sm.threshold, min(cfg.min_hits * hit, cmax)) if cfg.min_hits > 0 else sm.threshold
    has_bridge = bool(sm.bridge_occupied.any())
    if cfg.use_bridge_grid is True and not has_bridge:
        raise SegmentError(
            f"the map has no bridge grid ({len(sm.bridge_keys)} bridge voxels, none occupied); "
            "build it with 'gatsbi map --bridge-topic T' or '--bridge-label-field F --bridge-label N', or use --box"
        )
    use_bridge = has_bridge and cfg.use_bridge_grid is not False
    if not use_bridge and not boxes:
        raise SegmentError(
            "nothing selects the bridge: the map has no bridge grid, so give --box x0,y0,z0:x1,y1,z1 "
            f"around it ({_describe_bounds(sm)})"
        )
    cand = occ.copy()
    n_bridge_grid = 0
    if use_bridge:
        bsel = sm.bridge_logodds >= np.float32(need)
        n_bridge_grid = int(bsel.sum())
        cand &= np.isin(_packed(sm.keys), _packed(sm.bridge_keys[bsel]))
    elif cfg.min_hits > 0:
        cand &= sm.logodds >= np.float32(need)
    after_grid = int(cand.sum())
    in_boxes = np.zeros(len(cand), dtype=bool)
    if boxes:
        for b in boxes:
            in_boxes |= b.contains(centres)
        cand &= in_boxes
    after_boxes = int(cand.sum())
    if excl:
        out = np.zeros(len(cand), dtype=bool)
        for b in excl:
            out |= b.contains(centres)
        cand &= ~out
    if not cand.any():
        raise SegmentError(
            _zero_message(
                sm,
                cfg,
                boxes,
                excl,
                use_bridge,
                n_bridge_grid,
                after_grid,
                after_boxes,
                in_boxes,
                need,
            )
        )
    classes = np.full(len(sm.keys), CLASS_UNSET, dtype=np.int8)
    classes[~occ] = CLASS_FREE
    classes[occ] = CLASS_OBSTACLE
    classes[cand] = CLASS_BRIDGE
    if insp:
        inside = np.zeros(len(cand), dtype=bool)
        for b in insp:
            inside |= b.contains(centres)
        classes[cand & inside] = CLASS_INSPECTED
    counts = {
        "free": int((classes == CLASS_FREE).sum()),
        "obstacle": int((classes == CLASS_OBSTACLE).sum()),
        "bridge": int((classes == CLASS_BRIDGE).sum()),
        "inspected": int((classes == CLASS_INSPECTED).sum()),
    }
    info = {
        "boxes": [b.to_json() for b in boxes],
        "exclude_boxes": [b.to_json() for b in excl],
        "inspected_boxes": [b.to_json() for b in insp],
        "min_hits": cfg.min_hits,
        "min_logodds": float(need),
        "bridge_grid": use_bridge,
        "bridge_grid_voxels": n_bridge_grid,
        "counts": counts,
    }
    return dataclasses.replace(sm, classes=classes, segmented=True, segment=info)


def _zero_message(
    sm: SiteMap,
    cfg: SegmentConfig,
    boxes: list[Box],
    excl: list[Box],
    use_bridge: bool,
    n_bridge_grid: int,
    after_grid: int,
    after_boxes: int,
    in_boxes: NDArray[np.bool_],
    need: float,
) -> str:
    occ = sm.occupied
    parts = []
    if use_bridge:
        parts.append(
            f"the bridge grid has {n_bridge_grid} voxels with log-odds >= {need:.3g}"
            f"{f' (--min-hits {cfg.min_hits:g})' if cfg.min_hits else ''}, "
            f"{after_grid} of them occupied in the environment grid"
        )
    if boxes:
        names = " + ".join(str(b) for b in boxes)
        n_in_known = int(in_boxes.sum())
        n_in_occ = int((in_boxes & occ).sum())
        parts.append(
            f"--box {names} contains {n_in_known} known voxels, {n_in_occ} occupied"
            + (f", {after_boxes} of them bridge-grid voxels" if use_bridge else "")
            + (
                f", {after_boxes} with log-odds >= {need:.3g}"
                if (not use_bridge and cfg.min_hits)
                else ""
            )
        )
    if excl:
        parts.append(f"--exclude-box removed the remaining {after_boxes}")
    return (
        "zero bridge voxels selected: "
        + "; ".join(parts)
        + f"; {_describe_bounds(sm)}. Move or enlarge --box, lower --min-hits, or check the bridge grid"
    )

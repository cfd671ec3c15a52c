"""First step of the route stage: what the plan asks for and where the drone may fly.

:func:`plan_vertices` reads the per-vertex columns of the plan sidecar; :func:`route_limits`
derives the clearance, the altitude limits, the keep-out boxes and the flyable box from the
plan, the map and the :class:`~gatsbi_cli.motion.route.RouteConfig`. Both are pure: no fields,
no planner.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import NDArray

from gatsbi_cli.clearance import default_clearance
from gatsbi_cli.errors import RouteError
from gatsbi_cli.motion.safety import ClearanceRule, in_box
from gatsbi_cli.sitemap import SiteMap

if TYPE_CHECKING:
    from gatsbi_cli.motion.config import RouteConfig

#: An axis-aligned box ``((x0, y0, z0), (x1, y1, z1))``, map frame, metres.
Box = tuple[tuple[float, ...], tuple[float, ...]]


@dataclass
class PlanVertices:
    """Per-vertex columns of the plan sidecar.

    Attributes
    ----------
    pos : array, shape (n, 3), float64
        Viewpoint positions, map frame.
    yaw, pitch, target : list, length n
        Camera yaw (radians ENU), gimbal pitch (degrees) and look-at point per vertex, or None.
    start : int
        0-based take-off vertex.
    """

    pos: NDArray[np.float64]
    yaw: list[float | None]
    pitch: list[float | None]
    target: list[list[float] | None]
    start: int

    @property
    def n(self) -> int:
        """Number of vertices."""
        return len(self.pos)


def _column(meta: Mapping[str, Any], name: str, n: int) -> list[Any]:
    cols = meta.get("vertices") or {}
    col = cols.get(name)
    if col is None:
        return [None] * n
    if len(col) != n:
        raise RouteError(
            f"plan sidecar column vertices.{name} has {len(col)} entries for {n} vertices"
        )
    return list(col)


def plan_vertices(meta: Mapping[str, Any], n: int) -> PlanVertices:
    """The vertex columns of the plan sidecar ``meta`` for an instance of ``n`` vertices.

    Raises
    ------
    RouteError
        No ``vertices.position`` column, a column of the wrong length, or a start vertex outside
        ``0..n-1``.
    """
    pos_col = _column(meta, "position", n)
    if any(p is None for p in pos_col):
        raise RouteError(
            "the plan sidecar has no vertices.position; re-run 'gatsbi plan' (the route needs it)"
        )
    pos = np.asarray(pos_col, dtype=np.float64).reshape(n, 3)
    yaw = _column(meta, "yaw", n)
    pitch = _column(meta, "pitch", n)
    target = _column(meta, "target", n)
    start = int(meta.get("start_vertex", 0))
    if not 0 <= start < n:
        raise RouteError(f"plan start_vertex {start!r} is outside 0..{n - 1}")
    return PlanVertices(pos, yaw, pitch, target, start)


def alt_reference(sm: SiteMap, meta: Mapping[str, Any]) -> float:
    """Map-frame z the plan's altitude limits are measured from (home p_map z, else take-off)."""
    view = meta.get("view") or {}
    if view.get("alt_reference_z") is not None:
        return float(view["alt_reference_z"])
    home = meta.get("home")
    if isinstance(home, dict) and home.get("p_map") is not None:
        return float(home["p_map"][2])
    if sm.home is not None:
        return float(sm.home.p_map[2])
    ground = meta.get("takeoff_ground")
    if ground is not None:
        return float(ground[2])
    if sm.takeoff is not None:
        return float(sm.takeoff[2])
    return 0.0


@dataclass
class RouteLimits:
    """Where legs may go.

    Attributes
    ----------
    clearance : float
        Metres kept from occupied (and unknown) voxels.
    rule : ClearanceRule
        The clearance per obstacle kind.
    alt_reference_z : float
        Map-frame z the altitude limits are measured from.
    min_alt, max_alt : float or None
        Altitude limits above ``alt_reference_z`` (None = unlimited).
    z_lo, z_hi : float or None
        The same limits as map-frame z.
    keep_out : list of Box
        No-fly boxes.
    lo, hi : array, shape (3,)
        Planning box: the viewpoints' bounds plus the margin, clipped to the map.
    fly_lo, fly_hi : array, shape (3,)
        Flyable box: the planning box within the altitude limits.
    """

    clearance: float
    rule: ClearanceRule
    alt_reference_z: float
    min_alt: float | None
    max_alt: float | None
    z_lo: float | None
    z_hi: float | None
    keep_out: list[Box]
    lo: NDArray[np.float64]
    hi: NDArray[np.float64]
    fly_lo: NDArray[np.float64]
    fly_hi: NDArray[np.float64]

    def in_fly_box(self, p: NDArray[np.float64]) -> NDArray[np.bool_]:
        """Which points ``(N, 3)`` lie in the flyable box (boundary included)."""
        return np.asarray(np.all((p >= self.fly_lo - 1e-9) & (p <= self.fly_hi + 1e-9), axis=1))

    def in_keep_out(self, p: NDArray[np.float64], grow: float = 0.0) -> NDArray[np.bool_]:
        """Which points ``(N, 3)`` lie in a keep-out box grown by ``grow`` metres."""
        out = np.zeros(len(p), dtype=np.bool_)
        for b0, b1 in self.keep_out:
            out |= in_box(p, b0, b1, grow)
        return out


def route_limits(
    sm: SiteMap, meta: Mapping[str, Any], pos: NDArray[np.float64], cfg: RouteConfig
) -> RouteLimits:
    """The limits of the route stage for viewpoints ``pos (n, 3)`` of a plan with sidecar ``meta``.

    Raises
    ------
    RouteError
        The altitude limits leave no room around the viewpoints.
    """
    view = meta.get("view") or {}
    clearance = (
        float(cfg.clearance)
        if cfg.clearance is not None
        else float(view["clearance"])
        if view.get("clearance") is not None
        else default_clearance(sm.res)
    )
    ref = alt_reference(sm, meta)
    min_alt = cfg.min_alt if cfg.min_alt is not None else view.get("min_alt")
    max_alt = cfg.max_alt if cfg.max_alt is not None else view.get("max_alt")
    z_lo = None if min_alt is None else ref + float(min_alt)
    z_hi = None if max_alt is None else ref + float(max_alt)
    keep_out = [(tuple(b[0]), tuple(b[1])) for b in (view.get("keep_out") or [])]
    kl, kh = sm.bounds_keys()
    map_lo = (kl - 1) * sm.res
    map_hi = (kh + 2) * sm.res
    lo = np.maximum(pos.min(axis=0) - cfg.margin, map_lo)
    hi = np.minimum(pos.max(axis=0) + cfg.margin, map_hi)
    lo = np.minimum(lo, pos.min(axis=0))
    hi = np.maximum(hi, pos.max(axis=0))
    rule = ClearanceRule.of(clearance, cfg.unknown_is_obstacle, cfg.unknown_clearance)
    fly_lo, fly_hi = lo.copy(), hi.copy()
    if z_lo is not None:
        fly_lo[2] = max(fly_lo[2], z_lo)
    if z_hi is not None:
        fly_hi[2] = min(fly_hi[2], z_hi)
    if np.any(fly_hi <= fly_lo):
        raise RouteError(
            f"the altitude limits z {z_lo}..{z_hi} m (map frame) leave no room around the plan's "
            "viewpoints; check --min-alt/--max-alt"
        )
    return RouteLimits(
        clearance=clearance,
        rule=rule,
        alt_reference_z=ref,
        min_alt=min_alt,
        max_alt=max_alt,
        z_lo=z_lo,
        z_hi=z_hi,
        keep_out=keep_out,
        lo=lo,
        hi=hi,
        fly_lo=fly_lo,
        fly_hi=fly_hi,
    )

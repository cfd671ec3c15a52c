"""Reachability through safe free space: connected components of the planner's safe grid.

Two node sets of a :class:`~gatsbi_cli.motion.grid.SafeGrid` (half-voxel nodes, exact obstacle
distances) are labelled into 26-connected components:

- the **planner set**: nodes whose code is at least ``CODE_CHECK``. A state RRT-Connect may use
  (other than a leg's own two ends) has its nearest node in this set (the validity rule of
  :mod:`gatsbi_cli.motion.grid`), and OMPL checks motions every quarter voxel (half a node step
  per axis), so consecutive checked states have 26-adjacent nearest nodes. A planned leg from
  ``a`` to ``b`` therefore needs a component touching the 27 nodes around ``a`` and the 27 around
  ``b``: when no component does, RRT-Connect cannot succeed and is not run (:class:`LegCheck`).
- the **loose set**: nodes that can be the nearest node of any point a leg may pass, straight
  or planned: a straight leg's inner samples keep ``clearance + res/8`` exactly (every quarter
  voxel), so their nearest node (at most ``sqrt(3)/2`` node steps away) keeps that minus
  ``sqrt(3)/2 h``; nodes just outside the planning bounds and in the outer rim of keep-out
  boxes stay in. Any route from the take-off to a viewpoint maps to a 26-connected chain of
  loose nodes, so a viewpoint outside the take-off's loose component cannot be flown to by any
  mix of straight and planned legs (:func:`reachable_in`, :func:`reachable_points`).

Both tests only ever prove that *no* path exists; they never accept a leg. The cost is one pass
over the grid (the exact transform already built for the planner, and ``scipy.ndimage.label``),
so it is bounded by the size and resolution of the planning box, not by the number of legs.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Protocol

import numpy as np
from numpy.typing import ArrayLike, NDArray

from gatsbi_cli.errors import PlanError
from gatsbi_cli.motion.grid import CODE_CHECK, SafeGrid, build_safe_grid
from gatsbi_cli.sitemap import DenseVoxels, SiteMap

#: The default planning margin of the route stage (metres beyond the viewpoints' bounds).
DEFAULT_MARGIN = 10.0
#: An axis-aligned box ``(lo (3,), hi (3,))``, map frame, metres.
BoxLike = tuple[ArrayLike, ArrayLike]

_OFFSETS = np.stack(np.meshgrid(*[np.arange(-1, 2)] * 3, indexing="ij"), axis=-1).reshape(-1, 3)


def label_nodes(mask: NDArray[np.bool_]) -> NDArray[np.int32]:
    """26-connected component labels ``(nx, ny, nz) int32`` of ``mask`` (0 = not in the set)."""
    from scipy import ndimage

    labels, _ = ndimage.label(mask, structure=np.ones((3, 3, 3), dtype=np.bool_), output=np.int32)
    return np.asarray(labels)


def neighbour_labels(labels: NDArray[np.int32], idx: NDArray[np.int64]) -> NDArray[np.int32]:
    """Labels ``(N, 27)`` of the 27 nodes around each node index ``(N, 3)`` (0 outside)."""
    shape = np.asarray(labels.shape)
    nb = idx[:, None, :] + _OFFSETS[None, :, :]
    ok = np.all((nb >= 0) & (nb < shape), axis=2)
    nb = np.clip(nb, 0, shape - 1)
    out = labels[nb[..., 0], nb[..., 1], nb[..., 2]]
    return np.where(ok, out, 0).astype(np.int32)


def touches(mask: NDArray[np.bool_], idx: NDArray[np.int64]) -> NDArray[np.bool_]:
    """Whether any of the 27 nodes around each node index ``(N, 3)`` lies in ``mask``."""
    shape = np.asarray(mask.shape)
    out = np.zeros(len(idx), dtype=np.bool_)
    for o in _OFFSETS:
        nb = idx + o
        ok = np.all((nb >= 0) & (nb < shape), axis=1)
        nb = np.clip(nb, 0, shape - 1)
        out |= ok & mask[nb[:, 0], nb[:, 1], nb[:, 2]]
    return out


def loose_mask(grid: SafeGrid, keep_out: Sequence[BoxLike] = ()) -> NDArray[np.bool_]:
    """The loose node set of ``grid`` (see the module docstring), ``(nx, ny, nz)`` bool."""
    h = grid.h
    shape = grid.shape
    slack = math.sqrt(3.0) * 0.5 + 1e-6  # node steps from a point to its nearest node
    mask = np.ones(shape, dtype=np.bool_)
    for d2, thr in zip(grid.d2s, grid.thresholds, strict=True):
        t = thr / h - slack
        if t > 0:
            mask &= d2 >= np.float32(t * t)
    # planning bounds (node-aligned inside the flyable box) grown by one node
    ilo = np.round((grid.lower - grid.origin) / h).astype(np.int64) - 1
    ihi = np.round((grid.upper - grid.origin) / h).astype(np.int64) + 1
    inside = np.zeros(shape, dtype=np.bool_)
    a = np.clip(ilo, 0, np.asarray(shape))
    b = np.clip(ihi + 1, 0, np.asarray(shape))
    inside[a[0] : b[0], a[1] : b[1], a[2] : b[2]] = True
    mask &= inside
    # keep-out boxes: straight samples stay res/8 outside; a node whose half-step cube lies
    # inside the box grown by res/8 is nobody's nearest node
    grow = grid.res / 8.0 - 0.5 * h - 1e-9
    for box_lo, box_hi in keep_out:
        blo = np.asarray(box_lo, dtype=np.float64) - grow
        bhi = np.asarray(box_hi, dtype=np.float64) + grow
        a = np.clip(np.ceil((blo - grid.origin) / h).astype(np.int64), 0, np.asarray(shape))
        b = np.clip(np.floor((bhi - grid.origin) / h).astype(np.int64) + 1, 0, np.asarray(shape))
        if np.all(b > a):
            mask[a[0] : b[0], a[1] : b[1], a[2] : b[2]] = False
    return mask


def reachable_in(
    grid: SafeGrid, points: ArrayLike, start: ArrayLike, keep_out: Sequence[BoxLike] = ()
) -> NDArray[np.bool_]:
    """Which ``points (N, 3)`` share a loose component with ``start (3,)``: False proves that no
    leg or chain of legs joins them (True does not promise a path)."""
    p = np.asarray(points, dtype=np.float64).reshape(-1, 3)
    labels = label_nodes(loose_mask(grid, keep_out))
    own = neighbour_labels(labels, grid.node_of(np.asarray(start, dtype=np.float64)))[0]
    own = own[own > 0]
    near = np.linalg.norm(p - np.asarray(start, dtype=np.float64).reshape(1, 3), axis=1)
    out = near <= grid.res / 4.0 + 1e-9  # one motion step: no inner state is checked
    if len(own):
        out |= touches(np.isin(labels, own), grid.node_of(p))
    return out


@dataclass
class LegCheck:
    """The planner-set components of a safe grid: :meth:`may_connect` is False only when
    RRT-Connect cannot join the two points (see the module docstring)."""

    grid: SafeGrid
    labels: NDArray[np.int32]
    build_s: float = 0.0
    _sets: dict[tuple[float, float, float], frozenset[int]] = field(default_factory=dict)

    @classmethod
    def of(cls, grid: SafeGrid) -> LegCheck:
        """Label the planner set of ``grid``."""
        t0 = time.perf_counter()
        code = np.frombuffer(grid.code, dtype=np.uint8).reshape(grid.shape)
        labels = label_nodes(code >= CODE_CHECK)
        return cls(grid, labels, time.perf_counter() - t0)

    def labels_near(self, p: NDArray[np.float64]) -> frozenset[int]:
        """Components touching the 27 nodes around the point ``p (3,)``."""
        key = (float(p[0]), float(p[1]), float(p[2]))
        got = self._sets.get(key)
        if got is None:
            lab = neighbour_labels(self.labels, self.grid.node_of(p))[0]
            got = frozenset(int(v) for v in lab[lab > 0])
            self._sets[key] = got
        return got

    def may_connect(self, a: NDArray[np.float64], b: NDArray[np.float64]) -> bool:
        """False when no RRT-Connect path from ``a (3,)`` to ``b (3,)`` can exist."""
        if float(np.linalg.norm(b - a)) <= self.grid.res / 4.0 + 1e-9:
            return True
        return bool(self.labels_near(a) & self.labels_near(b))


@dataclass
class LazyLegCheck:
    """A :class:`LegCheck` labelled when the first blocked leg asks (a labelling pass over the
    whole grid; most online rounds plan no blocked leg). ``built(seconds)`` is told its cost."""

    make_grid: Callable[[], SafeGrid]
    built: Callable[[float], None] = lambda _s: None
    _check: LegCheck | None = None

    @property
    def check(self) -> LegCheck:
        if self._check is None:
            self._check = LegCheck.of(self.make_grid())
            self.built(self._check.build_s)
        return self._check

    def may_connect(self, a: NDArray[np.float64], b: NDArray[np.float64]) -> bool:
        """:meth:`LegCheck.may_connect`, labelling on first use."""
        return self.check.may_connect(a, b)


def planning_box(
    sm: SiteMap, points: NDArray[np.float64], margin: float = DEFAULT_MARGIN
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """The route stage's planning box of ``points (N, 3)``: their bounds plus ``margin``, clipped
    to the map (one voxel beyond its known voxels), always containing the points."""
    kl, kh = sm.bounds_keys()
    map_lo = (kl - 1) * sm.res
    map_hi = (kh + 2) * sm.res
    lo = np.maximum(points.min(axis=0) - margin, map_lo)
    hi = np.minimum(points.max(axis=0) + margin, map_hi)
    return np.minimum(lo, points.min(axis=0)), np.maximum(hi, points.max(axis=0))


def reachable_points(
    sm: SiteMap,
    points: ArrayLike,
    start: ArrayLike,
    clearance: float,
    z_limits: tuple[float | None, float | None] = (None, None),
    keep_out: Sequence[BoxLike] = (),
    box: tuple[ArrayLike, ArrayLike] | None = None,
) -> NDArray[np.bool_]:
    """Which ``points (N, 3)`` the take-off vertex ``start (3,)`` may reach through safe free space
    (``clearance`` metres from occupied and unknown voxels, the route stage's default rule),
    within the altitude limits ``z_limits`` (map-frame z) and outside ``keep_out``.

    ``box`` (default: :func:`planning_box` of the points and the start) is where legs may go;
    the route stage plans in a box no larger, so a point found unreachable here is unreachable
    there too.

    Raises
    ------
    RouteError
        The box needs more grid nodes than :data:`gatsbi_cli.motion.grid.MAX_NODES`.
    """
    p = np.asarray(points, dtype=np.float64).reshape(-1, 3)
    s = np.asarray(start, dtype=np.float64).reshape(3)
    if len(p) == 0:
        return np.zeros(0, dtype=np.bool_)
    lo, hi = box if box is not None else planning_box(sm, np.vstack([p, s[None, :]]))
    grid = build_safe_grid(sm, lo, hi, clearance, True, z_limits, list(keep_out))
    return reachable_in(grid, p, s, keep_out)


class ViewLimits(Protocol):
    """What :func:`sealed_voxels` reads of a plan's view options."""

    @property
    def min_alt(self) -> float | None: ...

    @property
    def max_alt(self) -> float | None: ...

    @property
    def keep_out(self) -> Sequence[tuple[Sequence[float], Sequence[float]]]: ...


def sealed_voxels(
    sm: SiteMap,
    dv: DenseVoxels,
    mask: NDArray[np.bool_],
    start_of: Callable[[], tuple[ArrayLike, ArrayLike]],
    clearance: float,
    view: ViewLimits,
    alt_ref: float,
) -> NDArray[np.bool_]:
    """Voxels of ``mask`` (over the dense box ``dv``) whose centre the take-off vertex
    ``start_of()[0] (3,)`` cannot reach (:func:`reachable_points`, altitude limits ``view.min_alt``
    / ``view.max_alt`` above ``alt_ref``, keep-out boxes ``view.keep_out``). None when the
    take-off has no clear height (``start_of`` raises :class:`PlanError`; the plan stage stops
    on that error itself, and there is nothing to reach from)."""
    idx = np.argwhere(mask)
    out = np.zeros(mask.shape, dtype=np.bool_)
    if len(idx) == 0:
        return out
    try:
        start = start_of()[0]
    except PlanError:
        return out
    z_lo = None if view.min_alt is None else alt_ref + float(view.min_alt)
    z_hi = None if view.max_alt is None else alt_ref + float(view.max_alt)
    ok = reachable_points(sm, dv.centers(idx), start, clearance, (z_lo, z_hi), view.keep_out)
    bad = idx[~ok]
    out[bad[:, 0], bad[:, 1], bad[:, 2]] = True
    return out

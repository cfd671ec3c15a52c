"""The tour order of a route and its optimal split into sorties (see :mod:`.sorties`).

:class:`~gatsbi_cli.mission.flight_time.FlightModel` is the flight-time rule (stop at every
photo point, the report's and the simulator's); :func:`segment_costs` the seconds of every
contiguous run of photos flown as one sortie; :func:`split_order` the least-time split within a
budget (a DP over the split points, :func:`cover_table`); :func:`partition` the split into K
contiguous parts minimising the longest part.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from gatsbi_cli.errors import MissionError, UsageError
from gatsbi_cli.mission.flight_time import FlightModel
from gatsbi_cli.mission.route_io import RouteData

# ------------------------------------------------------------------------------ the tour order


@dataclass
class TourOrder:
    """The route's photos in tour order with the route's own flown legs.

    home: ``(3,)`` take-off waypoint; photos: ``(n, 3)``; wp: waypoint index of each photo;
    inner: ``(n-1,)`` flown length from photo k to k+1, inner_up / inner_down ``(n-1,)`` the
    metres it climbs and descends; out0 / back: flown length take-off -> first photo and last
    photo -> land; climb_m: take-off waypoint above the launch point.
    """

    home: NDArray[np.float64]
    photos: NDArray[np.float64]
    wp: list[int]
    inner: NDArray[np.float64]
    inner_up: NDArray[np.float64]
    inner_down: NDArray[np.float64]
    out0: float
    back: float
    climb_m: float
    flown_m: float

    @property
    def n(self) -> int:
        return len(self.photos)


def plen(p: NDArray[np.float64]) -> float:
    """Length (m) of the polyline ``p (N, 3)``."""
    return float(np.linalg.norm(np.diff(p, axis=0), axis=1).sum()) if len(p) > 1 else 0.0


def tour_order(rd: RouteData, launch: tuple[float, float, float]) -> TourOrder:
    """Read the photo order and flown legs of ``rd`` (launch = map-frame launch point)."""
    wp = rd.photo_indices
    if not wp:
        raise MissionError(f"route {rd.source!r} has no photo points; nothing to split")
    pos = rd.positions
    pairs = list(zip(wp[:-1], wp[1:], strict=True))
    inner = np.array([plen(pos[a : b + 1]) for a, b in pairs])
    dz = np.diff(pos[:, 2])
    up = np.array([np.maximum(dz[a:b], 0.0).sum() for a, b in pairs])
    down = np.array([np.maximum(-dz[a:b], 0.0).sum() for a, b in pairs])
    return TourOrder(
        home=pos[0].copy(),
        photos=pos[wp].copy(),
        wp=list(wp),
        inner=inner.reshape(-1),
        inner_up=up.reshape(-1),
        inner_down=down.reshape(-1),
        out0=plen(pos[: wp[0] + 1]),
        back=plen(pos[wp[-1] :]),
        climb_m=float(pos[0, 2] - launch[2]),
        flown_m=plen(pos),
    )


def leg_estimates(t: TourOrder) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Out (take-off -> photo k) and back (photo k -> take-off) lengths ``(n,)``: straight lines,
    except the route's own first and last legs."""
    d = np.linalg.norm(t.photos - t.home[None, :], axis=1)
    out, back = d.copy(), d.copy()
    out[0] = max(out[0], t.out0)
    back[-1] = max(back[-1], t.back)
    return out, back


def segment_costs(
    t: TourOrder, model: FlightModel, out: NDArray[np.float64], back: NDArray[np.float64]
) -> NDArray[np.float64]:
    """``C (n, n)``: seconds of the sortie serving photos ``i..j`` in order (inf for j < i):
    the climb, the run take-off -> photo i, the route's runs i -> ... -> j (a stop at every
    photo), the run j -> take-off, the descent, one hold per photo (``model``'s rule)."""
    n = t.n
    legs = [model.run_s(*v) for v in zip(t.inner, t.inner_up, t.inner_down, strict=True)]
    cum = np.concatenate([[0.0], np.cumsum(legs)])  # cum[k] = seconds from photo 0 to photo k
    dz = t.photos[:, 2] - t.home[2]
    up, down = np.maximum(dz, 0.0), np.maximum(-dz, 0.0)
    out_s = np.array([model.run_s(d, u, w) for d, u, w in zip(out, up, down, strict=True)])
    back_s = np.array([model.run_s(d, w, u) for d, u, w in zip(back, up, down, strict=True)])
    i = np.arange(n)[:, None]
    j = np.arange(n)[None, :]
    c = out_s[:, None] + (cum[None, :] - cum[:, None]) + back_s[None, :]
    c = c + model.climb_s(t.climb_m) + (j - i + 1) * model.hold_s
    return np.where(j >= i, c, np.inf)


# ------------------------------------------------------------------------------------ splitting


def cover_table(
    c: NDArray[np.float64], budget: float, starts: int | None = None
) -> tuple[NDArray[np.float64], NDArray[np.int64]]:
    """``G (A, n+1)``: least total seconds to serve photos ``a..k-1`` with sorties each within
    ``budget`` (G[a, a] = 0), for the first ``A = starts`` (default n) start positions, and the
    start of the last sortie of each optimum. A DP over split points, vectorised over ``a``."""
    n = c.shape[0]
    a_n = n if starts is None else starts
    cc = np.where(c <= budget, c, np.inf)
    g = np.full((a_n, n + 1), np.inf)
    last = np.full((a_n, n + 1), -1, dtype=np.int64)
    rows = np.arange(a_n)
    g[rows, rows] = 0.0
    for b in range(n):
        # sortie i..b after covering a..i-1, for every a at once
        tot = g[:, : b + 1] + cc[: b + 1, b][None, :]
        k = np.argmin(tot, axis=1)
        g[:, b + 1] = tot[rows, k]
        last[:, b + 1] = k
        if b + 1 < a_n:  # the empty cover of a start further on stays free
            g[b + 1, b + 1] = 0.0
            last[b + 1, b + 1] = -1
    return g, last


def _unwind(last: NDArray[np.int64], a: int, end: int) -> list[tuple[int, int]]:
    segs = []
    k = end
    while k > a:
        i = int(last[a, k])
        segs.append((i, k - 1))
        k = i
    return segs[::-1]


def split_order(c: NDArray[np.float64], budget: float) -> list[tuple[int, int]]:
    """Optimal split of photos ``0..n-1`` into sorties ``[(i, j), ...]`` (inclusive) each within
    ``budget`` seconds, least total time. Raises :class:`MissionError` when none exists."""
    g, last = cover_table(c, budget, starts=1)
    if not math.isfinite(g[0, -1]):
        raise MissionError("no split of the tour fits the endurance")
    return _unwind(last, 0, c.shape[0])


def partition(
    c: NDArray[np.float64] | list[NDArray[np.float64]], budget: float, k: int
) -> list[list[tuple[int, int]]]:
    """Photos ``0..n-1`` cut into ``k`` contiguous non-empty parts, each split into sorties,
    minimising the longest part's total time (ties: the least total). Returns the sorties per
    part. ``c``: one cost matrix for all drones, or one per drone (drones taking off at different
    points; part ``m`` is flown by drone ``m``)."""
    cs = list(c) if isinstance(c, list) else [c] * k
    n = cs[0].shape[0]
    if k > n:
        raise UsageError(f"--drones {k} is more than the route's {n} photos")
    tables = [cover_table(cm, budget) for cm in cs] if isinstance(c, list) else []
    if not tables:
        tables = [cover_table(cs[0], budget)] * k
    g_full = np.full((k, n + 1, n + 1), np.inf)
    for m, (g, _) in enumerate(tables):
        g_full[m, :n] = g
    # h[m, b]: best (max, sum) over m parts covering 0..b-1
    h = np.full((k + 1, n + 1), np.inf)
    hs = np.full((k + 1, n + 1), np.inf)
    cut = np.full((k + 1, n + 1), -1, dtype=np.int64)
    h[0, 0] = hs[0, 0] = 0.0
    for m in range(1, k + 1):
        for b in range(m, n + 1):
            a = np.arange(m - 1, b)
            mx = np.maximum(h[m - 1, a], g_full[m - 1, a, b])
            sm = hs[m - 1, a] + g_full[m - 1, a, b]
            best = np.min(mx)
            if not math.isfinite(best):
                continue
            ok = np.flatnonzero(mx <= best * (1 + 1e-12))
            w = ok[np.argmin(sm[ok])]
            h[m, b], hs[m, b], cut[m, b] = best, sm[w], a[w]
    if not math.isfinite(h[k, n]):
        raise MissionError("no split of the tour fits the endurance")
    parts = []
    b = n
    for m in range(k, 0, -1):
        a_ = int(cut[m, b])
        parts.append(_unwind(tables[m - 1][1], a_, b))
        b = a_
    return parts[::-1]

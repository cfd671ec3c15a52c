"""Routing one sortie (see :mod:`.sorties`): the :class:`SortieRouter` interface and
:class:`MapRouter`, which re-orders a sortie's photos with the GTSP solver and routes it
collision-free with the route stage on the site map (falling back to the tour order)."""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any, Protocol, cast

import numpy as np
from numpy.typing import NDArray

from gatsbi_cli.errors import RouteError
from gatsbi_cli.mission.flight_time import FlightModel
from gatsbi_cli.mission.route_io import RouteData
from gatsbi_cli.mission.sortie_split import TourOrder, plen

if TYPE_CHECKING:
    from gatsbi_cli.sitemap import SiteMap


@dataclass
class RoutedSortie:
    """A sortie's flight: ``route`` (a ``gatsbi-route`` body starting and ending at the take-off),
    its photo indices into the tour order, in flown order, and its flown length."""

    route: dict[str, Any]
    order: list[int]
    flown_m: float
    how: str  # "re-optimised" | "tour order"

    def time_s(self, model: FlightModel, climb_m: float) -> float:
        """Seconds of the sortie by ``model`` (a stop at every photo; ``climb_m``: take-off
        waypoint above the launch point)."""
        wps = self.route["waypoints"]
        pts = np.array([w["position"] for w in wps], dtype=np.float64).reshape(-1, 3)
        photos = [i for i, w in enumerate(wps) if w["kind"] == "photo"]
        return model.flight_s(pts, photos, climb_m)


class SortieRouter(Protocol):
    """Turns photos ``idx`` (indices into the tour order) into a collision-free sortie."""

    def route(self, t: TourOrder, rd: RouteData, idx: list[int]) -> RoutedSortie: ...


def _wp(p: Any, kind: str, src: RouteData | None = None, i: int | None = None) -> dict[str, Any]:
    w: dict[str, Any] = {
        "position": [float(v) for v in p],
        "kind": kind,
        "yaw": None,
        "pitch": None,
        "vertex": None,
        "target": None,
    }
    if src is not None and i is not None:
        w["yaw"] = float(src.yaw[i])
        w["pitch"] = float(src.pitch[i])
        w["vertex"] = src.vertex[i]
        tg = src.targets[i]
        w["target"] = None if tg is None else [float(v) for v in tg]
    return w


@dataclass
class _SortieInput:
    """What ``route_tour`` needs of a plan, for one sortie (vertex 0 = the take-off)."""

    instance: Any
    meta: dict[str, Any]


class MapRouter:
    """Sorties routed on the site map with the route stage's own rules.

    The order of each sortie is re-optimised by the GTSP solver (start: the tour order; costs:
    straight lines, the route's flown lengths between tour neighbours), then ``route_tour`` plans
    every leg with the route's clearance rule and checks the result independently. Should the
    planner lose a photo (no leg found within its time), the sortie is flown in tour order along
    the route's own legs, with only the legs to and from the take-off planned, and checked with
    :func:`gatsbi_cli.motion.safety.check_route`.
    """

    def __init__(
        self,
        sm: SiteMap,
        route_params: Mapping[str, object],
        seed: int = 1,
        progress: Callable[[str], None] | None = None,
        keep_out: Sequence[Sequence[Sequence[float]]] | None = None,
    ) -> None:
        self.sm = sm
        self.p: dict[str, Any] = dict(route_params)
        if self.p.get("clearance") is None and sm is not None:
            from gatsbi_cli.clearance import default_clearance

            self.p["clearance"] = default_clearance(sm.res)
        self.keep_out = [(tuple(b[0]), tuple(b[1])) for b in keep_out or []]
        self.seed = seed
        self.say = progress or (lambda _m: None)

    def _config(self) -> Any:
        from gatsbi_cli.motion import RouteConfig

        p = self.p
        return RouteConfig(
            dd=float(p.get("dd", 1.25)),
            clearance=p.get("clearance"),
            planner_time=float(p.get("planner_time", 0.5)),
            leg_planner=str(p.get("leg_planner", "grid")),
            seed=self.seed,
            unknown_is_obstacle=bool(p.get("unknown_is_obstacle", True)),
            unknown_clearance=p.get("unknown_clearance"),
            max_iterations=int(p.get("max_iterations", 10)),
            min_alt=p.get("min_alt"),
            max_alt=p.get("max_alt"),
            solve_mode="fast",
        )

    def _plan(self, t: TourOrder, rd: RouteData, idx: list[int]) -> Any:
        from gatsbi_cli.gtsp import GtspInstance

        pos = np.vstack([t.home[None, :], t.photos[idx]])
        n = len(pos)
        d = np.linalg.norm(pos[:, None, :] - pos[None, :, :], axis=2)
        for a in range(len(idx) - 1):  # tour neighbours: the length the route really flew
            if idx[a + 1] == idx[a] + 1:
                f = max(d[a + 1, a + 2], float(t.inner[idx[a]]))
                d[a + 1, a + 2] = d[a + 2, a + 1] = f
        mat = np.floor(100.0 * d + 0.5).astype(np.int64)
        inst = GtspInstance("sortie", n, [np.array([v]) for v in range(n)], "EXPLICIT", matrix=mat)
        src = [t.wp[k] for k in idx]
        targets: list[list[float] | None] = [None]
        targets += [None if (g := rd.targets[i]) is None else list(g) for i in src]
        meta = {
            "frame": rd.frame,
            "home": rd.home.to_json() if rd.home else None,
            "start_vertex": 0,
            "cost_unit": "cm",
            "view": {
                "clearance": self.p.get("clearance"),
                "min_alt": self.p.get("min_alt"),
                "max_alt": self.p.get("max_alt"),
                "alt_reference_z": self.p.get("alt_reference_z"),
                "keep_out": [[list(a), list(b)] for a, b in self.keep_out],
            },
            "vertices": {
                "position": pos.tolist(),
                "cluster": list(range(n)),
                "kind": ["start"] + ["view"] * (n - 1),
                "yaw": [0.0] + [float(rd.yaw[i]) for i in src],
                "pitch": [0.0] + [float(rd.pitch[i]) for i in src],
                "target": targets,
            },
        }

        return _SortieInput(inst, meta)

    def route(self, t: TourOrder, rd: RouteData, idx: list[int]) -> RoutedSortie:
        from gatsbi_cli.gtsp import solve
        from gatsbi_cli.motion import route_tour

        plan = self._plan(t, rd, idx)
        n = len(idx) + 1
        tour = list(range(n))
        if n > 3:
            tour = list(
                solve(plan.instance, mode="fast", seed=max(self.seed, 1), init_tour=tour).tour
            )
        cfg = self._config()
        try:
            r = route_tour(self.sm, plan, tour, cfg, progress=self.say)
        except RouteError as exc:
            self.say(
                f"sortie of photos {idx[0] + 1}..{idx[-1] + 1}: re-optimised routing failed ({exc})"
            )
            return self._tour_order(t, rd, idx, cfg)
        sub = [int(w["vertex"]) for w in r.photos() if w["vertex"] is not None]
        if sorted(sub) != list(range(1, n)):
            self.say(
                f"sortie of photos {idx[0] + 1}..{idx[-1] + 1}: the planner lost "
                f"{n - 1 - len(sub)} photo(s); flying it in tour order on the route's legs"
            )
            return self._tour_order(t, rd, idx, cfg)
        order = [idx[v - 1] for v in sub]
        body = r.to_json()
        for w in body["waypoints"]:
            if w["kind"] == "photo":
                w["vertex"] = rd.vertex[t.wp[idx[int(w["vertex"]) - 1]]]
            elif w["kind"] in ("takeoff", "land"):
                w["vertex"] = rd.vertex[0]
        return RoutedSortie(body, order, float(r.summary["flown_length_m"]), "re-optimised")

    def _leg(self, t: TourOrder, rd: RouteData, k: int, cfg: Any) -> NDArray[np.float64]:
        """Planned polyline take-off -> photo k (reverse it for the way back)."""
        from gatsbi_cli.motion import route_tour

        r = route_tour(self.sm, self._plan(t, rd, [k]), [0, 1], cfg, progress=self.say)
        if not r.photos():
            raise RouteError(
                f"no collision-free leg from the take-off to photo {k + 1} at "
                f"{t.photos[k].round(2).tolist()}; raise --planner-time of 'gatsbi route'"
            )
        pts = r.positions()
        i = next(n for n, w in enumerate(r.waypoints) if w["kind"] == "photo")
        return pts[: i + 1]

    def _tour_order(self, t: TourOrder, rd: RouteData, idx: list[int], cfg: Any) -> RoutedSortie:
        from gatsbi_cli.motion import Route, check_route

        out = self._leg(t, rd, idx[0], cfg)
        back = self._leg(t, rd, idx[-1], cfg)[::-1]
        wps = [_wp(out[0], "takeoff")] + [_wp(p, "path") for p in out[1:-1]]
        for a, k in enumerate(idx):
            i = t.wp[k]
            wps.append(_wp(rd.positions[i], "photo", rd, i))
            if a + 1 < len(idx):
                j = t.wp[idx[a + 1]]
                wps += [_wp(rd.positions[q], "path") for q in range(i + 1, j)]
        wps += [_wp(p, "path") for p in back[1:-1]] + [_wp(back[-1], "land")]
        wps[0]["vertex"] = wps[-1]["vertex"] = rd.vertex[0]
        home = rd.home.to_json() if rd.home else None
        route = Route(rd.frame, home, dict(rd.params), cast(Any, wps))
        p = self.p
        rep = check_route(
            route,
            self.sm,
            float(p["clearance"]),
            bool(p.get("unknown_is_obstacle", True)),
            self.keep_out,
            p.get("unknown_clearance"),
        )
        if not rep.ok:
            raise RouteError(
                f"sortie of photos {idx[0] + 1}..{idx[-1] + 1} fails the safety check: {rep.message()}"
            )
        flown = plen(route.positions())
        route.summary = {
            "flown_length_m": round(flown, 3),
            "min_clearance_m": round(rep.min_clearance_m, 4),
        }
        return RoutedSortie(route.to_json(), list(idx), flown, "tour order")

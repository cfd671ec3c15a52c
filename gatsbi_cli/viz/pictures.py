"""Headless report pictures (matplotlib, Agg canvas; imported only when drawing).

Top view (x-y, north up) and a side view square to the bridge's own axis (the principal axis of its
voxels in x-y, so a bridge headed anywhere is seen square-on). The ground is a faint height
shading (lighter = lower), other obstacles grey, the map's bridge voxels faint blue, the plan's
inspection cells coloured by state - photographed by the route (green), inspectable but not
photographed (orange), uninspectable (red), already inspected in the map (V_BI, purple) - the
route, each photo point as a dot with a short arrow along its camera axis, the take-off on the
ground, a scale bar, a north arrow and, when the map is geo-referenced, latitude/longitude ticks.
"""

from __future__ import annotations

import math
import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import NDArray

from gatsbi_cli.geo import GeoHome
from gatsbi_cli.sitemap import CLASS_BRIDGE, CLASS_INSPECTED, SiteMap, centers_of

if TYPE_CHECKING:
    from matplotlib.figure import Figure

    from gatsbi_cli.documents import PlanMeta
    from gatsbi_cli.route_file import RouteData

STATE_COLORS = {
    "photographed": "#2ca02c",
    "inspectable": "#ff7f0e",
    "uninspectable": "#d62728",
    "inspected before": "#9467bd",
}
#: Ground shading from the lowest to the highest ground in view.
GROUND_LOW = "#f3f0ea"
GROUND_HIGH = "#d3cbbb"
OBSTACLE_COLOR = "#8c8c8c"
BRIDGE_COLOR = "#9ecae1"
PHOTO_COLOR = "#a0157a"
ROUTE_COLOR = "#1f3b73"
#: Obstacle voxels this close above the lowest one of their x-y column count as ground (m).
GROUND_BAND_M = 1.0


@dataclass
class Scene:
    """What the pictures show; every array ``(N, 3)`` float64 in the map frame.

    ``takeoff``: the take-off point on the ground ``(3,)`` (None: the route's first point);
    ``home``: the geo-reference for latitude/longitude ticks (None: none drawn).
    """

    obstacles: NDArray[np.float64] = field(default_factory=lambda: np.zeros((0, 3)))
    ground: NDArray[np.float64] = field(default_factory=lambda: np.zeros((0, 3)))
    bridge: NDArray[np.float64] = field(default_factory=lambda: np.zeros((0, 3)))
    inspected_before: NDArray[np.float64] = field(default_factory=lambda: np.zeros((0, 3)))
    photographed: NDArray[np.float64] = field(default_factory=lambda: np.zeros((0, 3)))
    inspectable: NDArray[np.float64] = field(default_factory=lambda: np.zeros((0, 3)))
    uninspectable: NDArray[np.float64] = field(default_factory=lambda: np.zeros((0, 3)))
    route: NDArray[np.float64] = field(default_factory=lambda: np.zeros((0, 3)))
    photos: NDArray[np.float64] = field(default_factory=lambda: np.zeros((0, 3)))
    photo_yaw: NDArray[np.float64] = field(default_factory=lambda: np.zeros(0))
    photo_pitch: NDArray[np.float64] = field(default_factory=lambda: np.zeros(0))
    takeoff: NDArray[np.float64] | None = None
    home: GeoHome | None = None
    res: float = 0.5
    inspect_res: float = 1.0
    title: str = ""


def split_ground(
    keys: NDArray[np.int64], res: float, band_m: float = GROUND_BAND_M
) -> NDArray[np.bool_]:
    """Which voxel keys ``(N, 3)`` are ground: within ``band_m`` above the lowest voxel of their
    x-y column (the terrain the LiDAR saw first from above)."""
    if len(keys) == 0:
        return np.zeros(0, dtype=bool)
    k = np.asarray(keys, dtype=np.int64)
    _, col = np.unique(k[:, :2], axis=0, return_inverse=True)
    col = col.reshape(-1)
    low = np.full(int(col.max()) + 1, np.iinfo(np.int64).max, dtype=np.int64)
    np.minimum.at(low, col, k[:, 2])
    return np.asarray((k[:, 2] - low[col]) * res < band_m - 1e-9)


def bridge_axis(points: NDArray[np.float64]) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Centre ``(2,)`` and unit direction ``(2,)`` of the principal axis of ``points`` in x-y.

    The direction points east-ward (x > 0, or +y when exactly north-south); fewer than two
    points or no dominant direction (a round footprint) give the x axis.
    """
    p = np.asarray(points, dtype=np.float64).reshape(-1, 3)[:, :2]
    if len(p) < 2:
        return (p.mean(axis=0) if len(p) else np.zeros(2)), np.array([1.0, 0.0])
    c = p.mean(axis=0)
    w, v = np.linalg.eigh(np.cov((p - c).T))
    if w[1] <= 0 or w[0] / w[1] > 0.9:
        return c, np.array([1.0, 0.0])
    u = v[:, 1] / np.linalg.norm(v[:, 1])
    if u[0] < -1e-12 or (abs(u[0]) <= 1e-12 and u[1] < 0):
        u = -u
    return c, u


def heading_deg(u: NDArray[np.float64]) -> float:
    """Compass heading (degrees clockwise from north, 0..360) of the ENU direction ``u``."""
    return float((90.0 - math.degrees(math.atan2(u[1], u[0]))) % 360.0)


def nice_length(span_m: float) -> float:
    """A round scale-bar length (1, 2 or 5 x 10^k metres) near a fifth of ``span_m``."""
    target = max(span_m / 5.0, 1e-3)
    k = math.floor(math.log10(target))
    best = 1.0
    for m in (1.0, 2.0, 5.0, 10.0):
        if m * 10**k <= target * 1.5:
            best = m
    return float(best * 10**k)


def scene_from(
    sm: SiteMap | None, plan_meta: PlanMeta | None, route: RouteData | None, title: str = ""
) -> Scene:
    """Collect a :class:`Scene` from a segmented map, a plan sidecar body and a RouteData."""
    sc = Scene(title=title)
    if sm is not None:
        assert sm.classes is not None
        occ = sm.occupied
        sc.res = sm.res
        cls = sm.classes
        okeys = sm.keys[occ & (cls != CLASS_BRIDGE) & (cls != CLASS_INSPECTED)]
        g = split_ground(okeys, sm.res)
        sc.ground = centers_of(okeys[g], sm.res)
        sc.obstacles = centers_of(okeys[~g], sm.res)
        sc.bridge = centers_of(sm.keys[occ & (cls == CLASS_BRIDGE)], sm.res)
        sc.inspected_before = centers_of(sm.keys[occ & (cls == CLASS_INSPECTED)], sm.res)
        sc.home = sm.home
    photographed_clusters: set[int] = set()
    if route is not None:
        sc.route = np.asarray(route.positions, dtype=np.float64).reshape(-1, 3)
        ph = route.photo_indices
        sc.photos = sc.route[ph]
        sc.photo_yaw = np.asarray(route.yaw)[ph]
        sc.photo_pitch = np.asarray(route.pitch)[ph]
        if route.takeoff_ground is not None:
            sc.takeoff = np.asarray(route.takeoff_ground, dtype=np.float64)
        if sc.home is None and getattr(route, "home", None) is not None:
            sc.home = route.home
        if plan_meta is not None:
            cl = plan_meta.get("vertices", {}).get("cluster", [])
            for i in ph:
                v = route.vertex[i]
                if v is not None and 0 <= v < len(cl):
                    photographed_clusters.add(int(cl[v]))
    if plan_meta is not None:
        cent = np.asarray(
            plan_meta.get("clusters", {}).get("center", []), dtype=np.float64
        ).reshape(-1, 3)
        kinds = plan_meta.get("clusters", {}).get("kind", [])
        view_idx = [k for k in range(len(cent)) if k < len(kinds) and kinds[k] != "start"]
        shot = [k for k in view_idx if k in photographed_clusters]
        missed = [k for k in view_idx if k not in photographed_clusters]
        sc.photographed = cent[shot] if route is not None else np.zeros((0, 3))
        sc.inspectable = cent[missed] if route is not None else cent[view_idx]
        un = [u.get("center") for u in plan_meta.get("uninspectable", []) if isinstance(u, dict)]
        sc.uninspectable = np.asarray(un, dtype=np.float64).reshape(-1, 3)
        view = plan_meta.get("view", {})
        ir = view.get("inspect_res")
        sc.inspect_res = float(ir) if ir else float(plan_meta.get("res", sc.res))
        tg = plan_meta.get("takeoff_ground")
        if sc.takeoff is None and tg:
            sc.takeoff = np.asarray(tg, dtype=np.float64)
    if sc.takeoff is None and len(sc.route):
        sc.takeoff = sc.route[0].copy()
    return sc


@dataclass
class View:
    """A picture's frame: picture coordinates ``(u, v)`` of map points, names and extent."""

    name: str
    title: str
    xlabel: str
    ylabel: str
    origin: NDArray[np.float64]  # (3,) map point at u = v = 0 (side view: the bridge centre)
    axis: NDArray[np.float64]  # (2,) unit x-y direction of u (top: +x)
    top: bool

    def uv(self, p: NDArray[np.float64]) -> NDArray[np.float64]:
        """``(N, 2)`` picture coordinates of map points ``(N, 3)``."""
        p = np.asarray(p, dtype=np.float64).reshape(-1, 3)
        if self.top:
            return p[:, :2].copy()
        d = p[:, :2] - self.origin[:2]
        return np.column_stack([d @ self.axis, p[:, 2]])

    def depth(self, p: NDArray[np.float64]) -> NDArray[np.float64]:
        """Distance across the picture plane (side view: across the bridge; top: z)."""
        p = np.asarray(p, dtype=np.float64).reshape(-1, 3)
        if self.top:
            return p[:, 2].copy()
        n = np.array([-self.axis[1], self.axis[0]])
        return np.asarray((p[:, :2] - self.origin[:2]) @ n)

    def dirs(self, d: NDArray[np.float64]) -> NDArray[np.float64]:
        """Picture components ``(N, 2)`` of map-frame directions ``(N, 3)``."""
        if self.top:
            return d[:, :2].copy()
        return np.column_stack([d[:, :2] @ self.axis, d[:, 2]])


def views(sc: Scene) -> list[View]:
    """The top view and the side view along the bridge axis."""
    pts = (
        sc.bridge
        if len(sc.bridge)
        else np.vstack(
            [sc.inspected_before, sc.route, sc.photographed, sc.inspectable, sc.uninspectable]
        )
    )
    c, u = bridge_axis(pts)
    hd = heading_deg(u)
    look = (hd - 90.0) % 360.0  # u to the right, z up: the viewer looks to the axis' left
    origin = np.array([c[0], c[1], 0.0])
    return [
        View(
            "top",
            "top view (north up)",
            "x (east) [m]",
            "y (north) [m]",
            np.zeros(3),
            np.array([1.0, 0.0]),
            True,
        ),
        View(
            "side",
            f"side view square to the bridge axis (axis heading {hd:.0f}\N{DEGREE SIGN}, "
            f"looking {look:.0f}\N{DEGREE SIGN})",
            f"along the bridge, towards {hd:.0f}\N{DEGREE SIGN} [m]",
            "z [m]",
            origin,
            u,
            False,
        ),
    ]


def _extent(
    sc: Scene, view: View, margin: float = 4.0
) -> tuple[NDArray[np.float64], NDArray[np.float64], tuple[float, float]]:
    """Picture box ``lo, hi (2,)`` and the depth range kept (points outside are not drawn)."""
    parts = [
        a
        for a in (
            sc.bridge,
            sc.inspected_before,
            sc.photographed,
            sc.inspectable,
            sc.uninspectable,
            sc.route,
        )
        if len(a)
    ]
    if sc.takeoff is not None:
        parts.append(sc.takeoff.reshape(1, 3))
    if not parts:
        parts = (
            [sc.obstacles]
            if len(sc.obstacles)
            else [sc.ground]
            if len(sc.ground)
            else [np.zeros((1, 3))]
        )
    pts = np.vstack(parts)
    q = view.uv(pts)
    dep = view.depth(pts)
    return (
        q.min(axis=0) - margin,
        q.max(axis=0) + margin,
        (float(dep.min()) - margin, float(dep.max()) + margin),
    )


def _inside(
    view: View,
    pts: NDArray[np.float64],
    lo: NDArray[np.float64],
    hi: NDArray[np.float64],
    dep: tuple[float, float],
) -> NDArray[np.bool_]:
    """Which points fall in the picture box (and, in the side view, the depth range)."""
    if len(pts) == 0:
        return np.zeros(0, dtype=bool)
    q = view.uv(pts)
    keep = np.all((q >= lo) & (q <= hi), axis=1)
    if not view.top:
        d = view.depth(pts)
        keep &= (d >= dep[0]) & (d <= dep[1])
    return np.asarray(keep)


def _cells(q: NDArray[np.float64], res: float) -> NDArray[np.float64]:
    """Unique picture cells of projected points (fewer markers to draw)."""
    if len(q) == 0:
        return np.zeros((0, 2))
    u = np.unique(np.floor(q / res).astype(np.int64), axis=0)
    return (u.astype(np.float64) + 0.5) * res


def _draw_ground(
    ax: Any, sc: Scene, view: View, lo: Any, hi: Any, dep: tuple[float, float]
) -> None:
    from matplotlib.colors import LinearSegmentedColormap

    if len(sc.ground) == 0:
        return
    cmap = LinearSegmentedColormap.from_list("ground", [GROUND_LOW, GROUND_HIGH])
    res = sc.res
    keep = _inside(view, sc.ground, lo, hi, dep)
    if not keep.any():
        return
    q = view.uv(sc.ground[keep])
    if view.top:
        z = sc.ground[keep, 2]
        ij = np.floor((q - lo) / res).astype(np.int64)
        shape = (
            int(math.ceil((hi[1] - lo[1]) / res)) + 1,
            int(math.ceil((hi[0] - lo[0]) / res)) + 1,
        )
        img = np.full(shape, np.nan)
        flat = ij[:, 1] * shape[1] + ij[:, 0]
        top = np.full(shape[0] * shape[1], -np.inf)
        np.maximum.at(top, flat, z)
        ok = np.isfinite(top)
        img.reshape(-1)[ok] = top[ok]
        vmin, vmax = float(np.nanmin(img)), float(np.nanmax(img))
        ax.imshow(
            img,
            origin="lower",
            extent=(lo[0], lo[0] + shape[1] * res, lo[1], lo[1] + shape[0] * res),
            cmap=cmap,
            vmin=vmin,
            vmax=vmax if vmax > vmin else vmin + 1.0,
            interpolation="nearest",
            zorder=0,
        )
    else:
        b = np.floor((q[:, 0] - lo[0]) / res).astype(np.int64)
        nb = int(b.max()) + 1
        top = np.full(nb, -np.inf)
        np.maximum.at(top, b, q[:, 1] + 0.5 * res)
        s = lo[0] + (np.arange(nb) + 0.5) * res
        ok = np.isfinite(top)
        ax.fill_between(s[ok], lo[1], top[ok], step="mid", color=GROUND_HIGH, lw=0, zorder=0)
    ax.fill_between(
        [], [], color=GROUND_HIGH, label="ground (darker = higher)" if view.top else "ground"
    )


def _draw(
    ax: Any, sc: Scene, view: View, lo: Any, hi: Any, dep: tuple[float, float], pt_per_m: float
) -> None:
    span = float(max(hi[0] - lo[0], hi[1] - lo[1]))
    ms = max(1.0, sc.res * pt_per_m) ** 2 * 0.9  # marker area ~ one voxel (points^2)
    mi = max(ms, (sc.inspect_res * pt_per_m) ** 2 * 0.45)
    _draw_ground(ax, sc, view, lo, hi, dep)
    ob = _cells(view.uv(sc.obstacles[_inside(view, sc.obstacles, lo, hi, dep)]), sc.res)
    if len(ob):
        ax.scatter(
            ob[:, 0],
            ob[:, 1],
            s=ms,
            c=OBSTACLE_COLOR,
            marker="s",
            linewidths=0,
            label="obstacle",
            zorder=1,
        )
    br = _cells(view.uv(sc.bridge), sc.res)
    if len(br):
        ax.scatter(
            br[:, 0],
            br[:, 1],
            s=ms,
            c=BRIDGE_COLOR,
            marker="s",
            linewidths=0,
            label="bridge voxel",
            zorder=2,
        )
    layers = (  # drawn in this order: the rarer states on top
        ("inspected before", sc.inspected_before, ms),
        ("photographed", sc.photographed, mi),
        ("inspectable", sc.inspectable, mi),
        ("uninspectable", sc.uninspectable, mi),
    )
    for name, pts, size in layers:
        if len(pts):
            q = view.uv(pts)
            ax.scatter(
                q[:, 0],
                q[:, 1],
                s=size,
                c=STATE_COLORS[name],
                marker="s",
                linewidths=0,
                label=f"{name} ({len(pts)})",
                zorder=3,
            )
    if len(sc.route):
        q = view.uv(sc.route)
        ax.plot(
            q[:, 0], q[:, 1], "-", color=ROUTE_COLOR, lw=0.7, alpha=0.8, label="route", zorder=4
        )
    if len(sc.photos):
        c, s = np.cos(sc.photo_yaw), np.sin(sc.photo_yaw)
        cp, sp = np.cos(np.radians(sc.photo_pitch)), np.sin(np.radians(sc.photo_pitch))
        d = view.dirs(np.column_stack([c * cp, s * cp, sp]))  # camera axis in the picture
        q = view.uv(sc.photos)
        L = min(max(0.6 * sc.inspect_res, 0.012 * span), 0.03 * span)
        ax.quiver(
            q[:, 0], q[:, 1], d[:, 0] * L, d[:, 1] * L,
            angles="xy", scale_units="xy", scale=1, color=PHOTO_COLOR,
            width=0.0012, headwidth=4, headlength=4, headaxislength=3.5, zorder=5,
        )  # fmt: skip
        ax.scatter(
            q[:, 0],
            q[:, 1],
            s=3,
            c=PHOTO_COLOR,
            linewidths=0,
            zorder=5,
            label=f"photo point + camera axis ({len(sc.photos)})",
        )
    if sc.takeoff is not None:
        t = view.uv(sc.takeoff.reshape(1, 3))[0]
        ax.plot(
            t[0], t[1], "^", color="k", mec="w", mew=0.8, ms=8, label="take-off (ground)", zorder=7
        )
    ax.set_xlabel(view.xlabel)
    ax.set_ylabel(view.ylabel)
    ax.set_xlim(lo[0], hi[0])
    ax.set_ylim(lo[1], hi[1])
    ax.set_aspect("equal")
    ax.grid(True, lw=0.3, alpha=0.4)
    _scale_bar(ax, float(hi[0] - lo[0]))
    if view.top:
        _north_arrow(ax)
        if sc.home is not None:
            _geo_ticks(ax, sc.home, lo, hi)


def _scale_bar(ax: Any, span_m: float) -> float:
    from mpl_toolkits.axes_grid1.anchored_artists import AnchoredSizeBar

    length = nice_length(span_m)
    bar = AnchoredSizeBar(
        ax.transData,
        length,
        f"{length:g} m",
        "lower left",
        pad=0.5,
        sep=3,
        frameon=True,
        size_vertical=0,
        fontproperties={"size": 8},
    )
    bar.patch.set_alpha(0.8)
    bar.patch.set_edgecolor("none")
    bar.set_zorder(8)
    bar.set_gid("scale bar")
    ax.add_artist(bar)
    return length


def _north_arrow(ax: Any) -> None:
    """Map frame is ENU: north is +y, straight up in the top view."""
    ax.annotate(
        "N", xy=(0.96, 0.97), xytext=(0.96, 0.86), xycoords="axes fraction", ha="center", va="center",
        fontsize=10, fontweight="bold", zorder=9, gid="north arrow",
        arrowprops={"arrowstyle": "-|>", "color": "k", "lw": 1.5},
        bbox={"boxstyle": "circle,pad=0.2", "fc": "w", "ec": "none", "alpha": 0.8},
    )  # fmt: skip


def geo_scales(home: GeoHome, x0: float, y0: float) -> tuple[float, float, float, float]:
    """Linear map-frame -> WGS84 around ``(x0, y0)``: ``lon = a + b x``, ``lat = c + d y``
    (exact to micro-degrees over a bridge site; the conversion itself is pymap3d's)."""
    z = float(home.p_map[2])
    p = np.array([[x0 - 50.0, y0, z], [x0 + 50.0, y0, z], [x0, y0 - 50.0, z], [x0, y0 + 50.0, z]])
    g = home.map_to_geodetic(p)
    b = (g[1, 1] - g[0, 1]) / 100.0
    d = (g[3, 0] - g[2, 0]) / 100.0
    return float(g[0, 1] - b * (x0 - 50.0)), float(b), float(g[2, 0] - d * (y0 - 50.0)), float(d)


def _geo_ticks(ax: Any, home: GeoHome, lo: Any, hi: Any) -> None:
    from matplotlib.ticker import FuncFormatter, MaxNLocator

    a, b, c, d = geo_scales(home, float((lo[0] + hi[0]) / 2), float((lo[1] + hi[1]) / 2))
    fmt = FuncFormatter(lambda v, _pos: f"{v:.5f}\N{DEGREE SIGN}")
    sx = ax.secondary_xaxis("top", functions=(lambda x: a + b * x, lambda lon: (lon - a) / b))
    sy = ax.secondary_yaxis("right", functions=(lambda y: c + d * y, lambda lat: (lat - c) / d))
    for sec, what in ((sx, "longitude"), (sy, "latitude")):
        sec.set_gid(what)
        (sec.xaxis if sec is sx else sec.yaxis).set_major_locator(MaxNLocator(4))
        (sec.xaxis if sec is sx else sec.yaxis).set_major_formatter(fmt)
        sec.tick_params(labelsize=7, colors="#555555")
    sx.set_xlabel("longitude (WGS84)", fontsize=8, color="#555555")
    sy.set_ylabel("latitude (WGS84)", fontsize=8, color="#555555")


def figure(sc: Scene, view: View) -> Figure:
    """The matplotlib Figure of one view (Agg canvas attached)."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    lo, hi, dep = _extent(sc, view)
    w = float(hi[0] - lo[0])
    h = float(hi[1] - lo[1])
    aspect = min(2.5, max(0.4, h / max(w, 1e-6)))
    fig_h = max(3.5, 10 * aspect) + 1.4
    fig = Figure(figsize=(10, fig_h), dpi=110)
    FigureCanvasAgg(fig)
    ax = fig.add_subplot(1, 1, 1)
    pt_per_m = min(0.85 * 10 * 72 / max(w, 1e-6), 0.7 * fig_h * 72 / max(h, 1e-6))
    _draw(ax, sc, view, lo, hi, dep, pt_per_m)
    ax.set_title(f"{sc.title} - {view.title}".strip(" -"))
    ax.legend(
        loc="upper center",
        bbox_to_anchor=(0.5, -0.12),
        ncol=4,
        fontsize=8,
        markerscale=1.0,
        frameon=False,
    )
    fig.tight_layout()
    return fig


def render(sc: Scene, outdir: str | os.PathLike[str], stem: str = "") -> list[Path]:
    """Write ``top.png`` and ``side.png`` (prefixed ``stem``) into ``outdir``; return the paths."""
    from gatsbi_cli.fileio import atomic_write

    out: list[Path] = []
    for view in views(sc):
        fig = figure(sc, view)
        path = Path(outdir) / f"{stem}{view.name}.png"
        with atomic_write(path, "wb") as fh:
            fig.savefig(fh, format="png", bbox_inches="tight")
        out.append(path)
    return out

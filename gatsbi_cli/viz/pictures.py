"""Headless report pictures (matplotlib, Agg canvas; imported only when drawing).

Top view (x-y) and side view (x-z) of the map around the bridge: obstacle voxels in grey, the
map's bridge voxels faint, the plan's inspection voxels coloured by state - photographed by the
route (green), inspectable but not photographed (orange), uninspectable (red), already inspected
in the map (V_BI, purple) - the photo points with an arrow along the camera axis, and the route.
"""

from __future__ import annotations

import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from gatsbi_cli.sitemap import CLASS_BRIDGE, CLASS_INSPECTED, SiteMap, centers_of

STATE_COLORS = {
    "photographed": "#2ca02c",
    "inspectable": "#ff7f0e",
    "uninspectable": "#d62728",
    "inspected before": "#9467bd",
}


@dataclass
class Scene:
    """What the pictures show; every array ``(N, 3)`` float64 in the map frame."""

    obstacles: NDArray[np.float64] = field(default_factory=lambda: np.zeros((0, 3)))
    bridge: NDArray[np.float64] = field(default_factory=lambda: np.zeros((0, 3)))
    inspected_before: NDArray[np.float64] = field(default_factory=lambda: np.zeros((0, 3)))
    photographed: NDArray[np.float64] = field(default_factory=lambda: np.zeros((0, 3)))
    inspectable: NDArray[np.float64] = field(default_factory=lambda: np.zeros((0, 3)))
    uninspectable: NDArray[np.float64] = field(default_factory=lambda: np.zeros((0, 3)))
    route: NDArray[np.float64] = field(default_factory=lambda: np.zeros((0, 3)))
    photos: NDArray[np.float64] = field(default_factory=lambda: np.zeros((0, 3)))
    photo_yaw: NDArray[np.float64] = field(default_factory=lambda: np.zeros(0))
    photo_pitch: NDArray[np.float64] = field(default_factory=lambda: np.zeros(0))
    res: float = 0.5
    inspect_res: float = 1.0
    title: str = ""


def scene_from(
    sm: SiteMap | None, plan_meta: dict[str, Any] | None, route: Any | None, title: str = ""
) -> Scene:
    """Collect a :class:`Scene` from a segmented map, a plan sidecar body and a RouteData."""
    sc = Scene(title=title)
    if sm is not None:
        assert sm.classes is not None
        occ = sm.occupied
        sc.res = sm.res
        cls = sm.classes
        sc.obstacles = centers_of(
            sm.keys[occ & (cls != CLASS_BRIDGE) & (cls != CLASS_INSPECTED)], sm.res
        )
        sc.bridge = centers_of(sm.keys[occ & (cls == CLASS_BRIDGE)], sm.res)
        sc.inspected_before = centers_of(sm.keys[occ & (cls == CLASS_INSPECTED)], sm.res)
    photographed_clusters: set[int] = set()
    if route is not None:
        sc.route = np.asarray(route.positions, dtype=np.float64).reshape(-1, 3)
        ph = route.photo_indices
        sc.photos = sc.route[ph]
        sc.photo_yaw = np.asarray(route.yaw)[ph]
        sc.photo_pitch = np.asarray(route.pitch)[ph]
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
    return sc


def _extent(sc: Scene, margin: float = 4.0) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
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
    if not parts:
        parts = [sc.obstacles] if len(sc.obstacles) else [np.zeros((1, 3))]
    pts = np.vstack(parts)
    return pts.min(axis=0) - margin, pts.max(axis=0) + margin


def _project(pts: NDArray[np.float64], axes: tuple[int, int], res: float) -> NDArray[np.float64]:
    """Unique 2-D cells of points projected on ``axes`` (fewer markers to draw)."""
    if len(pts) == 0:
        return np.zeros((0, 2))
    q = np.floor(pts[:, list(axes)] / res).astype(np.int64)
    u = np.unique(q, axis=0)
    return (u.astype(np.float64) + 0.5) * res


def _draw(
    ax: Any,
    sc: Scene,
    axes: tuple[int, int],
    lo: NDArray[np.float64],
    hi: NDArray[np.float64],
    pt_per_m: float,
) -> None:
    i, j = axes
    inside = (
        np.all((sc.obstacles >= lo) & (sc.obstacles <= hi), axis=1)
        if len(sc.obstacles)
        else np.zeros(0, bool)
    )
    span = float(max(hi[i] - lo[i], hi[j] - lo[j]))
    ms = max(1.0, sc.res * pt_per_m) ** 2 * 0.9  # marker area ~ one voxel (points^2)
    mi = max(ms, (sc.inspect_res * pt_per_m) ** 2 * 0.6)
    ob = _project(sc.obstacles[inside], axes, sc.res)
    if len(ob):
        ax.scatter(
            ob[:, 0],
            ob[:, 1],
            s=ms,
            c="#b0b0b0",
            marker="s",
            linewidths=0,
            label="obstacle",
            zorder=1,
        )
    br = _project(sc.bridge, axes, sc.res)
    if len(br):
        ax.scatter(
            br[:, 0],
            br[:, 1],
            s=ms,
            c="#9ecae1",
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
            ax.scatter(
                pts[:, i],
                pts[:, j],
                s=size,
                c=STATE_COLORS[name],
                marker="s",
                linewidths=0,
                label=f"{name} ({len(pts)})",
                zorder=3,
            )
    if len(sc.route):
        ax.plot(
            sc.route[:, i], sc.route[:, j], "-", color="#1f3b73", lw=1.0, label="route", zorder=4
        )
        ax.plot(sc.route[0, i], sc.route[0, j], "^", color="k", ms=7, label="take-off", zorder=6)
    if len(sc.photos):
        c, s = np.cos(sc.photo_yaw), np.sin(sc.photo_yaw)
        cp, sp = np.cos(np.radians(sc.photo_pitch)), np.sin(np.radians(sc.photo_pitch))
        d = np.column_stack([c * cp, s * cp, sp])  # camera axis in the map frame
        L = max(1.0, 0.04 * span)
        ax.quiver(
            sc.photos[:, i],
            sc.photos[:, j],
            d[:, i] * L,
            d[:, j] * L,
            angles="xy",
            scale_units="xy",
            scale=1,
            color="#e377c2",
            width=0.003,
            zorder=5,
        )
        ax.scatter(
            sc.photos[:, i],
            sc.photos[:, j],
            s=10,
            c="#e377c2",
            zorder=5,
            label=f"photo point ({len(sc.photos)})",
        )
    names = "xyz"
    ax.set_xlabel(f"{names[i]} [m]")
    ax.set_ylabel(f"{names[j]} [m]")
    ax.set_xlim(lo[i], hi[i])
    ax.set_ylim(lo[j], hi[j])
    ax.set_aspect("equal")
    ax.grid(True, lw=0.3, alpha=0.5)


def render(sc: Scene, outdir: str | os.PathLike[str], stem: str = "") -> list[Path]:
    """Write ``top.png`` and ``side.png`` (prefixed ``stem``) into ``outdir``; return the paths."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    from gatsbi_cli.fileio import atomic_write

    lo, hi = _extent(sc)
    out: list[Path] = []
    for name, axes in (("top", (0, 1)), ("side", (0, 2))):
        w = float(hi[axes[0]] - lo[axes[0]])
        h = float(hi[axes[1]] - lo[axes[1]])
        aspect = min(2.5, max(0.4, h / max(w, 1e-6)))
        fig_h = max(3.5, 10 * aspect) + 1.2
        fig = Figure(figsize=(10, fig_h), dpi=110)
        FigureCanvasAgg(fig)
        ax = fig.add_subplot(1, 1, 1)
        pt_per_m = min(0.85 * 10 * 72 / max(w, 1e-6), 0.7 * fig_h * 72 / max(h, 1e-6))
        _draw(ax, sc, axes, lo, hi, pt_per_m)
        ax.set_title(
            f"{sc.title} - {'top view (x-y)' if name == 'top' else 'side view (x-z)'}".strip(" -")
        )
        ax.legend(
            loc="upper center",
            bbox_to_anchor=(0.5, -0.12),
            ncol=4,
            fontsize=8,
            markerscale=1.0,
            frameon=False,
        )
        fig.tight_layout()
        path = Path(outdir) / f"{stem}{name}.png"
        with atomic_write(path, "wb") as fh:
            fig.savefig(fh, format="png", bbox_inches="tight")
        out.append(path)
    return out

"""``view.html``: an interactive 3D view of a site and its mission (plotly, imported here only).

One self-contained HTML file (plotly.js inlined, no network) that opens offline in a browser:
the map's obstacle voxels within 8 m of the bridge and route, faint (ground and trees
de-emphasised), the bridge's inspection
voxels coloured by coverage state (the same colours as the PNG pictures), each photo as a
small camera frustum (70 x 50 deg, 1 m deep: they stay apart), and the route, one colour per
sortie (take-off to landing). Map frame, metres; z up, equal axis scale.
"""

from __future__ import annotations

import math
import os
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import NDArray

from gatsbi_cli.fileio import atomic_write
from gatsbi_cli.viz.pictures import STATE_COLORS, Scene

if TYPE_CHECKING:
    from plotly.graph_objects import Figure

MAX_OBSTACLES = 30000  # more voxels than this are thinned evenly (the file stays small)
MARGIN = 8.0  # m of map shown around the bridge and the route
FRUSTUM_COLOR = "#222222"
FRUSTUM_DEPTH = 1.0  # m
FOV_DEG = (70.0, 50.0)
SORTIE_COLORS = ("#1f77b4", "#e377c2", "#17becf", "#bcbd22", "#8c564b", "#7f7f7f")
VIEW_NAME = "view.html"


def sorties(kinds: list[str] | None, n: int) -> list[tuple[int, int]]:
    """Index ranges ``[(start, end_inclusive), ...]`` of the route's sorties (take-off..land)."""
    if not kinds or n == 0:
        return [(0, n - 1)] if n else []
    out, start = [], 0
    for i, k in enumerate(kinds[:n]):
        if k == "land" and i > start:
            out.append((start, i))
            start = i + 1
        elif k == "takeoff" and i > start and kinds[i - 1] == "land":
            start = i
    if start < n - 1:
        out.append((start, n - 1))
    return out or [(0, n - 1)]


def frusta_lines(
    pos: NDArray[np.float64], yaw: NDArray[np.float64], pitch: NDArray[np.float64]
) -> NDArray[np.float64]:
    """Line vertices ``(M, 3)`` (NaN rows separate polylines) of one frustum per photo."""
    from gatsbi_cli.mission.coverage import camera_axes

    th = math.tan(math.radians(FOV_DEG[0] / 2)) * FRUSTUM_DEPTH
    tv = math.tan(math.radians(FOV_DEG[1] / 2)) * FRUSTUM_DEPTH
    nan = np.full(3, np.nan)
    rows: list[NDArray[np.float64]] = []
    for c, y, p in zip(pos, yaw, pitch, strict=True):
        yy = 0.0 if not math.isfinite(float(y)) else float(y)
        pp = 0.0 if not math.isfinite(float(p)) else float(p)
        f, r, u = camera_axes(yy, pp)
        base = c + f * FRUSTUM_DEPTH
        corners = [
            base + sr * th * r + su * tv * u for sr, su in ((1, 1), (-1, 1), (-1, -1), (1, -1))
        ]
        rows += [corners[0], corners[1], corners[2], corners[3], corners[0], nan]
        for k in corners:
            rows += [c, k, nan]
    return np.asarray(rows, dtype=np.float64).reshape(-1, 3)


def _around(sc: Scene, pts: NDArray[np.float64]) -> NDArray[np.float64]:
    """The points within :data:`MARGIN` of the bridge, the inspection cells and the route."""
    parts = [
        a
        for a in (sc.bridge, sc.photographed, sc.inspectable, sc.uninspectable, sc.route)
        if len(a)
    ]
    if not parts or len(pts) == 0:
        return pts
    box = np.vstack(parts)
    lo, hi = box.min(axis=0) - MARGIN, box.max(axis=0) + MARGIN
    return pts[np.all((pts >= lo) & (pts <= hi), axis=1)]


def _thin(pts: NDArray[np.float64], limit: int) -> NDArray[np.float64]:
    if len(pts) <= limit:
        return pts
    idx = np.linspace(0, len(pts) - 1, limit).round().astype(np.int64)
    return pts[idx]


def figure(sc: Scene, kinds: list[str] | None = None) -> Figure:
    """The plotly Figure of a :class:`Scene`."""
    import plotly.graph_objects as go

    fig = go.Figure()

    def voxels(
        pts: NDArray[np.float64], name: str, color: str, size: float, opacity: float
    ) -> None:
        if len(pts) == 0:
            return
        fig.add_trace(
            go.Scatter3d(
                x=pts[:, 0],
                y=pts[:, 1],
                z=pts[:, 2],
                mode="markers",
                name=f"{name} ({len(pts)})",
                marker={"size": size, "color": color, "opacity": opacity, "symbol": "square"},
                hoverinfo="name",
            )
        )

    voxels(_thin(_around(sc, sc.obstacles), MAX_OBSTACLES), "map voxels", "#b0b0b0", 1.5, 0.25)
    voxels(sc.bridge, "bridge voxels", "#6b6b6b", 2.0, 0.35)
    voxels(sc.inspected_before, "inspected before", STATE_COLORS["inspected before"], 3.5, 0.8)
    voxels(sc.photographed, "photographed", STATE_COLORS["photographed"], 3.5, 0.9)
    voxels(sc.inspectable, "inspectable, not photographed", STATE_COLORS["inspectable"], 3.5, 0.9)
    voxels(sc.uninspectable, "uninspectable", STATE_COLORS["uninspectable"], 3.5, 0.9)
    route = sc.route
    for k, (a, b) in enumerate(sorties(kinds, len(route))):
        seg = route[a : b + 1]
        fig.add_trace(
            go.Scatter3d(
                x=seg[:, 0],
                y=seg[:, 1],
                z=seg[:, 2],
                mode="lines",
                name=f"route, sortie {k + 1} ({len(seg)} waypoints)",
                line={"color": SORTIE_COLORS[k % len(SORTIE_COLORS)], "width": 4},
            )
        )
    if len(sc.photos):
        fr = frusta_lines(sc.photos, sc.photo_yaw, sc.photo_pitch)
        fig.add_trace(
            go.Scatter3d(
                x=fr[:, 0],
                y=fr[:, 1],
                z=fr[:, 2],
                mode="lines",
                name=f"photos ({len(sc.photos)} camera frusta)",
                line={"color": FRUSTUM_COLOR, "width": 2},
                hoverinfo="skip",
            )
        )
    if len(route):
        fig.add_trace(
            go.Scatter3d(
                x=[route[0, 0]],
                y=[route[0, 1]],
                z=[route[0, 2]],
                mode="markers+text",
                text=["take-off"],
                name="take-off",
                marker={"size": 6, "color": "#000000", "symbol": "diamond"},
            )
        )
    fig.update_layout(
        title={"text": f"{sc.title} - map frame (x east, y north, z up), metres"},
        scene={
            "aspectmode": "data",
            "xaxis": {"title": {"text": "x east (m)"}},
            "yaxis": {"title": {"text": "y north (m)"}},
            "zaxis": {"title": {"text": "z up (m)"}},
        },
        legend={"itemsizing": "constant"},
        margin={"l": 0, "r": 0, "t": 40, "b": 0},
        template="plotly_white",
    )
    return fig


def write_view(
    sc: Scene,
    outdir: str | os.PathLike[str],
    kinds: list[str] | None = None,
    name: str = VIEW_NAME,
) -> Path:
    """Write ``view.html`` (self-contained, offline) into ``outdir``; return its path."""
    import plotly.io as pio

    html = pio.to_html(
        figure(sc, kinds),
        include_plotlyjs=True,
        full_html=True,
        config={"displaylogo": False, "responsive": True},
    )
    path = Path(outdir) / name
    with atomic_write(path, "w") as fh:
        fh.write(html)
    return path

"""Procedural bridges in their own frame: ``u`` along the span (-span/2..span/2), ``v`` across, z up.

Nominal ground is z = 0 and the deck top is at ``height``. Every bridge sits on two abutments at
``u = +-span/2`` whose outer faces are at ``u = +-(span/2 + ABUTMENT_OUT)``; approach embankments (not
bridge) start there. Vertical members reach down to ``BURY`` below the nominal ground so uneven
terrain never leaves them floating.
"""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np

from gatsbi_cli.sim.mesh import LABEL_BRIDGE, MeshBuilder

BURY = -3.0
ABUTMENT_OUT = 1.5
B = LABEL_BRIDGE


def _deck(m: MeshBuilder, span: float, width: float, height: float, t: float) -> None:
    m.box((-span / 2, -width / 2, height - t), (span / 2, width / 2, height), B)


def _abutments(m: MeshBuilder, span: float, width: float, top: float) -> None:
    for s in (-1.0, 1.0):
        u0, u1 = sorted((s * (span / 2 - 1.0), s * (span / 2 + ABUTMENT_OUT)))
        m.box((u0, -width / 2 - 0.6, BURY), (u1, width / 2 + 0.6, top), B)


def _railings(
    m: MeshBuilder, span: float, width: float, height: float, spacing: float = 2.0
) -> None:
    """Steel railing: posts every ``spacing`` m and two rails, on both deck edges."""
    n = max(2, int(round(span / spacing)) + 1)
    for s in (-1.0, 1.0):
        v = s * (width / 2 - 0.15)
        for u in np.linspace(-span / 2 + 0.2, span / 2 - 0.2, n):
            m.box((u - 0.06, v - 0.06, height), (u + 0.06, v + 0.06, height + 1.1), B)
        for z in (height + 0.55, height + 1.05):
            m.beam((-span / 2, v, z), (span / 2, v, z), 0.08, 0.1, B)


def _parapets(m: MeshBuilder, span: float, width: float, height: float) -> None:
    """Concrete parapet walls 1 m high along both deck edges."""
    for s in (-1.0, 1.0):
        v0, v1 = sorted((s * (width / 2 - 0.3), s * width / 2))
        m.box((-span / 2, v0, height), (span / 2, v1, height + 1.0), B)


def arch(span: float, width: float, height: float, rng: np.random.Generator) -> MeshBuilder:
    """Open-spandrel concrete deck arch: two parabolic ribs, spandrel columns, parapets."""
    m = MeshBuilder()
    t = 0.8
    _deck(m, span, width, height, t)
    _parapets(m, span, width, height)
    _abutments(m, span, width, height - t)
    rise = height - t - 0.9
    v_ribs = (-(width / 2 - 1.2), width / 2 - 1.2)
    n = 20

    def rib_z(u: float) -> float:
        return rise * (1.0 - (2.0 * u / span) ** 2)

    us = np.linspace(-span / 2, span / 2, n + 1)
    for v in v_ribs:
        for a, b in zip(us[:-1], us[1:], strict=True):
            m.beam((a, v, rib_z(a)), (b, v, rib_z(b)), 1.0, 1.3, B)
    n_cols = max(4, int(round(span / 4.0)))
    for k in range(1, n_cols):
        u = -span / 2 + k * span / n_cols
        z0 = rib_z(u)
        if height - t - z0 < 0.8:
            continue
        for v in v_ribs:
            m.box((u - 0.3, v - 0.35, z0), (u + 0.3, v + 0.35, height - t), B)
        m.beam((u, v_ribs[0], z0 + 0.3), (u, v_ribs[1], z0 + 0.3), 0.4, 0.6, B)
    return m


def box_girder(span: float, width: float, height: float, rng: np.random.Generator) -> MeshBuilder:
    """Three-span concrete box girder on two single-column piers with pier caps; steel railings."""
    m = MeshBuilder()
    depth = float(np.clip(span / 22.0, 1.6, 3.0))
    slab = 0.3
    _deck(m, span, width, height, slab)
    _railings(m, span, width, height)
    web = width / 4
    zb = height - depth
    for s in (-1.0, 1.0):
        m.box((-span / 2, s * web - 0.2, zb), (span / 2, s * web + 0.2, height - slab), B)
    for u in np.linspace(-span / 2 + 0.3, span / 2 - 0.3, 6):
        m.box((u - 0.3, -web, zb), (u + 0.3, web, height - slab), B)
    m.box((-span / 2, -web - 0.2, zb), (span / 2, web + 0.2, zb + 0.25), B)
    _abutments(m, span, width, zb)
    for u in (-span / 5, span / 5):
        m.cylinder((u, 0.0, BURY), (u, 0.0, zb - 1.0), 1.0, sides=16, label=B)
        m.box((u - 1.0, -web - 0.6, zb - 1.0), (u + 1.0, web + 0.6, zb), B)
    return m


def covered(span: float, width: float, height: float, rng: np.random.Generator) -> MeshBuilder:
    """Timber covered bridge: boarded walls with a window band, gable roof, stone abutments."""
    m = MeshBuilder()
    t = 0.5
    _deck(m, span, width, height, t)
    _abutments(m, span, width, height - t)
    if span > 35.0:
        m.box((-1.5, -width / 2 - 0.8, BURY), (1.5, width / 2 + 0.8, height - t), B)
    wall_top = height + 3.6
    for s in (-1.0, 1.0):
        v0, v1 = sorted((s * (width / 2 - 0.15), s * width / 2))
        m.box((-span / 2, v0, height), (span / 2, v1, height + 1.6), B)
        m.box((-span / 2, v0, height + 2.4), (span / 2, v1, wall_top), B)
        for u in np.arange(-span / 2, span / 2 + 1e-6, 3.0):
            uc = float(np.clip(u, -span / 2 + 0.15, span / 2 - 0.15))
            m.box((uc - 0.15, v0, height + 1.6), (uc + 0.15, v1, height + 2.4), B)
    for u in np.arange(-span / 2 + 1.5, span / 2, 3.0):
        m.box(
            (u - 0.15, -width / 2 - 0.3, height - t - 0.4),
            (u + 0.15, width / 2 + 0.3, height - t),
            B,
        )
    ridge = wall_top + 0.3 * width
    for s in (-1.0, 1.0):
        m.beam((0.0, s * (width / 2 + 0.6), wall_top - 0.2), (0.0, 0.0, ridge), span + 1.2, 0.15, B)
    for s in (-1.0, 1.0):  # end portals above the opening
        u0, u1 = sorted((s * span / 2, s * (span / 2 - 0.2)))
        m.box((u0, -width / 2, height + 3.0), (u1, width / 2, wall_top), B)
    return m


def iron_truss(span: float, width: float, height: float, rng: np.random.Generator) -> MeshBuilder:
    """Pratt through truss: chords, end posts, verticals, diagonals, top struts, floor beams."""
    m = MeshBuilder()
    t = 0.3
    _deck(m, span, width - 0.6, height, t)
    _abutments(m, span, width, height - 1.0)
    panels = max(4, 2 * int(round(span / 10.0)))
    p = span / panels
    ht = float(np.clip(span / 7.0, 4.5, 9.0))
    zb, zt = height - 0.2, height + ht
    nodes_u = -span / 2 + p * np.arange(panels + 1)
    for v in (-width / 2, width / 2):
        m.beam((-span / 2, v, zb), (span / 2, v, zb), 0.4, 0.7, B)
        m.beam((nodes_u[1], v, zt), (nodes_u[-2], v, zt), 0.5, 0.5, B)
        m.beam((nodes_u[0], v, zb), (nodes_u[1], v, zt), 0.5, 0.5, B)
        m.beam((nodes_u[-1], v, zb), (nodes_u[-2], v, zt), 0.5, 0.5, B)
        for i in range(1, panels):
            m.beam((nodes_u[i], v, zb), (nodes_u[i], v, zt), 0.3, 0.3, B)
            if i < panels // 2:
                m.beam((nodes_u[i], v, zt), (nodes_u[i + 1], v, zb), 0.25, 0.25, B)
            elif i > panels // 2:
                m.beam((nodes_u[i], v, zt), (nodes_u[i - 1], v, zb), 0.25, 0.25, B)
    for i in range(panels + 1):
        m.beam(
            (nodes_u[i], -width / 2, height - t - 0.35),
            (nodes_u[i], width / 2, height - t - 0.35),
            0.3,
            0.7,
            B,
        )
        if 1 <= i <= panels - 1:
            m.beam((nodes_u[i], -width / 2, zt), (nodes_u[i], width / 2, zt), 0.25, 0.35, B)
    for i in range(1, panels - 1):
        m.beam((nodes_u[i], -width / 2, zt), (nodes_u[i + 1], width / 2, zt), 0.12, 0.12, B)
        m.beam((nodes_u[i], width / 2, zt), (nodes_u[i + 1], -width / 2, zt), 0.12, 0.12, B)
    return m


def steel(span: float, width: float, height: float, rng: np.random.Generator) -> MeshBuilder:
    """Three-span steel plate-girder bridge: four I-girders, cross frames, two-column piers, barriers."""
    m = MeshBuilder()
    slab = 0.25
    depth = float(np.clip(span / 25.0, 1.4, 2.6))
    _deck(m, span, width, height, slab)
    for s in (-1.0, 1.0):
        v0, v1 = sorted((s * (width / 2 - 0.45), s * width / 2))
        m.box((-span / 2, v0, height), (span / 2, v1, height + 0.9), B)
    zb = height - slab - depth
    girders = [-0.38 * width, -0.13 * width, 0.13 * width, 0.38 * width]
    for v in girders:
        m.box((-span / 2, v - 0.03, zb), (span / 2, v + 0.03, height - slab), B)
        m.box((-span / 2, v - 0.25, height - slab - 0.05), (span / 2, v + 0.25, height - slab), B)
        m.box((-span / 2, v - 0.3, zb), (span / 2, v + 0.3, zb + 0.06), B)
    for u in np.arange(-span / 2 + 2.5, span / 2 - 1.0, 5.0):
        for a, b in zip(girders[:-1], girders[1:], strict=True):
            m.beam((u, a, zb + 0.2), (u, b, height - slab - 0.2), 0.12, 0.12, B)
            m.beam((u, a, height - slab - 0.2), (u, b, zb + 0.2), 0.12, 0.12, B)
    _abutments(m, span, width, zb)
    for u in (-span / 6, span / 6):
        m.box((u - 0.7, -0.45 * width, zb - 1.2), (u + 0.7, 0.45 * width, zb), B)
        for v in (-0.25 * width, 0.25 * width):
            m.cylinder((u, v, BURY), (u, v, zb - 1.2), 0.6, sides=14, label=B)
    return m


BuildFn = Callable[[float, float, float, np.random.Generator], MeshBuilder]

# kind -> (builder, default span, default deck width, default deck height)
KINDS: dict[str, tuple[BuildFn, float, float, float]] = {
    "arch": (arch, 40.0, 9.0, 10.0),
    "box_girder": (box_girder, 50.0, 10.0, 9.0),
    "covered": (covered, 30.0, 6.0, 6.0),
    "iron_truss": (iron_truss, 45.0, 7.0, 8.0),
    "steel": (steel, 55.0, 11.0, 10.0),
}


def top_of(kind: str, span: float, width: float, height: float) -> float:
    """Highest point of the bridge above nominal ground (metres)."""
    if kind == "covered":
        return height + 3.6 + 0.3 * width + 0.1
    if kind == "iron_truss":
        return height + float(np.clip(span / 7.0, 4.5, 9.0)) + 0.25
    if kind == "box_girder":
        return height + 1.15
    return height + 1.0


def rotate_uv(u: float, v: float, heading: float) -> tuple[float, float]:
    """Rotate the bridge-frame vector (u, v) by ``heading`` radians about z."""
    c, s = math.cos(heading), math.sin(heading)
    return c * u - s * v, s * u + c * v

"""Triangle-mesh primitives with per-triangle labels: boxes, beams between two points, cylinders.

Everything is plain numpy; coordinates are metres. Triangles are wound counter-clockwise seen
from outside (outward normals), which open3d's ray caster does not need but exporters do.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray

LABEL_OTHER = 0
LABEL_BRIDGE = 1
LABEL_GROUND = 2
LABEL_NAMES = {LABEL_OTHER: "other", LABEL_BRIDGE: "bridge", LABEL_GROUND: "ground"}

_BOX_CORNERS = np.array(
    [[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0], [0, 0, 1], [1, 0, 1], [1, 1, 1], [0, 1, 1]],
    dtype=np.float64,
)
_BOX_TRIS = np.array(
    [
        [0, 2, 1], [0, 3, 2],  # bottom (-z)
        [4, 5, 6], [4, 6, 7],  # top (+z)
        [0, 1, 5], [0, 5, 4],  # -y
        [2, 3, 7], [2, 7, 6],  # +y
        [1, 2, 6], [1, 6, 5],  # +x
        [3, 0, 4], [3, 4, 7],  # -x
    ],
    dtype=np.int64,
)  # fmt: skip


def rot_z(angle: float) -> NDArray[np.float64]:
    """Rotation matrix (3, 3) about +z by ``angle`` radians."""
    c, s = math.cos(angle), math.sin(angle)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def rpy_matrix(roll: float, pitch: float, yaw: float) -> NDArray[np.float64]:
    """Rotation (3, 3) ``Rz(yaw) @ Ry(pitch) @ Rx(roll)`` (radians), the ROS fixed-axis convention."""
    cr, sr = math.cos(roll), math.sin(roll)
    cp, sp = math.cos(pitch), math.sin(pitch)
    cy, sy = math.cos(yaw), math.sin(yaw)
    rx = np.array([[1.0, 0.0, 0.0], [0.0, cr, -sr], [0.0, sr, cr]])
    ry = np.array([[cp, 0.0, sp], [0.0, 1.0, 0.0], [-sp, 0.0, cp]])
    rz = np.array([[cy, -sy, 0.0], [sy, cy, 0.0], [0.0, 0.0, 1.0]])
    return rz @ ry @ rx


class MeshBuilder:
    """Accumulates labelled triangles; :meth:`arrays` returns the merged mesh."""

    def __init__(self) -> None:
        self._verts: list[NDArray[np.float64]] = []
        self._tris: list[NDArray[np.int64]] = []
        self._labels: list[NDArray[np.uint8]] = []
        self._nv = 0

    def add(self, verts: NDArray[np.float64], tris: NDArray[np.int64], label: int) -> None:
        """Add a sub-mesh: ``verts (V, 3)``, ``tris (T, 3)`` indexing ``verts``, one label for all."""
        v = np.asarray(verts, dtype=np.float64).reshape(-1, 3)
        t = np.asarray(tris, dtype=np.int64).reshape(-1, 3)
        self._verts.append(v)
        self._tris.append(t + self._nv)
        self._labels.append(np.full(len(t), label, dtype=np.uint8))
        self._nv += len(v)

    def extend(self, other: MeshBuilder) -> None:
        """Append ``other``'s triangles, keeping their labels."""
        v, t, lab = other.arrays()
        for label in np.unique(lab):
            sel = lab == label
            self.add(v, t[sel], int(label))

    def box(
        self,
        lo: tuple[float, float, float],
        hi: tuple[float, float, float],
        label: int = LABEL_BRIDGE,
    ) -> None:
        """Axis-aligned box from corner ``lo`` to corner ``hi``."""
        lo_a, hi_a = np.asarray(lo, dtype=np.float64), np.asarray(hi, dtype=np.float64)
        self.add(lo_a + _BOX_CORNERS * (hi_a - lo_a), _BOX_TRIS, label)

    def beam(
        self,
        p0: tuple[float, float, float] | NDArray[np.float64],
        p1: tuple[float, float, float] | NDArray[np.float64],
        width: float,
        depth: float | None = None,
        label: int = LABEL_BRIDGE,
    ) -> None:
        """Rectangular member of cross-section ``width x depth`` whose axis runs from ``p0`` to ``p1``.

        The cross-section's ``depth`` side stays as vertical as the axis allows (I-beams, chords).
        """
        a, b = np.asarray(p0, dtype=np.float64), np.asarray(p1, dtype=np.float64)
        axis = b - a
        length = float(np.linalg.norm(axis))
        if length <= 1e-9:
            return
        u = axis / length
        ref = np.array([0.0, 0.0, 1.0]) if abs(u[2]) < 0.9 else np.array([1.0, 0.0, 0.0])
        side = np.cross(ref, u)
        side /= np.linalg.norm(side)
        up = np.cross(u, side)
        d = width if depth is None else depth
        corners = (
            a
            + _BOX_CORNERS[:, :1] * axis
            + (_BOX_CORNERS[:, 1:2] - 0.5) * width * side
            + (_BOX_CORNERS[:, 2:3] - 0.5) * d * up
        )
        # the local frame (u, side, up) is right-handed, so the box winding stays outward
        self.add(corners, _BOX_TRIS, label)

    def cylinder(
        self,
        p0: tuple[float, float, float] | NDArray[np.float64],
        p1: tuple[float, float, float] | NDArray[np.float64],
        radius: float,
        sides: int = 10,
        label: int = LABEL_BRIDGE,
        radius1: float | None = None,
    ) -> None:
        """Capped cylinder (or cone frustum when ``radius1`` differs) from ``p0`` to ``p1``."""
        a, b = np.asarray(p0, dtype=np.float64), np.asarray(p1, dtype=np.float64)
        axis = b - a
        length = float(np.linalg.norm(axis))
        if length <= 1e-9:
            return
        u = axis / length
        ref = np.array([0.0, 0.0, 1.0]) if abs(u[2]) < 0.9 else np.array([1.0, 0.0, 0.0])
        e1 = np.cross(u, ref)
        e1 /= np.linalg.norm(e1)
        e2 = np.cross(u, e1)
        ang = np.arange(sides) * (2 * math.pi / sides)
        ring = np.cos(ang)[:, None] * e1 + np.sin(ang)[:, None] * e2
        r1 = radius if radius1 is None else radius1
        verts = np.vstack([a + radius * ring, b + r1 * ring, a[None], b[None]])
        i = np.arange(sides)
        j = (i + 1) % sides
        ca, cb = 2 * sides, 2 * sides + 1
        tris = np.vstack(
            [
                np.column_stack([i, j, sides + j]),
                np.column_stack([i, sides + j, sides + i]),
                np.column_stack([np.full(sides, ca), j, i]),
                np.column_stack([np.full(sides, cb), sides + i, sides + j]),
            ]
        )
        self.add(verts, tris, label)

    def heightfield(
        self, xs: NDArray[np.float64], ys: NDArray[np.float64], z: NDArray[np.float64], label: int
    ) -> None:
        """Grid surface ``z[j, i]`` over ``xs (nx,)`` x ``ys (ny,)``, two triangles per cell, facing up."""
        nx, ny = len(xs), len(ys)
        gx, gy = np.meshgrid(xs, ys)
        verts = np.column_stack([gx.ravel(), gy.ravel(), np.asarray(z, dtype=np.float64).ravel()])
        idx = np.arange(nx * ny).reshape(ny, nx)
        a = idx[:-1, :-1].ravel()
        b = idx[:-1, 1:].ravel()
        c = idx[1:, 1:].ravel()
        d = idx[1:, :-1].ravel()
        tris = np.vstack([np.column_stack([a, b, c]), np.column_stack([a, c, d])])
        self.add(verts, tris, label)

    def arrays(self) -> tuple[NDArray[np.float64], NDArray[np.int32], NDArray[np.uint8]]:
        """``vertices (V, 3) float64``, ``triangles (T, 3) int32``, ``labels (T,) uint8``."""
        if not self._verts:
            return np.zeros((0, 3)), np.zeros((0, 3), dtype=np.int32), np.zeros(0, dtype=np.uint8)
        return (
            np.vstack(self._verts),
            np.vstack(self._tris).astype(np.int32),
            np.concatenate(self._labels),
        )

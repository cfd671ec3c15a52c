"""Synthetic worlds: a labelled triangle mesh of one bridge, the ground and obstacles around it.

Frame: the map frame, ENU metres, z up; the origin is the take-off (home) point and the ground
there is at z = 0. Labels per triangle: 1 bridge, 0 anything else (trees, poles, embankments),
2 ground (also "not bridge"; kept apart so evaluations can tell terrain from obstacles).
"""

from __future__ import annotations

import json
import math
import os
import zipfile
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import NDArray

from gatsbi_cli._version import __version__
from gatsbi_cli.errors import SimError
from gatsbi_cli.fileio import atomic_write
from gatsbi_cli.sim import bridges
from gatsbi_cli.sim.mesh import LABEL_GROUND, LABEL_NAMES, LABEL_OTHER, MeshBuilder, rot_z

if TYPE_CHECKING:
    from open3d.t.geometry import RaycastingScene

TRUTH_FORMAT = "gatsbi-sim-world"
TRUTH_VERSION = 1
#: Longest span simulated: the whole flight (every scan) is held in memory until the log is written.
MAX_SPAN_M = 1000.0


@dataclass
class World:
    """A labelled triangle mesh in the map frame.

    ``vertices (V, 3) float64``, ``triangles (T, 3) int32`` (indices into vertices),
    ``labels (T,) uint8`` (1 bridge, 0 other, 2 ground), ``meta`` (kind, parameters, bridge axis...).
    """

    vertices: NDArray[np.float64]
    triangles: NDArray[np.int32]
    labels: NDArray[np.uint8]
    meta: dict[str, Any] = field(default_factory=dict)
    _scene: Any = field(default=None, repr=False, compare=False)

    def __post_init__(self) -> None:
        self.vertices = np.ascontiguousarray(self.vertices, dtype=np.float64).reshape(-1, 3)
        self.triangles = np.ascontiguousarray(self.triangles, dtype=np.int32).reshape(-1, 3)
        self.labels = np.ascontiguousarray(self.labels, dtype=np.uint8).reshape(-1)
        if len(self.labels) != len(self.triangles):
            raise SimError(
                f"world has {len(self.triangles)} triangles but {len(self.labels)} labels"
            )
        if len(self.triangles) and (
            self.triangles.min() < 0 or self.triangles.max() >= len(self.vertices)
        ):
            raise SimError(f"world triangles index outside 0..{len(self.vertices) - 1}")

    # -- persistence -------------------------------------------------------------------------
    def save(self, path: str | os.PathLike[str]) -> None:
        """Write the truth file (.npz: vertices, triangles, labels, meta JSON) atomically.

        Parameters
        ----------
        path : str or os.PathLike
            The file.

        Raises
        ------
        GatsbiError
            The file cannot be written.
        """
        meta = {"format": TRUTH_FORMAT, "version": TRUTH_VERSION, **self.meta}
        with atomic_write(path, "wb") as fh:
            np.savez_compressed(
                fh,
                vertices=self.vertices,
                triangles=self.triangles,
                labels=self.labels,
                meta=np.array(json.dumps(meta, sort_keys=True)),
            )

    @classmethod
    def load(cls, path: str | os.PathLike[str]) -> World:
        """Read a truth file written by :meth:`save`.

        Parameters
        ----------
        path : str or os.PathLike
            The file.

        Returns
        -------
        World

        Raises
        ------
        SimError
            The file is missing or of another kind.
        """
        p = Path(path)
        if not p.is_file():
            raise SimError(f"world file {str(path)!r} does not exist or is not a file")
        try:
            with np.load(p, allow_pickle=False) as z:
                missing = {"vertices", "triangles", "labels", "meta"} - set(z.files)
                if missing:
                    raise SimError(
                        f"{str(path)!r} is not a gatsbi world file: no {sorted(missing)} arrays"
                    )
                meta = json.loads(str(z["meta"][()]))
                world = cls(z["vertices"], z["triangles"], z["labels"], {})
        except (OSError, ValueError, KeyError, zipfile.BadZipFile) as exc:
            # not {exc}: numpy's own text advises allow_pickle=True, which a user must never do
            raise SimError(
                f"{str(path)!r} is not a gatsbi world file (.npz; {type(exc).__name__})"
            ) from None
        if meta.get("format") != TRUTH_FORMAT:
            raise SimError(
                f"{str(path)!r} is not a gatsbi world file (format {meta.get('format')!r})"
            )
        meta.pop("format")
        meta.pop("version", None)
        world.meta = meta
        return world

    # -- queries -----------------------------------------------------------------------------
    def scene(self) -> RaycastingScene:
        """The open3d ray-casting scene of the mesh (built once; geometry id 0).

        Returns
        -------
        open3d.t.geometry.RaycastingScene
        """
        if self._scene is None:
            import open3d as o3d

            scene = o3d.t.geometry.RaycastingScene()
            scene.add_triangles(
                _tensor(self.vertices.astype(np.float32)),
                _tensor(self.triangles.astype(np.uint32)),
            )
            self._scene = scene
        return self._scene

    def distance(self, points: NDArray[np.float64]) -> NDArray[np.float64]:
        """Unsigned distance from points to the mesh.

        Parameters
        ----------
        points : ndarray, shape (N, 3)
            Map-frame points, metres.

        Returns
        -------
        ndarray, shape (N,), float64
            Metres.
        """
        q = _tensor(np.asarray(points, dtype=np.float32).reshape(-1, 3))
        return np.asarray(self.scene().compute_distance(q).numpy(), dtype=np.float64)

    def bridge_bounds(self) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """Axis-aligned bounds of the bridge triangles' vertices.

        Returns
        -------
        lo, hi : ndarray, shape (3,), float64

        Raises
        ------
        SimError
            The world has no bridge triangles (label 1).
        """
        v = self.vertices[np.unique(self.triangles[self.labels == 1])]
        if len(v) == 0:
            raise SimError("world has no bridge triangles (label 1)")
        return v.min(axis=0), v.max(axis=0)

    def counts(self) -> dict[str, int]:
        """Triangles per label name.

        Returns
        -------
        dict of str to int
        """
        return {
            LABEL_NAMES.get(int(k), str(int(k))): int(n)
            for k, n in zip(*np.unique(self.labels, return_counts=True), strict=True)
        }


@dataclass(frozen=True)
class Placement:
    """Bridge frame -> map frame: ``p_map = Rz(heading) @ p_bridge + offset``."""

    offset: tuple[float, float, float]
    heading: float  # radians, ENU (counter-clockwise from east) direction of the span

    def apply(self, p: NDArray[np.float64]) -> NDArray[np.float64]:
        """Bridge-local points to the map frame.

        Parameters
        ----------
        p : ndarray, shape (N, 3)
            Bridge-local points, metres.

        Returns
        -------
        ndarray, shape (N, 3), float64
        """
        return np.asarray(p, dtype=np.float64) @ rot_z(self.heading).T + np.asarray(self.offset)

    def to_local(self, p: NDArray[np.float64]) -> NDArray[np.float64]:
        """Map-frame points to the bridge-local frame.

        Parameters
        ----------
        p : ndarray, shape (N, 3)
            Map-frame points, metres.

        Returns
        -------
        ndarray, shape (N, 3), float64
        """
        return (np.asarray(p, dtype=np.float64) - np.asarray(self.offset)) @ rot_z(self.heading)


def _check_positive(name: str, value: float, lo: float, hi: float, option: str) -> None:
    if not (math.isfinite(value) and lo <= value <= hi):
        raise SimError(
            f"{name} {value!r} m is out of range; give {option} between {lo:g} and {hi:g}"
        )


def make_world(
    kind: str,
    span: float | None = None,
    width: float | None = None,
    height: float | None = None,
    seed: int = 0,
    offset: tuple[float, float, float] | None = None,
    heading_deg: float = 0.0,
    obstacles: bool = True,
    terrain: float = 0.4,
    ground_margin: float = 60.0,
) -> World:
    """Build a sim bridge with ground and obstacles around it.

    Parameters
    ----------
    kind : str
        One of :data:`KINDS` (arch, box_girder, covered, iron_truss, steel).
    span, width, height : float, optional
        Span, deck width and deck top above the ground, metres; default per kind.
    seed : int
        Seed of the tree placement and the terrain.
    offset : (float, float, float), optional
        The bridge centre in the map frame; default: the take-off point, the origin, is 25 m off
        the deck edge, a quarter span from mid-span, clear of the creek under mid-span.
    heading_deg : float
        Span direction, degrees counter-clockwise from east.
    obstacles : bool
        Add approach embankments, trees and utility poles (label 0).
    terrain : float
        Relief amplitude of the ground, metres (0 = flat).
    ground_margin : float
        How far the ground reaches beyond the bridge, metres.

    Returns
    -------
    World
        Triangles labelled 1 (bridge) and 0 (everything else).

    Raises
    ------
    SimError
        An unknown kind, a size or relief out of range, or a heading that is not finite.
    """
    if kind not in bridges.KINDS:
        raise SimError(f"unknown bridge kind {kind!r}; choose one of {', '.join(bridges.KINDS)}")
    build, d_span, d_width, d_height = bridges.KINDS[kind]
    span = d_span if span is None else float(span)
    width = d_width if width is None else float(width)
    height = d_height if height is None else float(height)
    _check_positive("span", span, 10.0, MAX_SPAN_M, "--span")
    _check_positive("width", width, 3.0, 40.0, "--width")
    _check_positive("deck height", height, 3.0, 40.0, "--deck-height")
    _check_positive("terrain relief", terrain, 0.0, 5.0, "--terrain")
    if not math.isfinite(heading_deg):
        raise SimError(f"heading {heading_deg!r} must be a finite number of degrees")
    heading = math.radians(heading_deg)
    if offset is None:
        ox, oy = bridges.rotate_uv(span / 4, width / 2 + 25.0, heading)
        offset = (ox, oy, 0.0)
    if len(offset) != 3 or not all(math.isfinite(c) for c in offset):
        raise SimError(f"offset {offset!r} must be three finite numbers x,y,z")
    offset = (float(offset[0]), float(offset[1]), float(offset[2]))
    place = Placement(offset, heading)
    rng = np.random.default_rng(seed)

    local = build(span, width, height, rng)
    if obstacles:
        local.extend(_embankments(kind, span, width, height))
        local.extend(_poles(span, width, height))
    v, t, lab = local.arrays()
    world_mesh = MeshBuilder()
    world_mesh.add(place.apply(v), t[lab == 1], 1)
    if (lab != 1).any():
        world_mesh.add(place.apply(v), t[lab != 1], LABEL_OTHER)

    axis_local = np.array([[-span / 2, 0.0, 0.0], [span / 2, 0.0, 0.0]])
    axis = place.apply(axis_local)
    lo = np.minimum(axis.min(axis=0), 0.0) - ground_margin - span / 2
    hi = np.maximum(axis.max(axis=0), 0.0) + ground_margin + span / 2
    ground_fn = _ground_function(rng, place, span, terrain)
    z0 = ground_fn(np.zeros(1), np.zeros(1))[0]
    if obstacles:
        world_mesh.extend(
            _trees(rng, place, span, width, height, lo, hi, lambda x, y: ground_fn(x, y) - z0)
        )
    cell = 2.5
    xs = np.arange(lo[0], hi[0] + cell, cell)
    ys = np.arange(lo[1], hi[1] + cell, cell)
    gx, gy = np.meshgrid(xs, ys)
    world_mesh.heightfield(
        xs, ys, ground_fn(gx.ravel(), gy.ravel()).reshape(gx.shape) - z0, LABEL_GROUND
    )
    verts, tris, labels = world_mesh.arrays()
    meta = {
        "kind": kind,
        "params": {
            "span": span,
            "width": width,
            "deck_height": height,
            "seed": int(seed),
            "offset": list(offset),
            "heading_deg": float(heading_deg),
            "obstacles": bool(obstacles),
            "terrain": float(terrain),
        },
        "axis": axis[:, :2].tolist(),
        "deck_height": height + offset[2],
        "top": bridges.top_of(kind, span, width, height) + offset[2],
        "half_width": width / 2 + 0.6,
        "labels": {str(k): name for k, name in LABEL_NAMES.items()},
        "frame": "map",
        "generator": f"gatsbi {__version__}",
    }
    return World(verts, tris, labels, meta)


def _ground_function(rng: np.random.Generator, place: Placement, span: float, relief: float) -> Any:
    """Smooth random relief of amplitude ``relief`` plus a creek valley crossing under mid-span."""
    k = rng.uniform(0.02, 0.08, size=(3, 2)) * rng.choice([-1.0, 1.0], size=(3, 2))
    ph = rng.uniform(0, 2 * math.pi, size=3)
    amp = relief * np.array([0.5, 0.3, 0.2])
    creek = min(2.0, 0.15 * span)
    sigma = span / 6.0

    def ground(x: NDArray[np.float64], y: NDArray[np.float64]) -> NDArray[np.float64]:
        x = np.asarray(x, dtype=np.float64)
        y = np.asarray(y, dtype=np.float64)
        z = np.zeros_like(x)
        for i in range(3):
            z += amp[i] * np.sin(k[i, 0] * x + k[i, 1] * y + ph[i])
        u = place.to_local(np.column_stack([x, y, np.zeros_like(x)]))[:, 0]
        return z - creek * np.exp(-0.5 * (u / sigma) ** 2)

    return ground


def _embankments(kind: str, span: float, width: float, height: float) -> MeshBuilder:
    """Earth approach ramps (label 0) from each abutment down to the ground at slope 1:2, sides 1:1.5."""
    m = MeshBuilder()
    top = height - 0.05
    for s in (-1.0, 1.0):
        u0 = s * (span / 2 + bridges.ABUTMENT_OUT)
        u1 = u0 + s * 2.0 * top
        hw_top = width / 2 + 0.5
        hw_bot = hw_top + 1.5 * top
        base = -1.0
        verts = np.array(
            [
                [u0, -hw_top, top], [u0, hw_top, top],
                [u0, -hw_bot, base], [u0, hw_bot, base],
                [u1, -hw_bot * 0.6, base], [u1, hw_bot * 0.6, base],
            ]
        )  # fmt: skip
        tris = np.array(
            [[0, 1, 5], [0, 5, 4], [0, 4, 2], [1, 3, 5], [0, 2, 3], [0, 3, 1], [2, 4, 5], [2, 5, 3]]
        )
        m.add(verts, tris, LABEL_OTHER)
    return m


def _poles(span: float, width: float, height: float) -> MeshBuilder:
    """Utility poles with cross-arms beside the bridge, 4 m from the deck edge (label 0)."""
    m = MeshBuilder()
    h = min(8.0, height + 1.0)
    for u, v in (
        (-span / 4, width / 2 + 4.0),
        (span / 4, width / 2 + 4.0),
        (span / 2 + 5.0, -(width / 2 + 5.0)),
    ):
        m.cylinder((u, v, bridges.BURY), (u, v, h), 0.15, sides=8, label=LABEL_OTHER)
        m.beam((u - 0.9, v, h - 0.4), (u + 0.9, v, h - 0.4), 0.12, 0.12, LABEL_OTHER)
    return m


def _trees(
    rng: np.random.Generator,
    place: Placement,
    span: float,
    width: float,
    height: float,
    lo: NDArray[np.float64],
    hi: NDArray[np.float64],
    ground: Any,
) -> MeshBuilder:
    """Conifers (trunk + cone crown, label 0) 24-50 m from the bridge footprint, away from home."""
    m = MeshBuilder()
    n_want = 14
    tries = 0
    placed = 0
    half_u = span / 2 + 2.0 * height + 2.0
    while placed < n_want and tries < 2000:
        tries += 1
        p = rng.uniform(lo[:2], hi[:2])
        uv = place.to_local(np.array([[p[0], p[1], 0.0]]))[0]
        du = max(abs(uv[0]) - half_u, 0.0)
        dv = max(abs(uv[1]) - width / 2, 0.0)
        d = math.hypot(du, dv)
        if not (24.0 <= d <= 50.0) or math.hypot(p[0], p[1]) < 12.0:
            continue
        z = float(ground(np.array([p[0]]), np.array([p[1]]))[0])
        trunk = rng.uniform(2.0, 4.0)
        crown = rng.uniform(5.0, 9.0)
        radius = rng.uniform(1.8, 3.0)
        m.cylinder((p[0], p[1], z - 1.0), (p[0], p[1], z + trunk), 0.25, sides=6, label=LABEL_OTHER)
        m.cylinder(
            (p[0], p[1], z + trunk),
            (p[0], p[1], z + trunk + crown),
            radius,
            sides=10,
            label=LABEL_OTHER,
            radius1=0.05,
        )
        placed += 1
    return m


def _tensor(a: NDArray[Any]) -> Any:
    """A contiguous copy of ``a`` as an open3d tensor."""
    import open3d as o3d

    tensor: Any = o3d.core.Tensor
    return tensor(np.ascontiguousarray(a))

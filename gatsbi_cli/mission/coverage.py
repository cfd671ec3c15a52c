"""Fly a mission's photos through a simple camera in the true (simulated) world and score it.

Camera model: a pinhole at the photo point looking along yaw (radians ENU) and gimbal pitch
(degrees, negative down), field of view ``hfov x vfov`` degrees, usable range ``near..far``
metres. A truth surface point is *seen* by a photo when it lies in the frustum and range, faces
the camera, and the first mesh hit of the ray from the camera towards it (open3d
``RaycastingScene``) is the point itself (within ``tol``).

The bridge surface (triangles labelled 1) is sampled uniformly (about one sample per
``spacing`` x ``spacing``); a sample belongs to the map voxel and the inspection cell that
contain it. An inspection cell (a cluster the plan called inspectable) is covered when any of
its surface samples is seen; an inspectable bridge voxel likewise. Clearance: the exact
distance (open3d ``compute_distance``) from points every ``step`` metres along every leg of the
route to the whole true mesh.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from gatsbi_cli.errors import GatsbiError

if TYPE_CHECKING:
    from open3d.t.geometry import RaycastingScene

    from gatsbi_cli.documents import PlanMeta
    from gatsbi_cli.route_file import RouteData
    from gatsbi_cli.sim.world import World
    from gatsbi_cli.sitemap import SiteMap


@dataclass(frozen=True)
class CameraModel:
    """Field of view (degrees) and usable range (metres) of the inspection camera."""

    hfov_deg: float = 70.0
    vfov_deg: float = 50.0
    near: float = 2.0
    far: float = 10.0
    tol: float = 0.03  # m: a ray may stop this much short of the sample and still see it

    def validate(self) -> None:
        if not (0 < self.hfov_deg < 180 and 0 < self.vfov_deg < 180):
            raise GatsbiError(
                f"field of view {self.hfov_deg!r}x{self.vfov_deg!r} deg must be in (0, 180)"
            )
        if not (0 <= self.near < self.far):
            raise GatsbiError(
                f"camera range {self.near!r}..{self.far!r} m must have 0 <= near < far"
            )


@dataclass
class CoverageResult:
    """Scores of one mission in one world (see the module docstring)."""

    cells_total: int
    cells_covered: int
    cells_without_surface: int
    voxels_total: int
    voxels_covered: int
    voxels_without_surface: int
    samples: int
    photos: int
    min_clearance_m: float | None
    leg_clearance_m: list[float] = field(default_factory=list)
    uncovered_cells: list[list[float]] = field(default_factory=list)

    @property
    def fraction(self) -> float:
        """Covered share of the inspectable cells that hold true bridge surface."""
        n = self.cells_total - self.cells_without_surface
        return self.cells_covered / n if n else 0.0

    @property
    def voxel_fraction(self) -> float:
        n = self.voxels_total - self.voxels_without_surface
        return self.voxels_covered / n if n else 0.0

    def to_json(self) -> dict[str, Any]:
        return {
            "fraction": round(self.fraction, 4),
            "inspectable": self.cells_total,
            "covered": self.cells_covered,
            "without_true_surface": self.cells_without_surface,
            "voxel_fraction": round(self.voxel_fraction, 4),
            "voxels": self.voxels_total,
            "voxels_covered": self.voxels_covered,
            "voxels_without_true_surface": self.voxels_without_surface,
            "surface_samples": self.samples,
            "photos": self.photos,
            "min_clearance_m": None
            if self.min_clearance_m is None
            else round(self.min_clearance_m, 4),
            "uncovered_cells": self.uncovered_cells[:50],
        }


def _tensor(a: Any) -> Any:
    """An open3d tensor of a NumPy array (contiguous copy)."""
    import open3d as o3d

    return o3d.core.Tensor.from_numpy(np.ascontiguousarray(a))


def _pack(keys: NDArray[np.int64]) -> NDArray[np.int64]:
    k = np.asarray(keys, dtype=np.int64).reshape(-1, 3) + (1 << 20)
    return (k[:, 0] << 42) | (k[:, 1] << 21) | k[:, 2]


def sample_surface(
    vertices: NDArray[np.float64],
    triangles: ArrayLike,
    spacing: float,
    seed: int = 0,
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Uniform random points ``(S, 3)`` on the triangles and their unit normals ``(S, 3)``."""
    v = np.asarray(vertices, dtype=np.float64)
    t = np.asarray(triangles, dtype=np.int64).reshape(-1, 3)
    if len(t) == 0:
        return np.zeros((0, 3)), np.zeros((0, 3))
    a, b, c = v[t[:, 0]], v[t[:, 1]], v[t[:, 2]]
    cr = np.cross(b - a, c - a)
    area = 0.5 * np.linalg.norm(cr, axis=1)
    rng = np.random.default_rng(seed)
    want = area / (spacing * spacing)
    n = np.floor(want + rng.random(len(want))).astype(np.int64)  # unbiased rounding
    idx = np.repeat(np.arange(len(t)), n)
    r1 = np.sqrt(rng.random(len(idx)))[:, None]
    r2 = rng.random(len(idx))[:, None]
    pts = (1 - r1) * a[idx] + r1 * (1 - r2) * b[idx] + r1 * r2 * c[idx]
    nrm = cr[idx] / np.maximum(np.linalg.norm(cr[idx], axis=1, keepdims=True), 1e-12)
    return pts, nrm


def camera_axes(
    yaw: float, pitch_deg: float
) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:
    """Forward, right and up unit vectors ``(3,)`` of a camera at ENU ``yaw`` and ``pitch``."""
    p = math.radians(pitch_deg)
    f = np.array([math.cos(p) * math.cos(yaw), math.cos(p) * math.sin(yaw), math.sin(p)])
    r = np.array([math.sin(yaw), -math.cos(yaw), 0.0])
    u = np.cross(r, f)
    return f, r, u


def visible_mask(
    scene: RaycastingScene,
    cam: NDArray[np.float64],
    yaw: float,
    pitch_deg: float,
    pts: NDArray[np.float64],
    nrm: NDArray[np.float64],
    model: CameraModel,
) -> NDArray[np.bool_]:
    """Which surface points ``(S, 3)`` (normals ``(S, 3)``) one photo sees ``(S,) bool``."""

    f, r, u = camera_axes(yaw, pitch_deg)
    v = pts - cam
    d = np.linalg.norm(v, axis=1)
    z = v @ f
    ok = (d >= model.near) & (d <= model.far) & (z > 0)
    th, tv = math.tan(math.radians(model.hfov_deg / 2)), math.tan(math.radians(model.vfov_deg / 2))
    ok &= np.abs(v @ r) <= th * z
    ok &= np.abs(v @ u) <= tv * z
    ok &= np.einsum("ij,ij->i", nrm, v) < 0  # front face towards the camera
    out = np.zeros(len(pts), dtype=np.bool_)
    idx = np.nonzero(ok)[0]
    if len(idx) == 0:
        return out
    dirs = v[idx] / d[idx, None]
    rays = np.hstack([np.broadcast_to(cam, (len(idx), 3)), dirs]).astype(np.float32)
    hit = scene.cast_rays(_tensor(rays))["t_hit"].numpy()
    out[idx] = hit >= d[idx] - model.tol
    return out


def min_leg_clearance(
    scene: RaycastingScene, route_positions: NDArray[np.float64], step: float = 0.1
) -> tuple[float | None, list[float]]:
    """Smallest distance from the route legs to the mesh, overall and per leg."""

    p = np.asarray(route_positions, dtype=np.float64).reshape(-1, 3)
    if len(p) < 2:
        return None, []
    per_leg: list[float] = []
    for a, b in zip(p[:-1], p[1:], strict=True):
        n = max(1, int(math.ceil(float(np.linalg.norm(b - a)) / step)))
        t = np.linspace(0.0, 1.0, n + 1)[:, None]
        q = (a + t * (b - a)).astype(np.float32)
        per_leg.append(float(scene.compute_distance(_tensor(q)).numpy().min()))
    return min(per_leg), per_leg


def evaluate(
    vertices: NDArray[np.float64],
    triangles: ArrayLike,
    labels: ArrayLike,
    photos: list[tuple[NDArray[np.float64], float, float]],
    cell_centers: NDArray[np.float64],
    cell_size: float,
    voxel_keys: ArrayLike,
    res: float,
    route_positions: NDArray[np.float64] | None = None,
    model: CameraModel | None = None,
    spacing: float | None = None,
    seed: int = 0,
) -> CoverageResult:
    """Score ``photos`` [(position (3,), yaw rad, pitch deg)] against the truth mesh.

    ``cell_centers`` ``(C, 3)``: the plan's inspectable cells (size ``cell_size``);
    ``voxel_keys`` ``(K, 3)``: the inspectable bridge voxels of the map (resolution ``res``).
    """
    import open3d as o3d

    model = model or CameraModel()
    model.validate()
    v = np.asarray(vertices, dtype=np.float64)
    tri = np.asarray(triangles, dtype=np.int64)
    lab = np.asarray(labels).reshape(-1)
    scene = o3d.t.geometry.RaycastingScene()
    scene.add_triangles(_tensor(v.astype(np.float32)), _tensor(tri.astype(np.uint32)))
    pts, nrm = sample_surface(v, tri[lab == 1], spacing or res / 4.0, seed)
    # the same surface point may sit on a voxel/cell boundary: give it to both sides
    eps = 0.02
    seen = np.zeros(len(pts), dtype=np.bool_)
    if len(pts) and photos:
        from scipy.spatial import cKDTree

        tree = cKDTree(pts)
        for cam, yaw, pitch in photos:
            c = np.asarray(cam, dtype=np.float64)
            near = np.asarray(
                tree.query_ball_point(c, model.far), dtype=np.int64
            )  # only points in range
            if len(near):
                seen[near] |= visible_mask(
                    scene, c, float(yaw), float(pitch), pts[near], nrm[near], model
                )

    def score(keys: NDArray[np.int64], size: float) -> tuple[int, int, NDArray[np.bool_]]:
        if len(keys) == 0:
            return 0, 0, np.zeros(0, dtype=np.bool_)
        codes = _pack(keys)
        order = np.argsort(codes)
        sorted_codes = codes[order]
        has = np.zeros(len(keys), dtype=np.bool_)
        cov = np.zeros(len(keys), dtype=np.bool_)
        for off in np.array(np.meshgrid([-eps, eps], [-eps, eps], [-eps, eps])).T.reshape(-1, 3):
            q = _pack(np.floor((pts + off) / size).astype(np.int64))
            pos = np.minimum(np.searchsorted(sorted_codes, q), len(sorted_codes) - 1)
            hit = sorted_codes[pos] == q
            has[order[pos[hit]]] = True
            cov[order[pos[hit & seen]]] = True
        return int((~has).sum()), int(cov.sum()), cov

    ckeys = np.floor(np.asarray(cell_centers, dtype=np.float64).reshape(-1, 3) / cell_size).astype(
        np.int64
    )
    c_none, c_cov, c_mask = score(ckeys, cell_size)
    vkeys = np.asarray(voxel_keys, dtype=np.int64).reshape(-1, 3)
    v_none, v_cov, _ = score(vkeys, res)
    min_cl: float | None = None
    per_leg: list[float] = []
    if route_positions is not None:
        min_cl, per_leg = min_leg_clearance(scene, route_positions)
    unc = (
        np.asarray(cell_centers, dtype=np.float64).reshape(-1, 3)[~c_mask]
        if len(ckeys)
        else np.zeros((0, 3))
    )
    return CoverageResult(
        cells_total=len(ckeys),
        cells_covered=c_cov,
        cells_without_surface=c_none,
        voxels_total=len(vkeys),
        voxels_covered=v_cov,
        voxels_without_surface=v_none,
        samples=len(pts),
        photos=len(photos),
        min_clearance_m=min_cl,
        leg_clearance_m=per_leg,
        uncovered_cells=[[round(float(x), 3) for x in row] for row in unc],
    )


def inspectable_voxel_keys(
    sm: SiteMap, plan_meta: PlanMeta
) -> tuple[NDArray[np.float64], float, NDArray[np.int64]]:
    """The plan's inspectable cell centres ``(C, 3)``, cell size, and the map's bridge voxel keys
    ``(K, 3)`` inside those cells (the voxels the plan called inspectable)."""
    from gatsbi_cli.sitemap import CLASS_BRIDGE

    cl = plan_meta.get("clusters", {})
    cent = np.asarray(cl.get("center", []), dtype=np.float64).reshape(-1, 3)
    kinds = cl.get("kind", [])
    cent = cent[[i for i in range(len(cent)) if i < len(kinds) and kinds[i] != "start"]]
    view = plan_meta.get("view", {})
    size = float(view.get("inspect_res") or plan_meta.get("res") or sm.res)
    assert sm.classes is not None
    bk = sm.keys[sm.occupied & (sm.classes == CLASS_BRIDGE)].astype(np.int64)
    centres = (bk.astype(np.float64) + 0.5) * sm.res
    cells = {tuple(k) for k in np.floor(cent / size).astype(np.int64).tolist()}
    ck = np.floor(centres / size).astype(np.int64)
    inside = (
        np.array([tuple(k) in cells for k in ck.tolist()], dtype=np.bool_)
        if len(ck)
        else np.zeros(0, bool)
    )
    return cent, size, bk[inside]


def evaluate_route(
    world: World,
    sm: SiteMap,
    plan_meta: PlanMeta,
    route: RouteData,
    model: CameraModel | None = None,
) -> CoverageResult:
    """:func:`evaluate` for a World (``vertices, triangles, labels``), a map, a plan sidecar and a RouteData."""
    cent, size, vkeys = inspectable_voxel_keys(sm, plan_meta)
    ph = route.photo_indices
    photos = [(route.positions[i], float(route.yaw[i]), float(route.pitch[i])) for i in ph]
    return evaluate(
        world.vertices,
        world.triangles,
        world.labels,
        photos,
        cent,
        size,
        vkeys,
        sm.res,
        route.positions,
        model,
    )

"""Score a written mission file by the surface area its photos see: against the map, or against
the true mesh of a simulated world.

Everything starts from the mission file (:func:`gatsbi_cli.mission.reader.read_mission`): the
photo points are the ``NAV_WAYPOINT`` items followed by a photo command, with the heading of the
waypoint (MAVLink param 4) and the last gimbal pitch command before it; positions go to the map
frame through a :class:`GeoHome`. Nothing is taken from the plan's bookkeeping.

- :func:`score_mission_map`: the map's exposed bridge faces
  (:mod:`gatsbi_cli.inspect.surface`), seen through the camera frustum, band, incidence limit and
  the map's voxels (:func:`gatsbi_cli.inspect.surface.faces_seen`), out of the faces some known
  free voxel could photograph.
- :func:`score_mission_truth`: the true bridge surface (triangles labelled 1) sampled about once
  per ``spacing`` x ``spacing`` metres; a sample is seen by a photo when it lies in the frustum,
  in the band, faces the camera at an incidence within the limit, and the first hit of the ray
  from the camera towards it (open3d ``RaycastingScene``, the whole mesh) is the sample itself.
  It is *inspectable* when some known free voxel centre of the map at least
  :data:`SAFE_STANDOFF_M` (1 m) from the mesh sees it so (any camera orientation): a spot
  closer than that is one no safe mission may fly to, by the same rule that fails a leg under
  1 m. The share out of the surface seen from any known free voxel centre is reported beside it
  (``any_spot``). Legs: the exact distance from points every 0.1 m along the mission's path
  (from the take-off waypoint on) to the whole true mesh.

Both split the areas by the surface normal: ``top`` (up by more than 45 degrees), ``underside``
(down by more than 45 degrees), ``side``.
"""

from __future__ import annotations

import math
import os
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import NDArray

from gatsbi_cli.errors import MissionError
from gatsbi_cli.geo import GeoHome

if TYPE_CHECKING:
    from open3d.t.geometry import RaycastingScene

    from gatsbi_cli.documents import PlanMeta
    from gatsbi_cli.inspect.camera import Camera
    from gatsbi_cli.inspect.surface import Surface
    from gatsbi_cli.sim.world import World
    from gatsbi_cli.sitemap import SiteMap

CLASSES = ("top", "side", "underside")
#: metres: the least distance from the true mesh of a camera spot that counts for the
#: inspectable surface (the safety rule for legs: no leg closer than 1 m to the real surface)
SAFE_STANDOFF_M = 1.0


@dataclass(frozen=True)
class Judge:
    """The camera and limits a mission is scored with (degrees, metres)."""

    hfov_deg: float = 70.0
    vfov_deg: float = 55.0
    near: float = 2.0
    far: float = 10.0
    max_incidence_deg: float = 60.0
    tol: float = 0.03  # m: a ray may stop this much short of a sample and still see it

    def to_json(self) -> dict[str, Any]:
        return {
            "fov_deg": [self.hfov_deg, self.vfov_deg],
            "band_m": [self.near, self.far],
            "max_incidence_deg": self.max_incidence_deg,
        }


@dataclass
class MissionPhotos:
    """Photo points (map frame) and the flown path of a mission file."""

    position: NDArray[np.float64]  # (P, 3)
    yaw: NDArray[np.float64]  # (P,) rad ENU
    pitch: NDArray[np.float64]  # (P,) deg
    path: NDArray[np.float64]  # (N, 3) take-off waypoint, path and photo points in order
    source: str = ""


def mission_photos(path: str | os.PathLike[str], geo: GeoHome) -> MissionPhotos:
    """Read the photo points of a ``.plan`` / ``.waypoints`` file into the map frame of ``geo``."""
    from gatsbi_cli.mission.reader import mission_points, points_to_map, read_mission

    mf = read_mission(path)
    pts = mission_points(mf)
    xyz = points_to_map(pts, geo)
    ph = [i for i, p in enumerate(pts) if p.kind == "photo"]
    for i in ph:
        if pts[i].yaw_enu is None or pts[i].pitch_deg is None:
            raise MissionError(
                f"{str(path)!r} item {pts[i].item_index + 1}: a photo point without a heading or a "
                "gimbal pitch cannot be scored"
            )
    return MissionPhotos(
        position=xyz[ph] if ph else np.zeros((0, 3)),
        yaw=np.array([pts[i].yaw_enu for i in ph], dtype=np.float64),
        pitch=np.array([pts[i].pitch_deg for i in ph], dtype=np.float64),
        path=xyz,
        source=str(path),
    )


@dataclass
class SurfaceScore:
    """Areas (m^2) per orientation class: ``total``, ``inspectable``, ``covered`` (seen and
    inspectable) and ``seen`` (seen at all)."""

    basis: str  # "map" | "truth"
    total: dict[str, float]
    inspectable: dict[str, float]
    covered: dict[str, float]
    seen: dict[str, float]
    photos: int
    judge: Judge
    min_clearance_m: float | None = None
    legs_under_1m: int | None = None
    extra: dict[str, Any] = field(default_factory=dict)

    @property
    def fraction(self) -> float:
        """Covered share of the inspectable area."""
        t = sum(self.inspectable.values())
        return sum(self.covered.values()) / t if t > 0 else 0.0

    @property
    def fraction_all(self) -> float:
        """Seen share of all the bridge surface."""
        t = sum(self.total.values())
        return sum(self.seen.values()) / t if t > 0 else 0.0

    def class_fraction(self, k: str) -> float | None:
        t = self.inspectable.get(k, 0.0)
        return self.covered.get(k, 0.0) / t if t > 0 else None

    def to_json(self) -> dict[str, Any]:
        def r(d: dict[str, float]) -> dict[str, float]:
            return {k: round(float(v), 3) for k, v in d.items()}

        by = {}
        for k in CLASSES:
            f = self.class_fraction(k)
            by[k] = None if f is None else round(f, 4)
        out: dict[str, Any] = {
            "basis": self.basis,
            "fraction": round(self.fraction, 4),
            "fraction_of_all_surface": round(self.fraction_all, 4),
            "by_class": by,
            "area_m2": {
                "total": r(self.total),
                "inspectable": r(self.inspectable),
                "covered": r(self.covered),
            },
            "photos": self.photos,
            "judge": self.judge.to_json(),
        }
        if self.min_clearance_m is not None:
            out["min_clearance_m"] = round(self.min_clearance_m, 4)
            out["legs_under_1m"] = self.legs_under_1m
        out.update(self.extra)
        return out


def _by_class(
    orient: NDArray[np.int8], weight: NDArray[np.float64], mask: NDArray[np.bool_]
) -> dict[str, float]:
    return {k: float(weight[mask & (orient == i)].sum()) for i, k in enumerate(CLASSES)}


def score_mission_map(
    sm: SiteMap,
    photos: MissionPhotos,
    judge: Judge,
    unknown_is_free: bool = False,
    camera: Camera | None = None,
) -> SurfaceScore:
    """Score the photos against the map's exposed bridge faces (see the module docstring).

    With ``camera`` (a :class:`gatsbi_cli.inspect.camera.Camera` with an image width) the score
    also lists each photo's GSD (mm per pixel) at the median distance of the faces it sees."""
    from gatsbi_cli.inspect.surface import bridge_surface, faces_seen, inspectable_faces

    surf = bridge_surface(sm, judge.far + 1.0, unknown_is_free)
    insp, _ = inspectable_faces(surf, judge.near, judge.far, judge.max_incidence_deg)
    seen, per = faces_seen(
        surf,
        photos.position,
        photos.yaw,
        photos.pitch,
        judge.hfov_deg,
        judge.vfov_deg,
        judge.near,
        judge.far,
        judge.max_incidence_deg,
    )
    return SurfaceScore(
        "map",
        _by_class(surf.orient, surf.area, np.ones(surf.n, bool)),
        _by_class(surf.orient, surf.area, insp),
        _by_class(surf.orient, surf.area, insp & seen),
        _by_class(surf.orient, surf.area, seen),
        len(photos.position),
        judge,
        extra={"faces": surf.n, "photo_gsd_mm": _photo_gsd(surf, photos, per, camera)},
    )


def _photo_gsd(
    surf: Surface, photos: MissionPhotos, per: list[NDArray[np.int64]], camera: Camera | None
) -> list[float | None]:
    if camera is None or camera.width_px is None:
        return [None] * len(per)
    fc = surf.center
    out: list[float | None] = []
    for p, fs in zip(photos.position, per, strict=True):
        if len(fs) == 0:
            out.append(None)
            continue
        d = float(np.median(np.linalg.norm(fc[fs] - p, axis=1)))
        g = camera.gsd_mm(d)  # not None: the pixel width is known
        out.append(None if g is None else round(g, 3))
    return out


def judge_of(plan_meta: PlanMeta) -> tuple[Judge, Camera]:
    """The judge of a plan: its camera's field of view, its band and incidence limit; and the
    :class:`Camera`."""
    from gatsbi_cli.inspect.camera import Camera

    view = plan_meta.get("view") or {}
    cam = Camera.from_json(plan_meta.get("camera") or view.get("camera"))
    far = view.get("view_max_effective") or view.get("view_max") or 10.0
    return (
        Judge(
            cam.hfov_deg,
            cam.vfov_deg,
            float(view.get("view_min", 2.0)),
            float(far),
            float(view.get("max_incidence", 60.0)),
        ),
        cam,
    )


def readback_geo(path: str | os.PathLike[str], launch: Sequence[float]) -> GeoHome:
    """The geo-reference a mission file was written with: its planned home is the WGS84 of the
    map-frame launch point ``launch (3,)`` (mean sea level in the file, made ellipsoidal like
    every :class:`GeoHome` by :func:`gatsbi_cli.mission.reader.file_home`)."""
    from gatsbi_cli.mission.reader import file_home, read_mission

    mf = read_mission(path)
    if mf.home is None:
        raise MissionError(f"{str(path)!r} has no planned home; its photos cannot be placed")
    return file_home(mf, (float(launch[0]), float(launch[1]), float(launch[2])))


def score_written_mission(
    path: str | os.PathLike[str],
    sm: SiteMap,
    plan_meta: PlanMeta,
    launch: Sequence[float],
    world: World | None = None,
) -> tuple[dict[str, Any], list[float | None]]:
    """Coverage of the mission file ``path``: ``{"map": ..., "truth": ...}`` (truth only with a
    ``world``) and each photo's GSD. The map score places the photos through the file's planned
    home at ``launch``; the truth score through the world's own geo-reference."""
    judge, cam = judge_of(plan_meta)
    photos = mission_photos(path, readback_geo(path, launch))
    ms = score_mission_map(sm, photos, judge, camera=cam)
    gsd = ms.extra.pop("photo_gsd_mm")
    out: dict[str, Any] = {"map": ms.to_json()}
    if world is not None:
        geo = world_geo(world)
        tphotos = mission_photos(path, geo) if geo is not None else photos
        out["truth"] = score_mission_truth(world, sm, tphotos, judge).to_json()
    return out, gsd


def _tensor(a: Any) -> Any:
    import open3d as o3d

    return o3d.core.Tensor.from_numpy(np.ascontiguousarray(a))


def truth_samples(
    world: World, spacing: float, seed: int
) -> tuple[NDArray[np.float64], NDArray[np.float64], float]:
    """Bridge surface samples ``(S, 3)``, their normals ``(S, 3)`` and the area per sample."""
    from gatsbi_cli.mission.coverage import sample_surface

    tri = np.asarray(world.triangles, dtype=np.int64)[np.asarray(world.labels) == 1]
    v = np.asarray(world.vertices, dtype=np.float64)
    pts, nrm = sample_surface(v, tri, spacing, seed)
    a, b, c = v[tri[:, 0]], v[tri[:, 1]], v[tri[:, 2]]
    area = float(0.5 * np.linalg.norm(np.cross(b - a, c - a), axis=1).sum())
    return pts, nrm, area / max(len(pts), 1)


def truth_seen(
    scene: RaycastingScene,
    pts: NDArray[np.float64],
    nrm: NDArray[np.float64],
    photos: MissionPhotos,
    judge: Judge,
) -> NDArray[np.bool_]:
    """Which samples the photos see ``(S,) bool`` (frustum, band, incidence, first ray hit)."""
    from scipy.spatial import cKDTree

    from gatsbi_cli.inspect.surface import camera_axes_array

    seen = np.zeros(len(pts), dtype=bool)
    if len(pts) == 0 or len(photos.position) == 0:
        return seen
    tree = cKDTree(pts)
    ax = camera_axes_array(photos.yaw, photos.pitch)
    th = math.tan(math.radians(judge.hfov_deg / 2))
    tv = math.tan(math.radians(judge.vfov_deg / 2))
    cos_max = math.cos(math.radians(judge.max_incidence_deg))
    rays: list[NDArray[np.float32]] = []
    owner: list[NDArray[np.int64]] = []
    dist: list[NDArray[np.float64]] = []
    for i, c in enumerate(photos.position):
        idx = np.asarray(tree.query_ball_point(c, judge.far), dtype=np.int64)
        if len(idx) == 0:
            continue
        v = pts[idx] - c
        d = np.linalg.norm(v, axis=1)
        z = v @ ax[i, 0]
        ok = (d >= judge.near) & (d <= judge.far) & (z > 0)
        ok &= np.abs(v @ ax[i, 1]) <= th * z
        ok &= np.abs(v @ ax[i, 2]) <= tv * z
        ok &= -np.einsum("ij,ij->i", nrm[idx], v) >= cos_max * d
        idx, v, d = idx[ok], v[ok], d[ok]
        if len(idx) == 0:
            continue
        rays.append(
            np.hstack([np.broadcast_to(c, (len(idx), 3)), v / d[:, None]]).astype(np.float32)
        )
        owner.append(idx)
        dist.append(d)
    if rays:
        hit = scene.cast_rays(_tensor(np.vstack(rays)))["t_hit"].numpy()
        own = np.concatenate(owner)
        ok = hit >= np.concatenate(dist) - judge.tol
        seen[own[ok]] = True
    return seen


def truth_inspectable(
    scene: RaycastingScene,
    pts: NDArray[np.float64],
    nrm: NDArray[np.float64],
    sm: SiteMap,
    judge: Judge,
    seed: int = 0,
    rounds: tuple[int, ...] = (8, 56, 448),
    min_standoff: float = SAFE_STANDOFF_M,
) -> NDArray[np.bool_]:
    """Samples some known free voxel centre of map ``sm`` at least ``min_standoff`` metres from
    the mesh (a place a safe mission may put a camera) sees within the band and the incidence
    limit with a clear first ray hit, in any direction ``(S,) bool``.

    The candidate centres of a sample (in the band and the cone) are tried in a seeded random
    order, ``rounds`` more per round, each with a ray from the centre to the sample, until one
    sees it; at most 512 per sample (a sample that only a tiny share of its candidates see may
    be missed: the figure can only err towards a smaller denominator by that)."""
    from gatsbi_cli.inspect._surface_c import sight_kernels
    from gatsbi_cli.inspect.candidates import dense_box
    from gatsbi_cli.inspect.surface import sphere_offsets
    from gatsbi_cli.sitemap import STATE_FREE, keys_of

    K = sight_kernels()
    res = float(sm.res)
    out = np.zeros(len(pts), dtype=bool)
    if len(pts) == 0:
        return out
    m = int(math.ceil(judge.far / res)) + 2
    k = keys_of(pts, res)
    dv = dense_box(sm, k.min(axis=0) - m, k.max(axis=0) + m)
    free = dv.state == STATE_FREE
    if min_standoff > 0 and free.any():
        idx = np.argwhere(free)
        d = scene.compute_distance(_tensor(dv.centers(idx).astype(np.float32))).numpy()
        near = idx[d < min_standoff]
        free[near[:, 0], near[:, 1], near[:, 2]] = False
    free = np.ascontiguousarray(free)
    origin = dv.origin_key.astype(np.float64)
    cos_max = math.cos(math.radians(judge.max_incidence_deg))
    offs = sphere_offsets(judge.far / res, seed)
    cursor = np.zeros(len(pts), dtype=np.int64)
    todo = np.arange(len(pts), dtype=np.int64)
    for kmax in rounds:
        if len(todo) == 0:
            break
        cand, cnt, cursor_t = K.free_candidates(
            free, origin, res, pts[todo], nrm[todo], offs, cursor[todo], judge.near, judge.far,
            cos_max, int(kmax),
        )  # fmt: skip
        cursor[todo] = cursor_t
        own = np.repeat(todo, cnt)
        if len(own):
            v = pts[own] - cand
            dd = np.linalg.norm(v, axis=1)
            rays = np.hstack([cand, v / dd[:, None]]).astype(np.float32)
            hit = scene.cast_rays(_tensor(rays))["t_hit"].numpy()
            out[own[hit >= dd - judge.tol]] = True
        todo = todo[~out[todo] & (cursor[todo] < len(offs))]
    return out


def leg_clearance(
    scene: RaycastingScene, path: NDArray[np.float64], step: float = 0.1
) -> NDArray[np.float64]:
    """Smallest distance ``(N-1,)`` from each leg of ``path (N, 3)`` to the mesh."""
    p = np.asarray(path, dtype=np.float64).reshape(-1, 3)
    if len(p) < 2:
        return np.zeros(0)
    parts, owner = [], []
    for i, (a, b) in enumerate(zip(p[:-1], p[1:], strict=True)):
        n = max(1, int(math.ceil(float(np.linalg.norm(b - a)) / step)))
        t = np.linspace(0.0, 1.0, n + 1)[:, None]
        parts.append(a + t * (b - a))
        owner.append(np.full(n + 1, i))
    q = np.vstack(parts).astype(np.float32)
    d = scene.compute_distance(_tensor(q)).numpy()
    out = np.full(len(p) - 1, np.inf)
    np.minimum.at(out, np.concatenate(owner), d)
    return out


def world_geo(world: World) -> GeoHome | None:
    """The geo-reference of a simulated world (``meta.home`` is the WGS84 of ``meta.home_p_map``)."""
    home = world.meta.get("home")
    if not home:
        return None
    p = world.meta.get("home_p_map") or [0.0, 0.0, 0.0]
    return GeoHome(
        float(home[0]),
        float(home[1]),
        float(home[2]),
        (float(p[0]), float(p[1]), float(p[2])),
        "truth world",
    )


def score_mission_truth(
    world: World,
    sm: SiteMap,
    photos: MissionPhotos,
    judge: Judge,
    spacing: float = 0.5,
    seed: int = 0,
) -> SurfaceScore:
    """Score the photos against the true mesh (see the module docstring)."""
    from gatsbi_cli.inspect.surface import orientation_class

    scene = world.scene()
    pts, nrm, a = truth_samples(world, spacing, seed)
    orient = orientation_class(nrm)
    w = np.full(len(pts), a)
    seen = truth_seen(scene, pts, nrm, photos, judge)
    insp = truth_inspectable(scene, pts, nrm, sm, judge, seed)
    # the same count with camera spots at any distance from the mesh (where no safe mission
    # may fly): a superset, so only the samples left out need the search
    rest = np.flatnonzero(~insp)
    any_spot = insp.copy()
    any_spot[rest] = truth_inspectable(
        scene, pts[rest], nrm[rest], sm, judge, seed, min_standoff=0.0
    )
    any_area = _by_class(orient, w, any_spot)
    any_cov = _by_class(orient, w, any_spot & seen)
    legs = leg_clearance(scene, photos.path)
    return SurfaceScore(
        "truth",
        _by_class(orient, w, np.ones(len(pts), bool)),
        _by_class(orient, w, insp),
        _by_class(orient, w, insp & seen),
        _by_class(orient, w, seen),
        len(photos.position),
        judge,
        min_clearance_m=float(legs.min()) if len(legs) else None,
        legs_under_1m=int((legs < 1.0).sum()),
        extra={
            "samples": int(len(pts)),
            "spacing_m": spacing,
            "spot_standoff_m": SAFE_STANDOFF_M,
            "any_spot": {
                "fraction": round(sum(any_cov.values()) / max(sum(any_area.values()), 1e-12), 4),
                "by_class": {
                    k: round(any_cov[k] / any_area[k], 4) if any_area[k] > 0 else None
                    for k in CLASSES
                },
                "inspectable_m2": {k: round(v, 3) for k, v in any_area.items()},
            },
        },
    )


__all__ = [
    "CLASSES",
    "Judge",
    "MissionPhotos",
    "SurfaceScore",
    "leg_clearance",
    "mission_photos",
    "score_mission_map",
    "score_mission_truth",
    "score_written_mission",
    "judge_of",
    "readback_geo",
    "truth_inspectable",
    "truth_seen",
    "world_geo",
]

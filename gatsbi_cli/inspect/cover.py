"""The covering model of ``gatsbi plan`` (``--model cover``, the default).

The unit of inspection is the exposed bridge surface (:mod:`gatsbi_cli.inspect.surface`). Steps:

1. inspectable faces: those some known free voxel sees within the band and ``max_incidence``
   with a clear line of sight (any camera orientation) -- the denominator of every figure;
2. candidate positions: the viewpoint voxels (known free, altitude limits, keep-out boxes,
   clearance) connected to the start through such voxels, on a lattice of ``lattice`` metres,
   plus, for each inspectable face no lattice position can frame within the gimbal range, one
   viewpoint voxel that can (full resolution);
3. per position, the faces it sees in any direction (band, incidence, line of sight); per
   (position, orientation) -- yaw every 30 degrees, pitch over the gimbal range in steps of at
   most 20 degrees -- the faces whose centre lies in the camera frustum;
4. lazy greedy set cover of the inspectable face area by such photos, then the photos whose
   faces all lie in other chosen photos are dropped (smallest first);
5. the GTSP instance: the start plus one set per chosen photo, holding the photo and up to
   :data:`ALT_MAX` alternatives -- photos from nearby positions that see at least
   :data:`ALT_SHARE` of the area only this photo covers -- so that the solver may shorten the
   tour and the route stage can swap in an alternative where it cannot reach the photo.

The planner works with a safety margin inside the judged limits: the distance band shrunk by
half a voxel at each end, the incidence limit by :data:`INCIDENCE_MARGIN_DEG` and each half field
of view by :data:`FOV_MARGIN_DEG`, so that the photos still see the true surface the voxels
stand for when scored against a finer model of it. On a map carrying earlier flights' photos
(several flights) the cover is chosen in two tiers: within these margins first, then, for the
faces that leaves, photos at the judged incidence limit (surface that only steep views from a
safe spot see: a pier's face beside an abutment, undersides next to a pier cap).
"""

from __future__ import annotations

import dataclasses
import math
import time
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import NDArray

from gatsbi_cli.documents import PlanCounts, PlanMeta
from gatsbi_cli.errors import PlanError
from gatsbi_cli.inspect.cover_meta import _photographed_before, _reasons, _round_dict
from gatsbi_cli.inspect.surface import (
    ORIENT_NAMES,
    Surface,
    bridge_surface,
    camera_axes_array,
)
from gatsbi_cli.inspect.view import FACE_NAMES, ViewConfig
from gatsbi_cli.sitemap import CLASS_BRIDGE, CLASS_INSPECTED, SiteMap

if TYPE_CHECKING:
    from gatsbi_cli.inspect.plan import Plan

INCIDENCE_MARGIN_DEG = 5.0
FOV_MARGIN_DEG = 2.0
YAW_STEPS = 12
PITCH_STEP_DEG = 20.0
#: candidate positions on the lattice, at most: a larger site gets a coarser lattice and more
#: full-resolution fill-in spots (on the 500 m box girder of bench/scale.py that cover sees more
#: of the true mesh than the site's own 2 m lattice: 96.25 % against 95.63 %, so the cap stays)
MAX_LATTICE_POSITIONS = 12000
#: photos chosen, at most: this floor or PHOTOS_PER_FACE per exposed bridge face, whichever is
#: more (the 500 m box girder takes 4,080 photos for its 102,000 faces; a fixed 5,000 would cut
#: the cover of a span of about 600 m short)
MAX_PHOTOS = 5000
PHOTOS_PER_FACE = 0.125
#: a photo must add this much inspectable area (m^2) not yet covered to be taken
MIN_GAIN_M2 = 0.25
#: the same for the second tier of a later flight's cover (photos at the judged incidence): two
#: faces at 0.5 m, so that single slivers seen only at the limit do not each cost a photo
LEFTOVER_MIN_GAIN_M2 = 0.5
#: alternatives of a photo: nearby positions (within this many lattice steps) whose photo sees
#: this share of the area only the photo covers; at most ALT_MAX per GTSP set
ALT_RADIUS_STEPS = 1.5
ALT_SHARE = 0.97
ALT_MAX = 3


def orientations(gimbal: tuple[float, float]) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """The yaw (rad) and pitch (deg) of every orientation tried at a position, ``(O,)`` each."""
    lo, hi = gimbal
    n_p = max(1, int(math.ceil((hi - lo) / PITCH_STEP_DEG)) + 1)
    pitches = np.linspace(lo, hi, n_p) if hi > lo else np.array([lo])
    yaws = np.arange(YAW_STEPS) * (2.0 * math.pi / YAW_STEPS)
    yy, pp = np.meshgrid(yaws, pitches, indexing="ij")
    return yy.reshape(-1), pp.reshape(-1)


def lattice_positions(
    ok: NDArray[np.bool_], origin_key: NDArray[np.int64], stride: int
) -> NDArray[np.int64]:
    """Local indices ``(P, 3)`` of ``ok`` voxels whose global key is a multiple of ``stride``."""
    idx = np.argwhere(ok).astype(np.int64)
    g = idx + origin_key
    return idx[np.all(g % stride == 0, axis=1)]


@dataclass(frozen=True)
class Limits:
    """The planning limits, inside the judged ones (voxel units where marked ``_v``)."""

    res: float
    near: float
    far: float
    near_v: float
    far_v: float
    incidence_deg: float
    hfov_deg: float
    vfov_deg: float
    gimbal: tuple[float, float]

    @classmethod
    def of(cls, cfg: ViewConfig, res: float) -> Limits:
        near, far = float(cfg.view_min), float(cfg.far)
        near_v, far_v = (near + 0.5 * res) / res, (far - 0.5 * res) / res
        if far_v <= near_v:
            raise PlanError(
                f"--view {near:g}:{far:g} m is too narrow at map resolution {res:g} m; widen the band"
            )
        cam = cfg.camera
        return cls(
            res,
            near,
            far,
            near_v,
            far_v,
            max(1.0, cfg.max_incidence - INCIDENCE_MARGIN_DEG),
            max(1.0, cam.hfov_deg - 2 * FOV_MARGIN_DEG),
            max(1.0, cam.vfov_deg - 2 * FOV_MARGIN_DEG),
            cfg.gimbal,
        )

    @property
    def cos_inc(self) -> float:
        return math.cos(math.radians(self.incidence_deg))

    @property
    def tans(self) -> tuple[float, float]:
        return math.tan(math.radians(self.hfov_deg / 2)), math.tan(math.radians(self.vfov_deg / 2))

    def elevation_sines(self) -> tuple[float, float]:
        """Sines of the lowest and highest elevation of a sight line some frame holds."""
        lo = max(-90.0, self.gimbal[0] - self.vfov_deg / 2)
        hi = min(90.0, self.gimbal[1] + self.vfov_deg / 2)
        return math.sin(math.radians(lo)), math.sin(math.radians(hi))


class _Lists:
    """Per-position visibility lists (CSR) with positions in voxel units."""

    def __init__(self) -> None:
        self.pos = np.zeros((0, 3))
        self.ptr = np.zeros(1, dtype=np.int64)
        self.face = np.zeros(0, dtype=np.int64)
        self.dirs = np.zeros((0, 3), dtype=np.float32)

    def add(self, surf: Surface, pos_v: NDArray[np.float64], lim: Limits) -> None:
        from gatsbi_cli.inspect._surface_c import sight_kernels

        K = sight_kernels()
        if len(pos_v) == 0:
            return
        assert surf.cell_ptr is not None and surf.cell_faces is not None
        assert surf.cell_shape is not None
        ptr, face, dirs = K.visibility_lists(
            surf.sight_faces(), np.ascontiguousarray(pos_v, dtype=np.float64),
            lim.near_v, lim.far_v, lim.cos_inc,
        )  # fmt: skip
        self.pos = np.vstack([self.pos, pos_v])
        self.ptr = np.concatenate([self.ptr, ptr[1:] + self.ptr[-1]])
        self.face = np.concatenate([self.face, face])
        self.dirs = np.vstack([self.dirs, dirs])


@dataclass
class _Choice:
    """The chosen photos (photo id ``position * O + orientation``) and their alternatives."""

    photo: NDArray[np.int64]
    n_greedy: int
    n_orient: int
    pptr: NDArray[np.int64]
    pface: NDArray[np.int64]
    alts: list[list[int]] = field(default_factory=list)

    def faces(self, j: int) -> NDArray[np.int64]:
        return self.pface[self.pptr[j] : self.pptr[j + 1]]


def reachable_spots(spot_ok: NDArray[np.bool_], start_v: NDArray[np.int64]) -> NDArray[np.bool_]:
    """The ``spot_ok`` voxels 26-connected through ``spot_ok`` to the one nearest ``start_v``."""
    from scipy import ndimage

    lab, n = ndimage.label(spot_ok, ndimage.generate_binary_structure(3, 3))
    if n <= 1:
        return spot_ok
    idx = np.argwhere(spot_ok)
    k = idx[int(np.argmin(((idx - np.asarray(start_v)) ** 2).sum(axis=1)))]
    return np.asarray(lab == lab[k[0], k[1], k[2]])


def candidate_positions(
    surf: Surface, spot_ok: NDArray[np.bool_], insp: NDArray[np.bool_], lim: Limits, step_m: float
) -> tuple[_Lists, int, int, int]:
    """Visibility lists of the lattice positions and of the fill-in spots; lattice stride
    (voxels), lattice and fill-in position counts."""
    from gatsbi_cli.inspect._surface_c import sight_kernels
    from gatsbi_cli.inspect.surface import sphere_offsets

    K = sight_kernels()
    stride = max(1, int(round(step_m / lim.res)))
    lat = lattice_positions(spot_ok, surf.grid.origin_key, stride)
    while len(lat) > MAX_LATTICE_POSITIONS:
        stride += 1
        lat = lattice_positions(spot_ok, surf.grid.origin_key, stride)
    lists = _Lists()
    lists.add(surf, lat.astype(np.float64) + 0.5, lim)
    # faces no lattice position frames within the gimbal range: add full-resolution spots
    sin_lo, sin_hi = lim.elevation_sines()
    sz = lists.dirs[:, 2].astype(np.float64)
    reach = np.zeros(surf.n, dtype=bool)
    reach[lists.face[(sz >= sin_lo - 1e-9) & (sz <= sin_hi + 1e-9)]] = True
    todo = np.flatnonzero(insp & ~reach)
    n_fill = 0
    if len(todo):
        found, spot = K.find_spots(
            surf.passable, spot_ok, surf.center_v, surf.fdir, surf.normal, todo.astype(np.int64),
            sphere_offsets(lim.far_v, 1), lim.near_v, lim.far_v, lim.cos_inc, sin_lo - 1e-12,
            sin_hi + 1e-12, 4000,
        )  # fmt: skip
        extra = np.unique(spot[found], axis=0) if found.any() else np.zeros((0, 3), np.int64)
        n_fill = len(extra)
        lists.add(surf, extra.astype(np.float64) + 0.5, lim)
    return lists, stride, len(lat), n_fill


def choose_photos(
    lists: _Lists, weight: NDArray[np.float64], axes: NDArray[np.float64], lim: Limits,
    min_gain: float = MIN_GAIN_M2,
) -> _Choice:  # fmt: skip
    """Greedy set cover of ``weight`` by (position, orientation) photos, each adding at least
    ``min_gain`` m^2, redundant ones dropped."""
    from gatsbi_cli.inspect import cover_kernels as C

    th, tv = lim.tans
    covered = np.asarray(weight <= 0)
    pptr, pface = C.photo_lists(lists.ptr, lists.face, lists.dirs, axes, th, tv)
    max_photos = max(MAX_PHOTOS, int(PHOTOS_PER_FACE * len(weight)))
    chosen = C.greedy_sets(pptr, pface, weight, covered, min_gain, max_photos)
    ch = _Choice(chosen, len(chosen), len(axes), pptr, pface)
    keep = _drop_redundant([ch.faces(int(j)) for j in chosen], weight, len(weight))
    ch.photo = chosen[keep]
    return ch


def _two_tiers(
    lists: _Lists, surf: Surface, weight: NDArray[np.float64], axes: NDArray[np.float64],
    lim: Limits, radius_v: float,
) -> tuple[_Choice, int]:  # fmt: skip
    """A later flight's cover: photos within the planning margins first (``lists`` without the
    sight lines steeper than ``lim``), then, for the faces those leave, photos at the judged
    incidence limit of ``lists`` (surface only such views see, e.g. a pier's face beside an
    abutment). The choice over ``lists`` and how many photos the second tier added."""
    keep = -np.einsum("ij,ij->i", lists.dirs, surf.normal[lists.face]) >= lim.cos_inc - 1e-9
    strict = _Lists()
    row = np.repeat(np.arange(len(lists.pos)), np.diff(lists.ptr))
    strict.pos, strict.face, strict.dirs = lists.pos, lists.face[keep], lists.dirs[keep]
    strict.ptr = np.concatenate([[0], np.cumsum(np.bincount(row[keep], minlength=len(lists.pos)))])
    a = choose_photos(strict, weight, axes, lim)
    seen = np.zeros(len(weight), dtype=bool)
    for j in a.photo:
        seen[a.faces(int(j))] = True
    rest = np.where(seen, 0.0, weight)
    b = choose_photos(lists, rest, axes, lim, LEFTOVER_MIN_GAIN_M2)
    for ch, ls, w in ((a, strict, weight), (b, lists, rest)):
        if len(ch.photo):
            add_alternatives(ch, ls, w, radius_v)
    both = _Choice(np.concatenate([a.photo, b.photo]), a.n_greedy + b.n_greedy, a.n_orient,
                   b.pptr, b.pface, [*a.alts, *b.alts])  # fmt: skip
    return both, len(b.photo)


def add_alternatives(
    ch: _Choice, lists: _Lists, weight: NDArray[np.float64], radius_v: float
) -> None:
    """Fill ``ch.alts``: per chosen photo, up to :data:`ALT_MAX` photos from other positions
    within ``radius_v`` voxels that see :data:`ALT_SHARE` of the area only it covers."""
    from scipy.spatial import cKDTree

    from gatsbi_cli.inspect import cover_kernels as C

    cnt = np.zeros(len(weight), dtype=np.int64)
    for j in ch.photo:
        cnt[ch.faces(int(j))] += 1
    pos_i = ch.photo // ch.n_orient
    nb = cKDTree(lists.pos).query_ball_point(lists.pos[pos_i], radius_v)
    nb_ptr = np.zeros(len(nb) + 1, dtype=np.int64)
    nb_ptr[1:] = np.cumsum([len(x) for x in nb])
    nb_idx = np.concatenate([np.asarray(x, dtype=np.int64) for x in nb]) if len(nb) else cnt[:0]
    alt = C.alternatives(
        ch.pptr, ch.pface, weight, cnt, ch.photo.astype(np.int64), nb_ptr, nb_idx,
        lists.pos, ch.n_orient, ALT_SHARE, ALT_MAX,
    )  # fmt: skip
    ch.alts = [[int(v) for v in row if v >= 0] for row in alt]


@dataclass
class _Vertices:
    """Per GTSP vertex (start first): position, orientation and what its photo sees."""

    pos: NDArray[np.float64]
    set_of: NDArray[np.int64]
    yaw: NDArray[np.float64]
    pitch: NDArray[np.float64]
    faces: list[NDArray[np.int64]]


def _vertices(
    ch: _Choice, lists: _Lists, surf: Surface, start: NDArray[np.float64],
    o_yaw: NDArray[np.float64], o_pitch: NDArray[np.float64],
) -> _Vertices:  # fmt: skip
    photos: list[int] = []
    set_of: list[int] = [0]
    for k, j in enumerate(ch.photo):
        members = [int(j), *(ch.alts[k] if ch.alts else [])]
        photos += members
        set_of += [k + 1] * len(members)
    ph = np.asarray(photos, dtype=np.int64)
    p_i, o_i = ph // ch.n_orient, ph % ch.n_orient
    pos = (lists.pos[p_i] + surf.grid.origin_key) * surf.res
    return _Vertices(
        np.vstack([start[None, :], pos]),
        np.asarray(set_of, dtype=np.int64),
        np.concatenate([[0.0], o_yaw[o_i]]),
        np.concatenate([[0.0], o_pitch[o_i]]),
        [np.zeros(0, np.int64)] + [ch.faces(int(j)) for j in ph],
    )


def plan_cover(sm: SiteMap, cfg: ViewConfig, name: str, lattice: float | None = None) -> Plan:
    """The covering plan of a map: photos chosen to cover the inspectable bridge surface, one
    GTSP set per photo with its alternatives (the steps are in the module docstring).

    Parameters
    ----------
    sm : SiteMap
        A segmented map; faces already photographed (``sm.photos``) are left out.
    cfg : ViewConfig
        The View model (band, incidence limit, camera, gimbal range, clearance, altitudes).
    name : str
        The instance's ``NAME``.
    lattice : float, optional
        Spacing of the candidate positions, metres; default: a quarter of the band, at least one
        voxel.

    Returns
    -------
    Plan
        The sidecar has per vertex the photo's faces, area and GSD; ``counts`` the areas per face
        class (inspectable, planned) and the photo counts.

    Raises
    ------
    PlanError
        A band too narrow for the map's resolution, nothing left that earlier flights did not
        photograph, no photo that sees an exposed bridge face, or no start in free space.
    """
    from gatsbi_cli.inspect.candidates import altitude_reference, start_position, viewpoint_stage
    from gatsbi_cli.inspect.plan import Plan
    from gatsbi_cli.inspect.view_kernels import VP_OK

    t0 = time.perf_counter()
    timings: dict[str, float] = {}
    res = sm.res
    lim = Limits.of(cfg, res)
    clearance = cfg.clearance_for(res)
    alt_ref, alt_src = altitude_reference(sm, cfg)
    surf = bridge_surface(sm, lim.far + clearance, cfg.unknown_is_free)
    surf.bucket(lim.far / res)
    spot_ok = np.ascontiguousarray(viewpoint_stage(surf.grid, cfg, clearance, alt_ref) == VP_OK)
    start, takeoff = start_position(sm, cfg, clearance, alt_ref, surf.grid)
    spot_ok = np.ascontiguousarray(
        reachable_spots(spot_ok, np.floor(surf.to_local(start)[0]).astype(np.int64))
    )
    timings["surface_s"] = time.perf_counter() - t0

    t1 = time.perf_counter()
    insp, done = _photographed_before(sm, surf, cfg, lim.near, lim.far)
    timings["inspectable_s"] = time.perf_counter() - t1

    t2 = time.perf_counter()
    step_m = lattice if lattice is not None else max(res, (lim.far - lim.near) / 4.0)
    later = len(sm.photos) > 0  # earlier flights: their leftovers may take the judged incidence
    lim_c = dataclasses.replace(lim, incidence_deg=float(cfg.max_incidence)) if later else lim
    lists, stride, n_lat, n_fill = candidate_positions(surf, spot_ok, insp & ~done, lim_c, step_m)
    timings["visibility_s"] = time.perf_counter() - t2

    t3 = time.perf_counter()
    o_yaw, o_pitch = orientations(lim.gimbal)
    weight = np.where(insp & ~done, surf.area, 0.0)
    axes, radius_v = camera_axes_array(o_yaw, o_pitch), ALT_RADIUS_STEPS * stride
    if later:
        ch, n_steep = _two_tiers(lists, surf, weight, axes, lim, radius_v)
    else:
        ch, n_steep = choose_photos(lists, weight, axes, lim), 0
    if len(ch.photo) == 0:
        raise PlanError(
            f"no photo sees any of the {surf.n} exposed bridge faces "
            f"({int(insp.sum())} inspectable); try a wider --view band, "
            "--unknown-is-free, a smaller --clearance or --gimbal-pitch -90:30"
        )
    if not later:
        add_alternatives(ch, lists, weight, radius_v)
    timings["cover_s"] = time.perf_counter() - t3

    t4 = time.perf_counter()
    vx = _vertices(ch, lists, surf, start, o_yaw, o_pitch)
    inst = _instance(name, vx, cfg, clearance, res, sm.source)
    timings["instance_s"] = time.perf_counter() - t4
    planned = np.zeros(surf.n, dtype=bool)
    for j in ch.photo:
        planned[ch.faces(int(j))] = True
    counts = _counts(sm, surf, insp, planned, ch, inst.weight_type, len(vx.pos))
    counts.update({
        "lattice_m": round(stride * res, 4), "lattice_positions": n_lat, "fill_positions": n_fill,
        "orientations": len(o_yaw), "candidates_found": len(lists.pos),
        "sight_lines": len(lists.face), "photos_at_judged_incidence": n_steep,
    })  # fmt: skip
    counts["photographed_before_area_m2"] = _round_dict(surf.class_area(insp & done))
    counts["time_s"] = {
        **{k: round(v, 4) for k, v in timings.items()},
        "total_s": round(time.perf_counter() - t0, 4),
    }
    view = cfg.to_json()
    view.update(view_max=lim.far, clearance=clearance, alt_reference_z=alt_ref)
    view["alt_reference"] = alt_src
    view["clearance_rule"] = (
        "distance from the viewpoint to every point of every voxel cube that is not known free"
    )
    view["planning_margins"] = {
        "band_m": [lim.near_v * res, lim.far_v * res],
        "max_incidence_deg": lim.incidence_deg,
        "fov_deg": [lim.hfov_deg, lim.vfov_deg],
        **({"leftovers_max_incidence_deg": lim_c.incidence_deg} if later else {}),
    }
    meta = _meta(name, sm, cfg, inst.weight_type, takeoff, view, vx, surf, counts)
    return Plan(inst, meta, counts)


def _instance(
    name: str, vx: _Vertices, cfg: ViewConfig, clearance: float, res: float, source: str | None
) -> Any:
    from gatsbi_cli.inspect.plan import COST_RULE, gtsp_instance

    n_sets = int(vx.set_of[-1]) + 1
    bounds = np.searchsorted(vx.set_of, np.arange(n_sets + 1))
    sets = [np.arange(bounds[k], bounds[k + 1], dtype=np.int64) for k in range(n_sets)]
    cam, g = cfg.camera, cfg.gimbal
    comment = (
        f"gatsbi plan (cover model) of {source or 'map'}: camera {cam.name} "
        f"{cam.hfov_deg:g}x{cam.vfov_deg:g} deg, view {cfg.view_min:g}:{cfg.far:g} m, max "
        f"incidence {cfg.max_incidence:g} deg, gimbal {g[0]:g}:{g[1]:g} deg, clearance "
        f"{clearance:g} m, res {res:g} m; set 1 = start, one set per photo (the photo and its "
        f"alternatives); costs {COST_RULE} (cm)"
    )
    return gtsp_instance(name, sets, vx.pos, comment)


def _counts(
    sm: SiteMap, surf: Surface, insp: NDArray[np.bool_], planned: NDArray[np.bool_],
    ch: _Choice, weight_type: str, n_vertices: int,
) -> PlanCounts:  # fmt: skip
    area_insp = surf.class_area(insp)
    area_plan = surf.class_area(insp & planned)
    assert sm.classes is not None
    return {
        "model": "cover",
        "bridge_voxels": int(((sm.classes == CLASS_BRIDGE) & sm.occupied).sum()),
        "surface_voxels": int(len(np.unique(surf.fvox, axis=0))),
        "inspected_voxels_skipped": int(((sm.classes == CLASS_INSPECTED) & sm.occupied).sum()),
        "clusters_to_inspect": surf.n,
        "inspectable": int(insp.sum()),
        "uninspectable": int((~insp).sum()),
        "uninspectable_by_reason": _reasons(surf, insp),
        "surface_faces": surf.n,
        "surface_area_m2": _round_dict(surf.class_area()),
        "inspectable_area_m2": _round_dict(area_insp),
        "planned_area_m2": _round_dict(area_plan),
        "planned_fraction": round(
            float(sum(area_plan.values()) / max(sum(area_insp.values()), 1e-12)), 4
        ),
        "photos_greedy": int(ch.n_greedy),
        "photos": int(len(ch.photo)),
        "alternatives": int(sum(len(a) for a in ch.alts)),
        "max_candidates": 0,
        "vertices": n_vertices,
        "clusters": int(len(ch.photo)) + 1,
        "weight_type": weight_type,
    }


def _meta(
    name: str, sm: SiteMap, cfg: ViewConfig, weight_type: str, takeoff: NDArray[np.float64],
    view: dict[str, Any], vx: _Vertices, surf: Surface, counts: PlanCounts,
) -> PlanMeta:  # fmt: skip
    from gatsbi_cli.inspect.plan import COST_RULE, _rows

    fc, res = surf.center, surf.res
    pos = vx.pos[1:]
    fs_all = vx.faces[1:]
    dist = np.array(
        [np.linalg.norm(fc[fs] - p, axis=1).mean() for fs, p in zip(fs_all, pos, strict=True)]
    )
    target = np.array([fc[fs].mean(axis=0) for fs in fs_all])
    axes = camera_axes_array(vx.yaw[1:], vx.pitch[1:])
    inc = [
        np.degrees(np.arccos(np.clip(np.einsum("ij,ij->i", _unit(p - fc[fs]), surf.normal[fs]), -1, 1))).mean()
        for fs, p in zip(fs_all, pos, strict=True)
    ]  # fmt: skip
    near_face = [
        int(fs[np.argmin(np.linalg.norm(fc[fs] - p, axis=1))])
        for fs, p in zip(fs_all, pos, strict=True)
    ]
    voxel = (surf.fvox[near_face] + 0.5 + surf.grid.origin_key) * res
    n_view = len(pos)
    gsd = cfg.camera.gsd_mm(dist)
    gsd_col: list[float | None] = [None] * (n_view + 1)
    if gsd is not None:
        gsd_col[1:] = [round(float(v), 3) for v in gsd]
    first = np.searchsorted(vx.set_of, np.arange(int(vx.set_of[-1]) + 1))
    return {
        "name": name, "model": "cover", "frame": sm.frame, "res": res, "map_source": sm.source,
        "home": sm.home.to_json() if sm.home else None, "cost_unit": "cm",
        "cost_rule": COST_RULE, "weight_type": weight_type, "start_vertex": 0,
        "takeoff_ground": [float(v) for v in takeoff], "view": view,
        "camera": cfg.camera.to_json(),
        "vertices": {
            "position": _rows(vx.pos),
            "cluster": vx.set_of.tolist(),
            "kind": ["start"] + ["view"] * n_view,
            "target": _rows(np.vstack([vx.pos[:1], target])),
            "voxel": [None, *_rows(voxel.astype(np.float64))],
            "aim": [None, *_rows(pos + axes[:, 0] * dist[:, None])],
            "face": [None] + [FACE_NAMES[int(np.bincount(surf.fdir[fs], minlength=6).argmax())] for fs in fs_all],
            "yaw": [round(float(v), 6) + 0.0 for v in vx.yaw],
            "pitch": [round(float(v), 4) + 0.0 for v in vx.pitch],
            "distance": [0.0] + [round(float(v), 4) for v in dist],
            "angle": [0.0] + [round(float(v), 4) for v in inc],
            "faces": [0] + [int(len(fs)) for fs in fs_all],
            "area_m2": [0.0] + [round(float(surf.area[fs].sum()), 4) for fs in fs_all],
            "gsd_mm": gsd_col,
        },
        "clusters": {
            "center": _rows(np.vstack([vx.pos[:1], target[first[1:] - 1]])),
            "kind": ["start"] + ["photo"] * (len(first) - 1),
            "voxels": [0] + [int(len(fs_all[i - 1])) for i in first[1:]],
        },
        "uninspectable": [],
        "counts": counts,
    }  # fmt: skip


def _unit(v: NDArray[np.float64]) -> NDArray[np.float64]:
    return v / np.maximum(np.linalg.norm(v, axis=1, keepdims=True), 1e-12)


def _drop_redundant(
    photo_faces: list[NDArray[np.int64]], weight: NDArray[np.float64], n_faces: int
) -> NDArray[np.bool_]:
    """Drop photos whose weighted faces are all seen by other kept photos (smallest first)."""
    cnt = np.zeros(n_faces, dtype=np.int64)
    for fs in photo_faces:
        cnt[fs] += 1
    keep = np.ones(len(photo_faces), dtype=bool)
    size = np.array([weight[fs].sum() for fs in photo_faces])
    for i in np.argsort(size, kind="stable"):
        fs = photo_faces[i]
        w = fs[weight[fs] > 0]
        if np.all(cnt[w] >= 2):
            keep[i] = False
            cnt[fs] -= 1
    return keep


__all__ = ["ORIENT_NAMES", "Limits", "plan_cover", "orientations"]

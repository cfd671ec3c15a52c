"""The covering model of ``gatsbi plan`` (``--model cover``, the default).

The unit of inspection is the exposed bridge surface (:mod:`gatsbi_cli.inspect.surface`). Steps:

1. inspectable faces: those some known free voxel sees within the band and ``max_incidence``
   with a clear line of sight (any camera orientation) -- the denominator of every figure;
2. candidate positions: the viewpoint voxels (known free, altitude limits, keep-out boxes,
   clearance) on a lattice of ``lattice`` metres, plus, for each inspectable face no lattice
   position can frame within the gimbal range, one viewpoint voxel that can (full resolution);
3. per position, the faces it sees in any direction (band, incidence, line of sight); per
   (position, orientation) -- yaw every 30 degrees, pitch over the gimbal range in steps of at
   most 20 degrees -- the faces whose centre lies in the camera frustum;
4. lazy greedy set cover of the inspectable face area by such photos, then the photos whose
   faces all lie in other chosen photos are dropped (smallest first);
5. the GTSP instance: the start plus one set per chosen photo (a TSP over the photos; the solver
   and the route stage treat it as any plan).

The planner works with a safety margin inside the judged limits: the distance band shrunk by
half a voxel at each end, the incidence limit by :data:`INCIDENCE_MARGIN_DEG` and each half field
of view by :data:`FOV_MARGIN_DEG`, so that the photos still see the true surface the voxels
stand for when scored against a finer model of it.
"""

from __future__ import annotations

import math
import time
from typing import Any

import numpy as np
from numpy.typing import NDArray

from gatsbi_cli.errors import PlanError
from gatsbi_cli.inspect.surface import (
    ORIENT_NAMES,
    Surface,
    bridge_surface,
    camera_axes_array,
    inspectable_faces,
)
from gatsbi_cli.inspect.view import FACE_NAMES, ViewConfig
from gatsbi_cli.sitemap import CLASS_BRIDGE, CLASS_INSPECTED, SiteMap

INCIDENCE_MARGIN_DEG = 5.0
FOV_MARGIN_DEG = 2.0
YAW_STEPS = 12
PITCH_STEP_DEG = 20.0
MAX_LATTICE_POSITIONS = 12000
MAX_PHOTOS = 5000
#: a photo must add this much inspectable area (m^2) not yet covered to be taken
MIN_GAIN_M2 = 0.25
REASON_NO_SPOT = "no camera spot in known free space"
REASON_HIDDEN = "not exposed to known free space"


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


class _Lists:
    """Per-position visibility lists (CSR) with positions in voxel units."""

    def __init__(self) -> None:
        self.pos = np.zeros((0, 3))
        self.ptr = np.zeros(1, dtype=np.int64)
        self.face = np.zeros(0, dtype=np.int64)
        self.dirs = np.zeros((0, 3), dtype=np.float32)

    def add(
        self, surf: Surface, pos_v: NDArray[Any], near: float, far: float, cos_max: float
    ) -> None:
        from gatsbi_cli.inspect import _surface_kernels as K

        if len(pos_v) == 0:
            return
        assert surf.cell_ptr is not None and surf.cell_faces is not None
        assert surf.cell_shape is not None
        ptr, face, dirs = K.visibility_lists(
            surf.passable,
            surf.center_v,
            surf.fdir,
            surf.normal,
            surf.cell_ptr,
            surf.cell_faces,
            surf.cell_shape,
            surf.cell_size,
            np.ascontiguousarray(pos_v, dtype=np.float64),
            near,
            far,
            cos_max,
        )
        self.pos = np.vstack([self.pos, pos_v])
        self.ptr = np.concatenate([self.ptr, ptr[1:] + self.ptr[-1]])
        self.face = np.concatenate([self.face, face])
        self.dirs = np.vstack([self.dirs, dirs])


def plan_cover(sm: SiteMap, cfg: ViewConfig, name: str, lattice: float | None = None) -> Any:
    """The covering plan of ``sm`` (see the module docstring); returns a :class:`Plan`."""
    from gatsbi_cli.inspect import _surface_kernels as K
    from gatsbi_cli.inspect.candidates import altitude_reference, start_position, viewpoint_stage
    from gatsbi_cli.inspect.plan import COST_RULE, Plan, _rows, gtsp_instance

    t0 = time.perf_counter()
    timings: dict[str, float] = {}
    res = sm.res
    cam = cfg.camera
    near, far = float(cfg.view_min), cfg.far
    clearance = cfg.clearance_for(res)
    alt_ref, alt_src = altitude_reference(sm, cfg)
    surf = bridge_surface(sm, far + clearance, cfg.unknown_is_free)
    surf.bucket(far / res)
    stage = viewpoint_stage(surf.grid, cfg, clearance, alt_ref)
    from gatsbi_cli.inspect._kernels import VP_OK

    spot_ok = np.ascontiguousarray(stage == VP_OK)
    timings["surface_s"] = time.perf_counter() - t0

    t1 = time.perf_counter()
    insp, done = _photographed_before(sm, surf, cfg, near, far)
    timings["inspectable_s"] = time.perf_counter() - t1

    t2 = time.perf_counter()
    near_p = (near + 0.5 * res) / res
    far_p = (far - 0.5 * res) / res
    if far_p <= near_p:
        raise PlanError(
            f"--view {near:g}:{far:g} m is too narrow at map resolution {res:g} m; widen the band"
        )
    inc_p = max(1.0, cfg.max_incidence - INCIDENCE_MARGIN_DEG)
    cos_p = math.cos(math.radians(inc_p))
    hf = max(1.0, cam.hfov_deg - 2 * FOV_MARGIN_DEG)
    vf = max(1.0, cam.vfov_deg - 2 * FOV_MARGIN_DEG)
    th, tv = math.tan(math.radians(hf / 2)), math.tan(math.radians(vf / 2))
    gimbal = cfg.gimbal
    step_m = lattice if lattice is not None else max(res, (far - near) / 4.0)
    stride = max(1, int(round(step_m / res)))
    lat = lattice_positions(spot_ok, surf.grid.origin_key, stride)
    while len(lat) > MAX_LATTICE_POSITIONS:
        stride += 1
        lat = lattice_positions(spot_ok, surf.grid.origin_key, stride)
    lists = _Lists()
    lists.add(surf, lat + 0.5, near_p, far_p, cos_p)
    # faces no lattice position frames within the gimbal range: add full-resolution spots
    elo = max(-90.0, gimbal[0] - vf / 2)
    ehi = min(90.0, gimbal[1] + vf / 2)
    sin_lo, sin_hi = math.sin(math.radians(elo)), math.sin(math.radians(ehi))
    sz = lists.dirs[:, 2].astype(np.float64)
    reach = np.zeros(surf.n, dtype=bool)
    reach[lists.face[(sz >= sin_lo - 1e-9) & (sz <= sin_hi + 1e-9)]] = True
    todo = np.flatnonzero(insp & ~reach & ~done)
    n_fill = 0
    if len(todo):
        from gatsbi_cli.inspect.surface import sphere_offsets

        offs = sphere_offsets(far_p, 1)
        found, spot = K.find_spots(
            surf.passable, spot_ok, surf.center_v, surf.fdir, surf.normal, todo.astype(np.int64),
            offs, near_p, far_p, cos_p, sin_lo - 1e-12, sin_hi + 1e-12, 4000,
        )  # fmt: skip
        extra = np.unique(spot[found], axis=0) if found.any() else np.zeros((0, 3), np.int64)
        n_fill = len(extra)
        lists.add(surf, extra + 0.5, near_p, far_p, cos_p)
    timings["visibility_s"] = time.perf_counter() - t2

    t3 = time.perf_counter()
    o_yaw, o_pitch = orientations(gimbal)
    axes = camera_axes_array(o_yaw, o_pitch)
    weight = np.where(insp & ~done, surf.area, 0.0)
    covered = np.zeros(surf.n, dtype=np.bool_)
    covered[weight <= 0] = True
    min_gain = MIN_GAIN_M2
    pptr, pface = K.photo_lists(lists.ptr, lists.face, lists.dirs, axes, th, tv)
    chosen = K.greedy_sets(pptr, pface, weight, covered, min_gain, MAX_PHOTOS)
    n_o = len(axes)
    ch_p, ch_o = chosen // n_o, chosen % n_o
    photo_faces = [pface[pptr[j] : pptr[j + 1]] for j in chosen]
    keep = _drop_redundant(photo_faces, weight, surf.n)
    ch_p, ch_o = ch_p[keep], ch_o[keep]
    photo_faces = [photo_faces[i] for i in np.flatnonzero(keep)]
    timings["cover_s"] = time.perf_counter() - t3
    if len(ch_p) == 0:
        raise PlanError(
            f"no photo sees any of the {surf.n} exposed bridge faces ({int(insp.sum())} inspectable); "
            "try a wider --view band, --unknown-is-free, a smaller --clearance or --gimbal-pitch -90:30"
        )
    planned = np.zeros(surf.n, dtype=bool)
    for fs in photo_faces:
        planned[fs] = True

    start, takeoff = start_position(sm, cfg, clearance, alt_ref, surf.grid)
    t4 = time.perf_counter()
    pos_v = lists.pos[ch_p]
    pos = (pos_v + surf.grid.origin_key) * res
    n_view = len(pos)
    fc = surf.center
    target = np.array([fc[fs].mean(axis=0) for fs in photo_faces])
    dist = np.array(
        [np.linalg.norm(fc[fs] - p, axis=1).mean() for fs, p in zip(photo_faces, pos, strict=True)]
    )
    aim = pos + axes[ch_o, 0] * dist[:, None]
    inc = np.array(
        [
            np.degrees(
                np.arccos(np.clip(np.einsum("ij,ij->i", _unit(p - fc[fs]), surf.normal[fs]), -1, 1))
            ).mean()
            for fs, p in zip(photo_faces, pos, strict=True)
        ]
    )
    main_dir = [int(np.bincount(surf.fdir[fs], minlength=6).argmax()) for fs in photo_faces]
    near_face = [
        int(fs[np.argmin(np.linalg.norm(fc[fs] - p, axis=1))])
        for fs, p in zip(photo_faces, pos, strict=True)
    ]
    voxel = np.asarray((surf.fvox[near_face] + 0.5 + surf.grid.origin_key) * res, dtype=np.float64)
    allpos = np.vstack([start[None, :], pos])
    n = n_view + 1
    sets = [np.array([k], dtype=np.int64) for k in range(n)]
    comment = (
        f"gatsbi plan (cover model) of {sm.source or 'map'}: camera {cam.name} "
        f"{cam.hfov_deg:g}x{cam.vfov_deg:g} deg, view {near:g}:{far:g} m, max incidence "
        f"{cfg.max_incidence:g} deg, gimbal {gimbal[0]:g}:{gimbal[1]:g} deg, clearance "
        f"{clearance:g} m, res {res:g} m; set 1 = start, one set per photo; costs {COST_RULE} (cm)"
    )
    inst = gtsp_instance(name, sets, allpos, comment)
    timings["instance_s"] = time.perf_counter() - t4

    by_reason = _reasons(surf, insp)
    area_all = surf.class_area()
    area_insp = surf.class_area(insp)
    area_plan = surf.class_area(insp & planned)
    assert sm.classes is not None
    n_bridge_vox = int(len(np.unique(surf.fvox, axis=0)))
    counts: dict[str, Any] = {
        "model": "cover",
        "bridge_voxels": int(((sm.classes == CLASS_BRIDGE) & sm.occupied).sum()),
        "surface_voxels": n_bridge_vox,
        "inspected_voxels_skipped": int(((sm.classes == CLASS_INSPECTED) & sm.occupied).sum()),
        "clusters_to_inspect": int(surf.n),
        "inspectable": int(insp.sum()),
        "uninspectable": int((~insp).sum()),
        "uninspectable_by_reason": by_reason,
        "surface_faces": int(surf.n),
        "surface_area_m2": _round_dict(area_all),
        "inspectable_area_m2": _round_dict(area_insp),
        "planned_area_m2": _round_dict(area_plan),
        "photographed_before_area_m2": _round_dict(surf.class_area(insp & done)),
        "planned_fraction": round(
            float(sum(area_plan.values()) / max(sum(area_insp.values()), 1e-12)), 4
        ),
        "lattice_m": round(stride * res, 4),
        "lattice_positions": int(len(lat)),
        "fill_positions": int(n_fill),
        "orientations": int(len(axes)),
        "photos_greedy": int(len(keep)),
        "photos": int(n_view),
        "candidates_found": int(len(lists.pos)),
        "sight_lines": int(len(lists.face)),
        "max_candidates": 0,
        "vertices": n,
        "clusters": n,
        "weight_type": inst.weight_type,
        "time_s": {
            **{k: round(v, 4) for k, v in timings.items()},
            "total_s": round(time.perf_counter() - t0, 4),
        },
    }
    view = cfg.to_json()
    view["clearance"] = clearance
    view["view_max"] = far
    view["alt_reference_z"] = alt_ref
    view["alt_reference"] = alt_src
    view["clearance_rule"] = (
        "distance from the viewpoint to every point of every voxel cube that is not known free"
    )
    view["planning_margins"] = {
        "band_m": [near_p * res, far_p * res],
        "max_incidence_deg": inc_p,
        "fov_deg": [hf, vf],
    }
    gsd = cam.gsd_mm(dist)
    meta: dict[str, Any] = {
        "name": name,
        "model": "cover",
        "frame": sm.frame,
        "res": res,
        "map_source": sm.source,
        "home": sm.home.to_json() if sm.home else None,
        "cost_unit": "cm",
        "cost_rule": COST_RULE,
        "weight_type": inst.weight_type,
        "start_vertex": 0,
        "takeoff_ground": [float(v) for v in takeoff],
        "view": view,
        "camera": cam.to_json(),
        "vertices": {
            "position": _rows(allpos),
            "cluster": list(range(n)),
            "kind": ["start"] + ["view"] * n_view,
            "target": _rows(np.vstack([start[None, :], target])),
            "voxel": [None, *_rows(voxel)],
            "aim": [None, *_rows(aim)],
            "face": [None] + [FACE_NAMES[d] for d in main_dir],
            "yaw": [0.0] + [round(float(v), 6) + 0.0 for v in o_yaw[ch_o]],
            "pitch": [0.0] + [round(float(v), 4) + 0.0 for v in o_pitch[ch_o]],
            "distance": [0.0] + [round(float(v), 4) for v in dist],
            "angle": [0.0] + [round(float(v), 4) for v in inc],
            "faces": [0] + [int(len(fs)) for fs in photo_faces],
            "area_m2": [0.0] + [round(float(surf.area[fs].sum()), 4) for fs in photo_faces],
            "gsd_mm": [None]
            + ([round(float(v), 3) for v in gsd] if gsd is not None else [None] * n_view),
        },
        "clusters": {
            "center": [[round(float(v), 6) for v in start], *_rows(target)],
            "kind": ["start"] + ["photo"] * n_view,
            "voxels": [0] + [int(len(fs)) for fs in photo_faces],
        },
        "uninspectable": [],
        "counts": counts,
    }
    return Plan(inst, meta, counts)


def _photographed_before(
    sm: SiteMap, surf: Surface, cfg: ViewConfig, near: float, far: float
) -> tuple[NDArray[np.bool_], NDArray[np.bool_]]:
    """The inspectable faces (step 1) and those earlier flights' photos saw
    (:mod:`gatsbi_cli.inspect.inspected`); refuses a map on which they saw every one."""
    insp, _ = inspectable_faces(surf, near, far, cfg.max_incidence)
    from gatsbi_cli.inspect.inspected import faces_photographed

    done = faces_photographed(sm, surf, cfg)
    if len(sm.photos) and insp.any() and not (insp & ~done).any():
        raise PlanError(
            f"nothing left to inspect: the {len(sm.photos)} photos of the earlier flights saw all "
            f"{int(insp.sum())} inspectable bridge faces of the map"
        )
    return insp, done


def _unit(v: NDArray[np.float64]) -> NDArray[np.float64]:
    return v / np.maximum(np.linalg.norm(v, axis=1, keepdims=True), 1e-12)


def _round_dict(d: dict[str, float]) -> dict[str, float]:
    return {k: round(float(v), 3) for k, v in d.items()}


def _reasons(surf: Surface, insp: NDArray[np.bool_]) -> dict[str, int]:
    nb = (
        surf.fvox
        + np.array(
            [[1, 0, 0], [-1, 0, 0], [0, 1, 0], [0, -1, 0], [0, 0, 1], [0, 0, -1]], dtype=np.int64
        )[surf.fdir]
    )
    shape = np.asarray(surf.grid.shape)
    inside = np.all((nb >= 0) & (nb < shape), axis=1)
    open_ = np.zeros(surf.n, dtype=bool)
    open_[inside] = surf.passable[nb[inside, 0], nb[inside, 1], nb[inside, 2]] > 0
    out = {
        REASON_HIDDEN: int((~insp & ~open_).sum()),
        REASON_NO_SPOT: int((~insp & open_).sum()),
    }
    return {k: v for k, v in out.items() if v}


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


__all__ = ["ORIENT_NAMES", "plan_cover", "orientations"]

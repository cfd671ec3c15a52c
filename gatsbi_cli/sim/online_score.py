"""Scores of a finished online flight against the *true* mesh, and the studies' crack model."""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from gatsbi_cli.errors import SimError
from gatsbi_cli.mission.score import Judge, MissionPhotos
from gatsbi_cli.sim.online_map import bridge_voxel_keys
from gatsbi_cli.sim.online_types import (
    OnlineConfig,
    OnlineResult,
    PassedPoint,
    pack_keys,
    unpack_keys,
)
from gatsbi_cli.sim.world import World
from gatsbi_cli.sitemap import SiteMap


def true_clearance(world: World, p: NDArray[np.float64], ground_z: float) -> NDArray[np.float64]:
    """True-mesh distance of samples ``(N, 3)``; NaN for the take-off/landing column below 2.5 m."""
    d = world.distance(p)
    return np.where(p[:, 2] < ground_z + 2.5, np.nan, d)


def legs_below(
    tc: NDArray[np.float64], passed: list[PassedPoint], t: NDArray[np.float64], limit: float
) -> int:
    """Flown legs (between passed waypoints) with any sample closer than ``limit`` to the mesh."""
    times = [w.get("t", 0.0) for w in passed]
    edges = np.searchsorted(t, np.asarray(times + [t[-1] + 1.0]))
    bad = 0
    for a, b in zip(edges[:-1], edges[1:], strict=True):
        seg = tc[a : b + 1]
        if np.isfinite(seg).any() and float(np.nanmin(seg)) < limit:
            bad += 1
    return bad


def final_inspectable(
    sm: SiteMap, cfg: OnlineConfig, start: NDArray[np.float64], inspected: NDArray[np.int64]
) -> NDArray[np.int64]:
    """Keys of the inspectable bridge voxels of the final map: V_BI plus the V_BN voxels the
    planner still finds viewpoints for (its clusters are voxels)."""
    from gatsbi_cli.inspect import ViewConfig, find_candidates

    bk = bridge_voxel_keys(sm)
    keys = [unpack_keys(inspected)]
    if len(bk):
        view = ViewConfig(
            view_min=cfg.view_min,
            view_max=cfg.view_max,
            cone_deg=cfg.cone_deg,
            clearance=cfg.clearance_m,
            gimbal_pitch=cfg.gimbal_pitch,
            start=(float(start[0]), float(start[1]), float(start[2])),
        )
        cand = find_candidates(sm, view)
        ok = np.array([r == "" for r in cand.reason], dtype=bool)
        if ok.any():
            centres = cand.cluster_center[ok]
            keys.append(np.floor(centres / sm.res).astype(np.int64))
    allk = np.unique(pack_keys(np.vstack(keys)))
    return unpack_keys(allk)


# ---------------------------------------------------------------------------------------------
# scores against the truth, and the studies' crack model


def true_scores(
    world: World, result: OnlineResult, seed: int = 0, photos: MissionPhotos | None = None
) -> dict[str, float | int | str]:
    """Score the photos against the *true* mesh through the camera model
    (:func:`gatsbi_cli.mission.coverage.evaluate`): the share of the final inspectable voxels
    whose true bridge surface some photo saw; and, through the judge's camera
    (:func:`crack_study_surface`, with the final map for the inspectable part), the share of the
    whole, the exposed and the inspectable true bridge surface seen and the cracks found on each.

    ``photos``: the photos to judge, e.g. read back from the written ``flown.plan``
    (:func:`gatsbi_cli.mission.score.mission_photos`, what :func:`write_outputs` scores); by
    default the flight's own photo records."""
    from gatsbi_cli.mission.coverage import evaluate

    res = result.config.res
    ph = photos if photos is not None else photos_of(result)
    shots = [
        (ph.position[i], float(ph.yaw[i]), float(ph.pitch[i])) for i in range(len(ph.position))
    ]
    ik = result.inspectable_keys
    cov = evaluate(
        world.vertices,
        world.triangles,
        world.labels,
        shots,
        (ik.astype(np.float64) + 0.5) * res,
        res,
        ik,
        res,
        None,
        result.config.camera,
        seed=seed,
    )
    cracks = crack_study_surface(world, ph, res, seed=seed, sm=result.sitemap)
    on_map = crack_study_map(result.sitemap, result.inspected_keys, seed=seed)
    return {
        "scored_from": ph.source,
        "true_inspectable_surface_fraction": round(cov.voxel_fraction, 4),
        "true_inspectable_voxels_with_surface": cov.voxels_total - cov.voxels_without_surface,
        "true_inspectable_voxels_seen": cov.voxels_covered,
        "true_surface_seen_fraction": cracks["seen_surface_fraction"],
        "cracks_found_mean": cracks["found_mean"],
        "cracks_found_std": cracks["found_std"],
        "true_exposed_surface_seen_fraction": cracks["exposed_seen_fraction"],
        "cracks_found_exposed_mean": cracks["exposed_found_mean"],
        "true_safe_surface_seen_fraction": cracks["inspectable_seen_fraction"],
        "cracks_found_safe_mean": cracks["inspectable_found_mean"],
        "cracks_found_safe_std": cracks["inspectable_found_std"],
        "final_bridge_voxels": on_map["surface_voxels"],
        "final_bridge_voxels_inspected": on_map["inspected_surface_voxels"],
        "cracks_found_map_mean": on_map["found_mean"],
        "cracks_found_map_std": on_map["found_std"],
    }


def photos_of(result: OnlineResult) -> MissionPhotos:
    """The photos of a flight as :class:`gatsbi_cli.mission.score.MissionPhotos` (map frame)."""
    ph = result.photos
    return MissionPhotos(
        position=np.array([p.position for p in ph], dtype=np.float64).reshape(-1, 3),
        yaw=np.array([p.yaw for p in ph], dtype=np.float64),
        pitch=np.array([p.pitch for p in ph], dtype=np.float64),
        path=np.zeros((0, 3)),
        source="flight",
    )


def surface_voxels(world: World, res: float, seed: int = 0) -> NDArray[np.int64]:
    """Keys ``(S, 3)`` of the voxels holding true bridge surface (sampled at ``res / 4``)."""
    from gatsbi_cli.mission.coverage import sample_surface

    pts, _ = sample_surface(world.vertices, world.triangles[world.labels == 1], res / 4.0, seed)
    return unpack_keys(np.unique(pack_keys(np.floor(pts / res).astype(np.int64))))


def crack_study_surface(
    world: World,
    photos: MissionPhotos,
    res: float,
    judge: Judge | None = None,
    trials: int = 10000,
    share: float = 0.1,
    seed: int = 0,
    sm: SiteMap | None = None,
    spacing: float | None = None,
) -> dict[str, float | int]:
    """The crack study on the *true* surface, judged from the photos alone.

    Parameters
    ----------
    world
        The simulated world; its bridge triangles (label 1) are the surface.
    photos
        The photos (map frame), e.g. read back from ``flown.plan`` with
        :func:`gatsbi_cli.mission.score.mission_photos`.
    res
        Voxel size (m) of the surface voxels the cracks are put on.
    judge
        Camera, band and incidence limit a photo sees with (default: 70 x 55 deg, 2-10 m, 60 deg).
    trials, share, seed
        Monte Carlo trials, the share of surface voxels cracked per trial, the seed.
    sm
        The flight's final map: with it the study is also run on the inspectable surface.
    spacing
        Surface sample spacing (m; default ``res / 4``).

    Returns
    -------
    dict
        ``found_mean`` / ``found_std``: the share of the cracks found per trial. A trial puts a
        crack on ``share`` of the voxels holding true bridge surface (uniformly, without
        replacement), each at a uniformly random point of the surface inside its voxel (one of
        the voxel's surface samples); a crack is found when some photo sees that point: in its
        frustum and band, at an incidence within the limit, with the first ray hit on the point
        (:func:`gatsbi_cli.mission.score.truth_seen`). Nothing is taken from the planner's map
        or bookkeeping. The same study on two smaller surfaces: ``exposed_*``, the surface not
        covered by other geometry (2 cm out along its normal is outside every closed part of
        the mesh: a deck face resting on a pier is not), and with ``sm`` ``inspectable_*``, the
        surface some known free voxel of the map at least 1 m from the mesh sees within the
        band and the incidence limit (:func:`gatsbi_cli.mission.score.truth_inspectable`).
        ``*_seen_fraction``: the share of that surface seen.
    """
    import open3d as o3d

    from gatsbi_cli.mission.score import truth_inspectable, truth_samples, truth_seen

    judge = judge or Judge()
    pts, nrm, _ = truth_samples(world, spacing or res / 4.0, seed)
    if len(pts) == 0:
        raise SimError("the world has no bridge surface to put cracks on")
    scene = world.scene()
    seen = truth_seen(scene, pts, nrm, photos, judge)
    probe = o3d.core.Tensor.from_numpy(np.ascontiguousarray(pts + 0.02 * nrm, dtype=np.float32))
    exposed = scene.compute_occupancy(probe, nsamples=3).numpy() == 0
    codes = pack_keys(np.floor(pts / res).astype(np.int64))
    rng = np.random.default_rng(seed)
    out: dict[str, float | int] = {
        "surface_samples": int(len(pts)),
        "trials": trials,
        "photos": int(len(photos.position)),
        "exposed_fraction": round(float(exposed.mean()), 4),
    }
    parts = [("", np.ones(len(pts), dtype=bool)), ("exposed_", exposed)]
    if sm is not None:
        parts.append(("inspectable_", truth_inspectable(scene, pts, nrm, sm, judge, seed)))
    for name, mask in parts:
        n, m, found = _draw(codes[mask], seen[mask], share, trials, rng)
        out[f"{name}surface_voxels"] = n
        out[f"{name}cracks_per_trial"] = m
        out[f"{name}seen_fraction" if name else "seen_surface_fraction"] = round(
            float(seen[mask].mean()) if mask.any() else 0.0, 4
        )
        out[f"{name}found_mean"] = round(float(found.mean()), 4)
        out[f"{name}found_std"] = round(float(found.std()), 4)
    return out


def _draw(
    codes: NDArray[np.int64],
    seen: NDArray[np.bool_],
    share: float,
    trials: int,
    rng: np.random.Generator,
) -> tuple[int, int, NDArray[np.float64]]:
    """Cracks on ``share`` of the voxels of the samples ``codes`` (packed keys), each at one of its
    voxel's samples drawn uniformly; per trial, the share whose sample is ``seen``. Returns the
    voxel count, the cracks per trial and the found share of every trial."""
    if len(codes) == 0:
        return 0, 0, np.zeros(1)
    order = np.argsort(codes, kind="stable")
    _, start, count = np.unique(codes[order], return_index=True, return_counts=True)
    seen_sorted = seen[order]
    n = len(start)
    m = max(1, int(round(share * n)))
    found = np.empty(trials, dtype=np.float64)
    for i in range(trials):
        v = rng.choice(n, size=m, replace=False)
        at = start[v] + (rng.random(m) * count[v]).astype(np.int64)
        found[i] = seen_sorted[at].mean()
    return n, m, found


def crack_study(
    world: World,
    inspected_keys: NDArray[np.int64],
    res: float,
    trials: int = 10000,
    share: float = 0.1,
    seed: int = 0,
) -> dict[str, float | int]:
    """The paper's crack model on the map: cracks on ``share`` of the true bridge-surface voxels,
    ``trials`` times; a crack is found when the map voxel of the same key was inspected (V_BI).
    A surface lying on a voxel boundary whose LiDAR returns fell in the neighbouring voxel, or
    that the map never holds as an exposed bridge face, counts as not found:
    :func:`crack_study_surface` judges the true surface through the photos instead. Returns the mean and standard deviation of the found share.

    Drawing ``m`` crack voxels uniformly without replacement from ``S`` surface voxels of which
    ``g`` were inspected makes the found count hypergeometric(g, S - g, m): sampled exactly.
    """
    S = surface_voxels(world, res, seed)
    n = len(S)
    if n == 0:
        raise SimError("the world has no bridge surface to put cracks on")
    g = int(np.isin(pack_keys(S), pack_keys(inspected_keys)).sum())
    return _hypergeometric(n, g, share, trials, seed)


def _hypergeometric(n: int, g: int, share: float, trials: int, seed: int) -> dict[str, float | int]:
    """Cracks on ``share`` of ``n`` voxels of which ``g`` were inspected, ``trials`` times: the
    found count is hypergeometric(g, n - g, m), sampled exactly."""
    m = max(1, int(round(share * n)))
    found = np.random.default_rng(seed).hypergeometric(g, n - g, m, size=trials) / m
    return {
        "surface_voxels": n,
        "inspected_surface_voxels": g,
        "cracks_per_trial": m,
        "trials": trials,
        "found_mean": round(float(found.mean()), 4),
        "found_std": round(float(found.std()), 4),
    }


def crack_study_map(
    sm: SiteMap,
    inspected_keys: NDArray[np.int64],
    trials: int = 10000,
    share: float = 0.1,
    seed: int = 0,
) -> dict[str, float | int]:
    """The paper's crack model read literally, on the flight's own final map: cracks on ``share``
    of the map's bridge voxels (occupied, class bridge or inspected: every one holds LiDAR
    returns off the bridge's surface), ``trials`` times; found = the voxel is in V_BI. Counts
    only what the map holds: surface the LiDAR never returned from is no voxel here, so this
    figure is the planner's own bookkeeping (:func:`crack_study_surface` judges the true
    surface). The found count is hypergeometric, sampled exactly."""
    from gatsbi_cli.sitemap import CLASS_BRIDGE, CLASS_INSPECTED

    if sm.classes is None:
        raise SimError("the map is not segmented: no bridge voxels to put cracks on")
    vb = sm.occupied & np.isin(sm.classes, (CLASS_BRIDGE, CLASS_INSPECTED))
    n = int(vb.sum())
    if n == 0:
        raise SimError("the map holds no bridge voxel to put cracks on")
    done = pack_keys(np.asarray(inspected_keys, dtype=np.int64).reshape(-1, 3))
    g = int(np.isin(pack_keys(sm.keys[vb]), done).sum())
    return _hypergeometric(n, g, share, trials, seed)

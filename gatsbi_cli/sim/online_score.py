"""Scores of a finished online flight against the *true* mesh, and the studies' crack model."""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from gatsbi_cli.errors import SimError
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


def true_scores(world: World, result: OnlineResult, seed: int = 0) -> dict[str, float | int]:
    """Score the photos against the *true* mesh through the camera model
    (:func:`gatsbi_cli.mission.coverage.evaluate`): the share of the final inspectable voxels
    whose true bridge surface some photo saw, and of all true bridge-surface voxels."""
    from gatsbi_cli.mission.coverage import evaluate

    res = result.config.res
    photos = [(ph.position, ph.yaw, ph.pitch) for ph in result.photos]
    ik = result.inspectable_keys
    cov = evaluate(
        world.vertices,
        world.triangles,
        world.labels,
        photos,
        (ik.astype(np.float64) + 0.5) * res,
        res,
        ik,
        res,
        None,
        result.config.camera,
        seed=seed,
    )
    return {
        "true_inspectable_surface_fraction": round(cov.voxel_fraction, 4),
        "true_inspectable_voxels_with_surface": cov.voxels_total - cov.voxels_without_surface,
        "true_inspectable_voxels_seen": cov.voxels_covered,
    }


def surface_voxels(world: World, res: float, seed: int = 0) -> NDArray[np.int64]:
    """Keys ``(S, 3)`` of the voxels holding true bridge surface (sampled at ``res / 4``)."""
    from gatsbi_cli.mission.coverage import sample_surface

    pts, _ = sample_surface(world.vertices, world.triangles[world.labels == 1], res / 4.0, seed)
    return unpack_keys(np.unique(pack_keys(np.floor(pts / res).astype(np.int64))))


def crack_study(
    world: World,
    inspected_keys: NDArray[np.int64],
    res: float,
    trials: int = 10000,
    share: float = 0.1,
    seed: int = 0,
) -> dict[str, float | int]:
    """Cracks on ``share`` of the true bridge-surface voxels, ``trials`` times; a crack is found
    when its voxel was inspected. Returns the mean and standard deviation of the found share.

    Drawing ``m`` crack voxels uniformly without replacement from ``S`` surface voxels of which
    ``g`` were inspected makes the found count hypergeometric(g, S - g, m): sampled exactly.
    """
    S = surface_voxels(world, res, seed)
    n = len(S)
    if n == 0:
        raise SimError("the world has no bridge surface to put cracks on")
    g = int(np.isin(pack_keys(S), pack_keys(inspected_keys)).sum())
    m = max(1, int(round(share * n)))
    rng = np.random.default_rng(seed)
    found = rng.hypergeometric(g, n - g, m, size=trials) / m
    return {
        "surface_voxels": n,
        "inspected_surface_voxels": g,
        "cracks_per_trial": m,
        "trials": trials,
        "found_mean": round(float(found.mean()), 4),
        "found_std": round(float(found.std()), 4),
    }

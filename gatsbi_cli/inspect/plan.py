"""The plan: GTSP instance of the viewpoints plus the sidecar that turns a tour into a mission.

Files written by :func:`write_plan` for ``site.gtsp``:

- ``site.gtsp``: GTSPLIB (``TYPE : GTSP``), set 1 = the start vertex (vertex 1), then one set per
  inspectable cluster. Costs are rounded Euclidean distances in centimetres
  (``nint(100 * metres)``): ``EXPLICIT`` ``FULL_MATRIX`` up to :data:`FULL_MATRIX_MAX` vertices,
  above that ``EUC_3D`` with a ``NODE_COORD_SECTION`` in centimetres (same costs, TSPLIB nint).
- ``site.gtsp.json``: JSON artifact ``gatsbi-plan`` version 1; columnar per vertex (index i is
  GTSPLIB vertex i + 1) and per cluster (index k is GTSPLIB set k + 1).
"""

from __future__ import annotations

import os
import re
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import cast

import numpy as np
from numpy.typing import NDArray

from gatsbi_cli.documents import PlanCounts, PlanMeta
from gatsbi_cli.errors import PlanError
from gatsbi_cli.fileio import atomic_group, read_json_artifact, write_json_artifact
from gatsbi_cli.gtsp import GtspInstance
from gatsbi_cli.inspect.candidates import (
    REASONS,
    Candidates,
    altitude_reference,
    find_candidates,
    start_position,
)
from gatsbi_cli.inspect.view import FACE_NAMES, ViewConfig
from gatsbi_cli.sitemap import CLASS_INSPECTED, SiteMap

PLAN_KIND = "gatsbi-plan"
PLAN_VERSION = 1
FULL_MATRIX_MAX = 3000
COST_RULE = "nint(100 * Euclidean distance in metres)"


@dataclass
class Plan:
    """A GTSP instance with its sidecar body and the summary counts.

    Attributes
    ----------
    instance : GtspInstance
        Set 1 (index 0) is the start vertex; then one set per inspectable cluster (paper model) or
        per chosen photo with its alternatives (cover model).
    meta : PlanMeta
        The sidecar body written to ``site.gtsp.json`` (see :mod:`gatsbi_cli.documents`).
    counts : PlanCounts
        The ``gatsbi plan --json`` summary (also ``meta["counts"]``).
    """

    instance: GtspInstance
    meta: PlanMeta
    counts: PlanCounts

    @property
    def positions(self) -> NDArray[np.float64]:
        """Vertex positions ``(n, 3)`` in the map frame."""
        return np.asarray(self.meta["vertices"]["position"], dtype=np.float64).reshape(-1, 3)

    @property
    def view(self) -> ViewConfig:
        return ViewConfig.from_json(self.meta["view"])


def gtsp_instance(
    name: str, sets: list[NDArray[np.int64]], pos: NDArray[np.float64], comment: str
) -> GtspInstance:
    """The GTSP over vertex positions: a FULL_MATRIX of :func:`cost_matrix` up to
    :data:`FULL_MATRIX_MAX` vertices, EUC_3D coordinates in centimetres above (same costs).

    Parameters
    ----------
    name : str
        The instance's ``NAME``.
    sets : list of ndarray of int64
        The vertices (0-based) of each set; set 0 is the start.
    pos : ndarray, shape (n, 3)
        Vertex positions, map frame, metres.
    comment : str
        The ``COMMENT`` line.

    Returns
    -------
    GtspInstance
    """
    n = len(pos)
    if n <= FULL_MATRIX_MAX:
        return GtspInstance(name, n, sets, "EXPLICIT", matrix=cost_matrix(pos), comment=comment)
    return GtspInstance(
        name, n, sets, "EUC_3D", coords=pos * 100.0, comment=comment + "; EUC_3D coordinates in cm"
    )


def cost_matrix(pos: NDArray[np.float64]) -> NDArray[np.int64]:
    """Rounded Euclidean distances in centimetres, ``nint(100 * metres)``.

    Parameters
    ----------
    pos : ndarray, shape (n, 3)
        Positions, metres.

    Returns
    -------
    ndarray, shape (n, n), int64
    """
    from scipy.spatial.distance import cdist

    return np.floor(cdist(pos * 100.0, pos * 100.0) + 0.5).astype(np.int64)


def _name_of(sm: SiteMap) -> str:
    stem = Path(sm.source).stem if sm.source else "site"
    name = re.sub(r"[^A-Za-z0-9_.-]+", "_", stem) or "site"
    return name if re.match(r"[A-Za-z0-9_]", name) else "site_" + name  # GLNS wants NAME : \w


def plan_paper(
    sm: SiteMap,
    cfg: ViewConfig,
    name: str | None = None,
    progress: Callable[[str], None] | None = None,
) -> Plan:
    """The paper's plan: candidate viewpoints of every bridge cluster, one GTSP set per
    inspectable cluster (see the module docstring for the files).

    Parameters
    ----------
    sm : SiteMap
        A segmented map.
    cfg : ViewConfig
        The View model (distance band, cone, clearance, altitude limits, start).
    name : str, optional
        The instance's ``NAME``; default: from the map's source.
    progress : callable, optional
        ``progress(message)`` is told the step being worked on.

    Returns
    -------
    Plan

    Raises
    ------
    PlanError
        The map is not segmented, no cluster can be inspected (the message counts the reasons),
        or no start position is in free space.
    """
    say = progress or (lambda _m: None)
    t0 = time.perf_counter()
    say("viewpoint tests and lines of sight")
    cand = find_candidates(sm, cfg)
    say("start vertex and GTSP instance")
    alt_ref, alt_src = altitude_reference(sm, cfg)
    start, takeoff = start_position(sm, cfg, cand.clearance, alt_ref, cand.grid)
    t1 = time.perf_counter()

    inspectable = np.array([r == "" for r in cand.reason], dtype=bool)
    if not inspectable.any():
        raise _none_inspectable(cand.reason)
    new_id = np.cumsum(inspectable)  # bridge cluster -> set index (set 0 is the start)
    n_view = len(cand.position)
    pos = np.vstack([start[None, :], cand.position])
    cl = np.concatenate([[0], new_id[cand.cluster]]).astype(np.int64)
    m = int(inspectable.sum()) + 1
    bounds = np.searchsorted(cl, np.arange(m + 1))
    sets = [np.arange(bounds[k], bounds[k + 1], dtype=np.int64) for k in range(m)]
    nm = name or _name_of(sm)
    comment = (
        f"gatsbi plan of {sm.source or 'map'}: view {cfg.view_min:g}:{cfg.view_max:g} m, cone "
        f"{cfg.cone_deg:g} deg, clearance {cand.clearance:g} m, res {sm.res:g} m, inspect_res "
        f"{cfg.inspect_res if cfg.inspect_res is not None else sm.res:g} m; set 1 = start; costs "
        f"{COST_RULE} (cm); metadata in the .json sidecar"
    )
    inst = gtsp_instance(nm, sets, pos, comment)
    t2 = time.perf_counter()

    counts = _paper_counts(sm, cand, inspectable, inst, (t0, t1, t2))
    view = cfg.to_json()
    view["clearance"] = cand.clearance
    view["max_candidates_effective"] = int(cand.max_candidates)
    view["clearance_rule"] = (
        "distance from the viewpoint to every point of every occupied voxel cube"
    )
    view["alt_reference_z"] = alt_ref
    view["alt_reference"] = alt_src
    ccent = cand.cluster_center[inspectable]
    meta: PlanMeta = {
        "name": nm,
        "model": "paper",
        "frame": sm.frame,
        "res": sm.res,
        "map_source": sm.source,
        "home": sm.home.to_json() if sm.home else None,
        "cost_unit": "cm",
        "cost_rule": COST_RULE,
        "weight_type": inst.weight_type,
        "start_vertex": 0,
        "takeoff_ground": [float(v) for v in takeoff],
        "view": view,
        "vertices": {
            "position": _rows(pos),
            "cluster": cl.tolist(),
            "kind": ["start"] + ["view"] * n_view,
            "target": _rows(np.vstack([start[None, :], cand.cluster_center[cand.cluster]])),
            "voxel": [None, *_rows(cand.voxel)],
            "aim": [None, *_rows(cand.aim)],
            "face": [None] + [FACE_NAMES[int(f)] for f in cand.face],
            "yaw": [0.0] + [round(float(v), 6) + 0.0 for v in cand.yaw],
            "pitch": [0.0] + [round(float(v), 4) + 0.0 for v in cand.pitch],
            "distance": [0.0] + [round(float(v), 4) for v in cand.distance],
            "angle": [0.0] + [round(float(v), 4) for v in cand.angle],
        },
        "clusters": {
            "center": [[round(float(v), 6) for v in start], *_rows(ccent)],
            "kind": ["start"] + ["voxel" if cfg.inspect_res is None else "cell"] * len(ccent),
            "voxels": [0, *cand.cluster_voxels[inspectable].tolist()],
        },
        "uninspectable": [
            {
                "center": _rows(cand.cluster_center[c : c + 1])[0],
                "reason": r,
                "voxels": int(cand.cluster_voxels[c]),
            }
            for c, r in enumerate(cand.reason)
            if r
        ],
        "counts": counts,
    }
    return Plan(inst, meta, counts)


def _paper_counts(
    sm: SiteMap,
    cand: Candidates,
    inspectable: NDArray[np.bool_],
    inst: GtspInstance,
    times: tuple[float, float, float],
) -> PlanCounts:
    """The ``counts`` of a paper-model plan (``times``: start, candidates done, instance done)."""
    t0, t1, t2 = times
    assert sm.classes is not None
    n_bridge = int(len(cand.cluster_voxels) and cand.cluster_voxels.sum())
    return {
        "bridge_voxels": n_bridge,
        "inspected_voxels_skipped": int(((sm.classes == CLASS_INSPECTED) & sm.occupied).sum()),
        "clusters_to_inspect": int(len(cand.reason)),
        "inspectable": int(inspectable.sum()),
        "uninspectable": int((~inspectable).sum()),
        "uninspectable_by_reason": _by_reason(cand.reason),
        "inspectable_voxels": int(cand.cluster_voxels[inspectable].sum()),
        "candidates_found": int(cand.candidates_found),
        "sight_lines": int(cand.sight_lines),
        "max_candidates": int(cand.max_candidates),
        "vertices": inst.n,
        "clusters": len(inst.sets),
        "weight_type": inst.weight_type,
        "time_s": {
            **{k: round(v, 4) for k, v in cand.timings.items()},
            "start_s": round(t1 - t0 - sum(cand.timings.values()), 4),
            "instance_s": round(t2 - t1, 4),
            "total_s": round(t2 - t0, 4),
        },
    }


def _none_inspectable(reasons: list[str]) -> PlanError:
    why: dict[str, int] = {}
    for r in reasons:
        why[r] = why.get(r, 0) + 1
    return PlanError(
        f"none of the {len(reasons)} bridge clusters can be inspected ("
        + ", ".join(f"{k}: {v}" for k, v in why.items())
        + "); try a wider --view band or --cone, --unknown-is-free, a smaller --clearance or "
        "--gimbal-pitch -90:90"
    )


def _by_reason(reasons: list[str]) -> dict[str, int]:
    """Clusters per reason, in the order of REASONS, reasons without clusters left out."""
    by = {r: 0 for r in REASONS}
    for r in reasons:
        if r:
            by[r] += 1
    return {k: v for k, v in by.items() if v}


def _rows(a: NDArray[np.float64]) -> list[list[float]]:
    return [[round(float(v), 6) for v in row] for row in np.asarray(a).reshape(-1, 3)]


def sidecar_path(path: str | os.PathLike[str]) -> Path:
    """The sidecar beside an instance: ``path + '.json'``.

    Parameters
    ----------
    path : str or os.PathLike
        The instance file.

    Returns
    -------
    Path
    """
    return Path(str(path) + ".json")


def write_plan(plan: Plan, path: str | os.PathLike[str]) -> None:
    """Write the GTSPLIB instance to ``path`` and the sidecar to ``path + '.json'``, both or
    neither (atomically).

    Parameters
    ----------
    plan : Plan
        The plan to write.
    path : str or os.PathLike
        The instance file (``-`` is refused: a plan is two files).

    Raises
    ------
    PlanError
        ``path`` is ``-``.
    GatsbiError
        A file cannot be written.
    """
    from gatsbi_cli.gtsp import write_gtsplib

    if str(path) == "-":
        raise PlanError(
            "a plan is two files (instance + .json sidecar); give -o FILE.gtsp, not '-'"
        )
    with atomic_group(path, sidecar_path(path)) as (tmp_instance, tmp_sidecar):
        write_gtsplib(plan.instance, tmp_instance)
        write_json_artifact(tmp_sidecar, PLAN_KIND, PLAN_VERSION, plan.meta)


def read_plan(path: str | os.PathLike[str]) -> Plan:
    """Read an instance and its sidecar and check they describe the same vertices and sets.

    Parameters
    ----------
    path : str or os.PathLike
        The instance (``site.gtsp``) or its sidecar (``site.gtsp.json``).

    Returns
    -------
    Plan

    Raises
    ------
    PlanError
        A file is missing, of another kind or version, or the two come from different runs.
    InstanceError
        The instance is not valid GTSPLIB.
    """
    from gatsbi_cli.gtsp import read_gtsplib

    p = str(path)
    inst_path = p[: -len(".json")] if p.endswith(".gtsp.json") else p
    if not Path(inst_path).is_file():
        raise PlanError(
            f"plan instance {inst_path!r} does not exist; make it with 'gatsbi plan MAP -o {Path(inst_path).name}'"
        )
    meta = read_json_artifact(sidecar_path(inst_path), PLAN_KIND, PLAN_VERSION, error=PlanError)
    inst = read_gtsplib(inst_path)
    try:
        cl = np.asarray(meta["vertices"]["cluster"], dtype=np.int64)
        npos = len(meta["vertices"]["position"])
    except (KeyError, TypeError, ValueError):
        raise PlanError(
            f"{str(sidecar_path(inst_path))!r} lacks vertices.position/cluster"
        ) from None
    if npos != inst.n or len(cl) != inst.n:
        raise PlanError(
            f"sidecar {str(sidecar_path(inst_path))!r} describes {npos} vertices but {inst_path!r} has "
            f"{inst.n}; they come from different runs, re-run 'gatsbi plan'"
        )
    for k, s in enumerate(inst.sets):
        if not np.all(cl[s] == k):
            raise PlanError(
                f"set {k + 1} of {inst_path!r} does not match the sidecar's clusters; re-run 'gatsbi plan'"
            )
    meta.pop("format", None)
    meta.pop("version", None)
    doc = cast(PlanMeta, meta)  # vertices checked above; the rest is read where it is used
    return Plan(inst, doc, PlanCounts(**doc.get("counts", {})))

"""The shapes of the JSON documents that several stages share, as :class:`typing.TypedDict`.

Each describes the body of one artifact as gatsbi writes it (the ``format``/``version`` tag of
:func:`gatsbi_cli.fileio.write_json_artifact` is not part of the body). Keys that only one plan
model writes are optional. This module imports nothing of gatsbi, so any stage may use it.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any, TypedDict


class PlanVertexColumns(TypedDict, total=False):
    """``vertices`` of a plan sidecar: one column per field, index i is GTSPLIB vertex i + 1.

    Vertex 0 is the start; its ``voxel``, ``aim``, ``face`` (and ``gsd_mm``) are None. A goal
    without an orientation (the frontier baseline's) has None ``yaw``, ``pitch`` and ``target``.
    """

    position: list[list[float]]
    cluster: list[int]
    kind: list[str]
    target: Sequence[list[float] | None]
    voxel: list[list[float] | None]
    aim: list[list[float] | None]
    face: list[str | None]
    yaw: Sequence[float | None]
    pitch: Sequence[float | None]
    distance: list[float]
    angle: list[float]
    faces: list[int]
    area_m2: list[float]
    gsd_mm: list[float | None]


class PlanClusters(TypedDict):
    """``clusters`` of a plan sidecar: index k is GTSPLIB set k + 1 (set 1 is the start)."""

    center: list[list[float]]
    kind: list[str]
    voxels: list[int]


class UninspectableJson(TypedDict):
    """One entry of ``uninspectable``: a bridge cluster no viewpoint can see, and why."""

    center: list[float]
    reason: str
    voxels: int


class PlanCounts(TypedDict, total=False):
    """``counts`` of a plan sidecar (the ``gatsbi plan --json`` summary).

    Both models: clusters and vertices, the uninspectable ones by reason, times per step in
    ``time_s``. ``--model cover`` adds the surface areas (m2 per face class) and photo counts.
    """

    model: str
    bridge_voxels: int
    inspected_voxels_skipped: int
    clusters_to_inspect: int
    inspectable: int
    uninspectable: int
    uninspectable_by_reason: dict[str, int]
    inspectable_voxels: int
    candidates_found: int
    sight_lines: int
    max_candidates: int
    vertices: int
    clusters: int
    weight_type: str
    time_s: dict[str, float]
    surface_voxels: int
    surface_faces: int
    surface_area_m2: dict[str, float]
    inspectable_area_m2: dict[str, float]
    planned_area_m2: dict[str, float]
    planned_fraction: float
    photos_greedy: int
    photos: int
    alternatives: int
    lattice_m: float
    lattice_positions: int
    fill_positions: int
    orientations: int
    photographed_before_area_m2: dict[str, float]
    photos_at_judged_incidence: int


class HomeJson(TypedDict):
    """A geo-reference as :meth:`gatsbi_cli.geo.GeoHome.to_json` writes it."""

    lat: float
    lon: float
    alt: float
    p_map: list[float]
    source: str


class PlanMeta(TypedDict, total=False):
    """The body of a plan sidecar ``site.gtsp.json`` (artifact ``gatsbi-plan`` version 1).

    ``view`` is :meth:`gatsbi_cli.inspect.view.ViewConfig.to_json` with the effective clearance
    and altitude reference added; ``camera`` (cover model) is
    :meth:`gatsbi_cli.inspect.camera.Camera.to_json`.
    """

    name: str
    model: str
    frame: str
    res: float
    map_source: str | None
    home: HomeJson | None
    cost_unit: str
    cost_rule: str
    weight_type: str
    start_vertex: int
    takeoff_ground: list[float]
    view: dict[str, Any]
    camera: dict[str, Any]
    vertices: PlanVertexColumns
    clusters: PlanClusters
    uninspectable: list[UninspectableJson]
    counts: PlanCounts

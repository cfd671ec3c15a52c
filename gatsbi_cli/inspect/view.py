"""The View model: which free-space points may photograph which voxel face.

A face of a bridge voxel is *viewable* from a point ``P`` when

- the distance from the face centre ``F`` to ``P`` lies in ``[view_min, view_max]``;
- the angle between ``P - F`` and the face's outward normal is at most ``cone_deg``;
- the camera pitch that puts ``F`` on the optical axis from ``P`` lies in ``gimbal_pitch``
  (degrees, 0 level, negative down): side faces need a level or down-looking camera for
  viewpoints at or above the face, the top face a down-looking one, the underside (``-z``) an
  up-looking one (``gimbal_pitch`` max > 0);
- and the line of sight and the viewpoint tests of :mod:`gatsbi_cli.inspect.candidates` pass.

Everything that depends only on the offset between a voxel and a candidate voxel is computed
once per face direction here (:func:`offset_table`).
"""

from __future__ import annotations

import math
import numbers
from dataclasses import asdict, dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray

from gatsbi_cli.errors import UsageError
from gatsbi_cli.inspect.camera import DEFAULT_CAMERA, Camera

#: Face directions in a fixed order; index = face code used by the kernels.
FACE_NAMES: tuple[str, ...] = ("+x", "-x", "+y", "-y", "+z", "-z")
FACE_NORMALS: NDArray[np.int64] = np.array(
    [[1, 0, 0], [-1, 0, 0], [0, 1, 0], [0, -1, 0], [0, 0, 1], [0, 0, -1]], dtype=np.int64
)

#: Candidates kept per cluster when ``max_candidates`` is None (0 keeps all of them).
AUTO_MAX_CANDIDATES = 30
#: Numerical slack on angles (degrees) and distances (metres) so that exact cases are inclusive.
ANGLE_EPS_DEG = 1e-7
DIST_EPS = 1e-9

MODELS = ("cover", "paper")
PAPER_GIMBAL = (-90.0, 0.0)

Box = tuple[tuple[float, float, float], tuple[float, float, float]]


@dataclass
class ViewConfig:
    """Viewing-cone and viewpoint options of ``gatsbi plan`` (all lengths in metres).

    view_min, view_max: distance band from the face centre; cone_deg: half-angle around the face
    normal, in [0, 90); clearance: minimum distance from a viewpoint to every point of every
    voxel that is not known free, occupied or unknown (None: 1 m + one map voxel, which keeps
    1 m from the real surface, see :mod:`gatsbi_cli.clearance`); min_alt, max_alt: limits
    on the viewpoint height above the altitude reference (home ``p_map`` z, else the take-off z);
    keep_out: axis-aligned boxes ``((x0, y0, z0), (x1, y1, z1))`` no viewpoint may lie in;
    gimbal_pitch: (min, max) camera pitch in degrees; unknown_is_free: unknown voxels do not block
    the line of sight (viewpoints stay in known free space); inspect_res: inspection cell size
    (None: the map resolution, one cluster per voxel); max_candidates: viewpoints kept per cluster
    by farthest-point sampling (None: automatic, see :func:`auto_max_candidates`; 0: all);
    start: take-off point (None: the map's take-off).

    model: ``cover`` (photos chosen by their camera footprints over the exposed surface, see
    :mod:`gatsbi_cli.inspect.cover`) or ``paper`` (one GTSP set per voxel/cell, viewing cone,
    as in the GATSBI paper; with ``gimbal_pitch`` unset it uses -90:0 as gatsbi 0.1 did);
    camera: the :class:`Camera` (field of view, image width, gimbal range used when
    ``gimbal_pitch`` is None); max_incidence: largest angle (deg) between a sight line and the
    surface normal for a face to count as photographed (cover model); gsd: millimetres per
    pixel at the far end of the band (sets ``view_max`` through the camera; None: ``view_max``).
    """

    view_min: float = 2.0
    view_max: float = 10.0
    cone_deg: float = 20.0
    clearance: float | None = None
    min_alt: float | None = None
    max_alt: float | None = None
    keep_out: list[Box] = field(default_factory=list)
    gimbal_pitch: tuple[float, float] | None = None
    unknown_is_free: bool = False
    inspect_res: float | None = None
    max_candidates: int | None = None
    start: tuple[float, float, float] | None = None
    model: str = "cover"
    camera: Camera = DEFAULT_CAMERA
    max_incidence: float = 60.0
    gsd: float | None = None

    def __post_init__(self) -> None:
        self.check()

    def check(self) -> None:
        """Raise :class:`UsageError` on a bad value, naming the option and how to fix it."""
        for name in ("view_min", "view_max", "cone_deg"):
            v = getattr(self, name)
            if not isinstance(v, (int, float)) or not math.isfinite(v):
                raise UsageError(f"{name} {v!r} must be a finite number")
        if self.view_min < 0 or self.view_max <= self.view_min:
            raise UsageError(
                f"--view {self.view_min!r}:{self.view_max!r}: need 0 <= MIN < MAX metres, e.g. --view 2:10"
            )
        if not (0.0 <= self.cone_deg < 90.0):
            raise UsageError(
                f"--cone {self.cone_deg!r} must be a half-angle in degrees with 0 <= cone < 90, e.g. --cone 20"
            )
        if self.clearance is not None and (not math.isfinite(self.clearance) or self.clearance < 0):
            raise UsageError(f"--clearance {self.clearance!r} must be a distance >= 0 metres")
        for name in ("min_alt", "max_alt"):
            v = getattr(self, name)
            if v is not None and not math.isfinite(v):
                raise UsageError(f"--{name.replace('_', '-')} {v!r} must be a finite number")
        if self.min_alt is not None and self.max_alt is not None and self.min_alt >= self.max_alt:
            raise UsageError(f"--min-alt {self.min_alt!r} must be below --max-alt {self.max_alt!r}")
        if self.model not in MODELS:
            raise UsageError(f"--model {self.model!r} must be one of {', '.join(MODELS)}")
        if not isinstance(self.camera, Camera):
            raise UsageError(f"camera {self.camera!r} is not a Camera")
        mi = self.max_incidence
        if not isinstance(mi, (int, float)) or not math.isfinite(mi) or not 0 < mi < 90:
            raise UsageError(
                f"--max-incidence {mi!r} must be degrees with 0 < angle < 90, e.g. --max-incidence 60"
            )
        if self.gsd is not None:
            far = self.camera.distance_for_gsd(float(self.gsd))
            if far <= self.view_min:
                raise UsageError(
                    f"--gsd {self.gsd!r} mm gives a far distance of {far:.2f} m with camera "
                    f"{self.camera.name!r}, not beyond the near end {self.view_min!r} m of --view; "
                    "ask for a coarser GSD or a smaller MIN"
                )
        if self.gimbal_pitch is not None:
            lo, hi = (float(v) for v in self.gimbal_pitch)
            if not (-90.0 <= lo <= hi <= 90.0):
                raise UsageError(
                    f"--gimbal-pitch {lo!r}:{hi!r} must be MIN:MAX degrees within -90..90 with MIN <= MAX, "
                    "e.g. --gimbal-pitch -90:0 (0 level, negative down)"
                )
            self.gimbal_pitch = (lo, hi)
        if self.inspect_res is not None and (
            not math.isfinite(self.inspect_res) or self.inspect_res <= 0
        ):
            raise UsageError(f"--inspect-res {self.inspect_res!r} must be a cell size > 0 metres")
        if self.max_candidates is not None:
            if not isinstance(self.max_candidates, numbers.Integral) or self.max_candidates < 0:
                raise UsageError(
                    f"--max-candidates {self.max_candidates!r} must be an integer >= 0 (0 keeps all)"
                )
            self.max_candidates = int(self.max_candidates)
        boxes: list[Box] = []
        for box in self.keep_out:
            try:
                lo3 = tuple(float(v) for v in box[0])
                hi3 = tuple(float(v) for v in box[1])
            except (TypeError, ValueError, IndexError):
                raise UsageError(f"keep-out box {box!r} must be ((x0,y0,z0), (x1,y1,z1))") from None
            if (
                len(lo3) != 3
                or len(hi3) != 3
                or not all(a < b for a, b in zip(lo3, hi3, strict=True))
            ):
                raise UsageError(
                    f"--keep-out {box!r} must have x0<x1, y0<y1, z0<z1, e.g. --keep-out 0,0,0:5,5,20"
                )
            boxes.append((lo3, hi3))  # type: ignore[arg-type]
        self.keep_out = boxes
        if self.start is not None:
            s = tuple(float(v) for v in self.start)
            if len(s) != 3 or not all(math.isfinite(v) for v in s):
                raise UsageError(f"--start {self.start!r} must be x,y,z metres in the map frame")
            self.start = s  # type: ignore[assignment]

    @property
    def gimbal(self) -> tuple[float, float]:
        """The effective gimbal pitch range: the option, else the camera's (cover model) or
        -90:0 (paper model, as gatsbi 0.1)."""
        if self.gimbal_pitch is not None:
            return self.gimbal_pitch
        return self.camera.gimbal_pitch if self.model == "cover" else PAPER_GIMBAL

    @property
    def far(self) -> float:
        """The far end of the distance band: from ``gsd`` through the camera, else ``view_max``."""
        if self.gsd is not None:
            return float(self.camera.distance_for_gsd(float(self.gsd)))
        return float(self.view_max)

    def clearance_for(self, res: float) -> float:
        """The effective clearance: the option, else 1 m + one voxel (see
        :mod:`gatsbi_cli.clearance`).

        Parameters
        ----------
        res : float
            Map resolution, metres.

        Returns
        -------
        float
            Metres.
        """
        from gatsbi_cli.clearance import default_clearance

        return default_clearance(res) if self.clearance is None else float(self.clearance)

    def to_json(self) -> dict[str, Any]:
        """The options as written into the plan sidecar's ``view`` (and ``params.json``), with the
        effective gimbal range and far distance added.

        Returns
        -------
        dict
            One key per field (boxes and tuples as lists, the camera as
            :meth:`~gatsbi_cli.inspect.camera.Camera.to_json`), plus ``gimbal_effective`` and
            ``view_max_effective``.
        """
        d = asdict(self)
        d["keep_out"] = [[list(lo), list(hi)] for lo, hi in self.keep_out]
        d["gimbal_pitch"] = list(self.gimbal_pitch) if self.gimbal_pitch is not None else None
        d["gimbal_effective"] = list(self.gimbal)
        d["view_max_effective"] = self.far
        d["camera"] = self.camera.to_json()
        d["start"] = list(self.start) if self.start is not None else None
        return d

    @classmethod
    def from_json(cls, d: dict[str, Any]) -> ViewConfig:
        """The inverse of :meth:`to_json`; keys that are not fields are ignored, a missing
        ``model`` is the paper's (sidecars of gatsbi 0.1).

        Parameters
        ----------
        d : dict
            A :meth:`to_json` body, e.g. a plan sidecar's ``view``.

        Returns
        -------
        ViewConfig

        Raises
        ------
        UsageError
            A value out of range (as the options would be refused).
        """
        keys = {f for f in cls.__dataclass_fields__}
        kw = {k: v for k, v in d.items() if k in keys}
        if kw.get("keep_out"):
            kw["keep_out"] = [(tuple(lo), tuple(hi)) for lo, hi in kw["keep_out"]]
        if kw.get("gimbal_pitch") is not None:
            kw["gimbal_pitch"] = tuple(kw["gimbal_pitch"])
        if kw.get("start") is not None:
            kw["start"] = tuple(kw["start"])
        if isinstance(kw.get("camera"), dict):
            kw["camera"] = Camera.from_json(kw["camera"])
        if "model" not in kw:
            kw["model"] = "paper"  # sidecars of gatsbi 0.1 (no model recorded)
        return cls(**kw)


def auto_max_candidates(n_clusters: int) -> int:
    """The automatic per-cluster cap on candidates: keep the instance near 3000 vertices,
    between 4 and 30 a cluster.

    Parameters
    ----------
    n_clusters : int
        Clusters to inspect.

    Returns
    -------
    int
    """
    if n_clusters <= 0:
        return AUTO_MAX_CANDIDATES
    return int(min(AUTO_MAX_CANDIDATES, max(4, 3000 // n_clusters)))


def camera_angles(vec: NDArray[np.float64]) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Yaw and pitch of a camera looking along each vector; a straight-down or straight-up
    view has yaw 0.

    Parameters
    ----------
    vec : ndarray, shape (N, 3)
        Viewing directions (any length > 0).

    Returns
    -------
    yaw : ndarray, shape (N,)
        Radians, ENU, counter-clockwise from east.
    pitch : ndarray, shape (N,)
        Degrees, 0 level, negative down.
    """
    v = np.asarray(vec, dtype=np.float64).reshape(-1, 3)
    horiz = np.hypot(v[:, 0], v[:, 1])
    yaw = np.where(horiz > 1e-12, np.arctan2(v[:, 1], v[:, 0]), 0.0)
    pitch = np.degrees(np.arctan2(v[:, 2], horiz))
    return yaw, pitch


@dataclass
class OffsetTable:
    """Candidate offsets of one face direction, all in a fixed order (nearest first).

    offsets: (M, 3) int64 voxel offsets from the target voxel to the candidate voxel;
    distance: (M,) metres from the face centre; angle: (M,) degrees off the face normal;
    yaw: (M,) rad and pitch: (M,) deg of the camera looking from the candidate to the face centre.
    """

    offsets: NDArray[np.int64]
    distance: NDArray[np.float64]
    angle: NDArray[np.float64]
    yaw: NDArray[np.float64]
    pitch: NDArray[np.float64]


def offset_table(face: int, res: float, cfg: ViewConfig) -> OffsetTable:
    """All voxel offsets whose centre is in the band, the cone and the gimbal range of one
    face direction, nearest first.

    Parameters
    ----------
    face : int
        Face direction, an index into :data:`FACE_NAMES`.
    res : float
        Map resolution, metres.
    cfg : ViewConfig
        The View model.

    Returns
    -------
    OffsetTable
    """
    r = int(math.ceil(cfg.view_max / res)) + 1
    ax = np.arange(-r, r + 1, dtype=np.int64)
    o = np.stack(np.meshgrid(ax, ax, ax, indexing="ij"), axis=-1).reshape(-1, 3)
    n = FACE_NORMALS[face]
    v = (o.astype(np.float64) - 0.5 * n) * res  # face centre -> candidate centre
    dist = np.linalg.norm(v, axis=1)
    along = v @ n.astype(np.float64)
    with np.errstate(invalid="ignore", divide="ignore"):
        cosang = np.where(dist > 0, along / np.maximum(dist, 1e-300), -1.0)
    angle = np.degrees(np.arccos(np.clip(cosang, -1.0, 1.0)))
    keep = (
        (dist >= cfg.view_min - DIST_EPS)
        & (dist <= cfg.view_max + DIST_EPS)
        & (along > 0)
        & (angle <= cfg.cone_deg + ANGLE_EPS_DEG)
    )
    yaw, pitch = camera_angles(-v)
    lo, hi = cfg.gimbal_pitch if cfg.gimbal_pitch is not None else PAPER_GIMBAL
    keep &= (pitch >= lo - ANGLE_EPS_DEG) & (pitch <= hi + ANGLE_EPS_DEG)
    idx = np.flatnonzero(keep)
    order = np.lexsort((angle[idx], dist[idx]))
    idx = idx[order]
    return OffsetTable(o[idx], dist[idx], angle[idx], yaw[idx], pitch[idx])

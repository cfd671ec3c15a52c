"""A spinning multi-beam LiDAR (VLP-16 class) cast into a :class:`~gatsbi_cli.sim.world.World`.

Lidar frame: x forward at azimuth 0, z the spin axis; beam ``ring`` 0 is the lowest elevation.
One firing = one azimuth column of all beams at one instant; a sweep of ``360 / azimuth_step``
columns lasts ``1 / rate_hz`` s and every column is cast from the sensor pose at its own instant
(motion distortion), so a cloud's points are each expressed in the lidar frame of their firing.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from gatsbi_cli.errors import SimError
from gatsbi_cli.sim.mesh import rpy_matrix

# diffuse reflectivity per label: other (vegetation, poles, earth), bridge (concrete/steel), ground
_REFLECTIVITY = np.array([0.3, 0.55, 0.2], dtype=np.float64)


@dataclass(frozen=True)
class LidarConfig:
    """Sensor model. Angles in degrees, distances in metres.

    ``extrinsic``: base_link -> lidar as (x, y, z, roll, pitch, yaw); the default rolls the
    sensor 90 deg so its spin plane is vertical (containing the body's forward axis) and the
    16-beam fan spreads sideways, as bridge-inspection rigs mount it.
    """

    beams: int = 16
    fov_deg: tuple[float, float] = (-15.0, 15.0)
    azimuth_step_deg: float = 0.4
    rate_hz: float = 10.0
    max_range: float = 100.0
    min_range: float = 0.3
    noise: float = 0.02
    dropout: float = 0.01
    extrinsic: tuple[float, float, float, float, float, float] = (0.1, 0.0, -0.12, 90.0, 0.0, 0.0)

    def validate(self) -> None:
        """Raise SimError naming the bad parameter."""
        if not (1 <= self.beams <= 128):
            raise SimError(f"beams {self.beams!r} must be between 1 and 128")
        lo, hi = self.fov_deg
        if not (-90.0 <= lo <= hi <= 90.0) or (self.beams > 1 and lo == hi):
            raise SimError(
                f"vertical field of view {self.fov_deg!r} must satisfy -90 <= low < high <= 90 degrees"
            )
        if not (0.05 <= self.azimuth_step_deg <= 10.0):
            raise SimError(
                f"--azimuth-step {self.azimuth_step_deg!r} must be between 0.05 and 10 degrees"
            )
        if not (1.0 <= self.rate_hz <= 50.0):
            raise SimError(f"lidar rate {self.rate_hz!r} Hz must be between 1 and 50")
        if not (0.0 <= self.min_range < self.max_range <= 1000.0):
            raise SimError(
                f"ranges {self.min_range!r}..{self.max_range!r} m must satisfy 0 <= min < max <= 1000"
            )
        if not (0.0 <= self.noise <= 1.0):
            raise SimError(f"--noise {self.noise!r} m must be between 0 and 1")
        if not (0.0 <= self.dropout < 1.0):
            raise SimError(f"--dropout {self.dropout!r} must be a fraction in [0, 1)")
        if len(self.extrinsic) != 6 or not all(math.isfinite(v) for v in self.extrinsic):
            raise SimError(
                f"extrinsic {self.extrinsic!r} must be six finite numbers x,y,z,roll,pitch,yaw"
            )

    @property
    def columns(self) -> int:
        """Firings per sweep."""
        return max(1, int(round(360.0 / self.azimuth_step_deg)))

    def elevations(self) -> NDArray[np.float64]:
        """Beam elevations ``(beams,)`` radians, ascending (ring order)."""
        return np.radians(np.linspace(self.fov_deg[0], self.fov_deg[1], self.beams)).astype(
            np.float64
        )

    def azimuths(self) -> NDArray[np.float64]:
        """Column azimuths ``(columns,)`` radians in firing order."""
        return np.arange(self.columns, dtype=np.float64) * (2.0 * math.pi / self.columns)

    def directions(self) -> NDArray[np.float64]:
        """Unit ray directions in the lidar frame ``(columns, beams, 3)``."""
        az = self.azimuths()[:, None]
        el = self.elevations()[None, :]
        return np.stack(
            [
                np.cos(el) * np.cos(az),
                np.cos(el) * np.sin(az),
                np.broadcast_to(np.sin(el), (len(az), el.shape[1])),
            ],
            axis=-1,
        )

    def T_base_lidar(self) -> NDArray[np.float64]:
        """Homogeneous ``(4, 4)`` pose of the lidar in base_link."""
        x, y, z, r, p, yw = self.extrinsic
        T = np.eye(4)
        T[:3, :3] = rpy_matrix(math.radians(r), math.radians(p), math.radians(yw))
        T[:3, 3] = (x, y, z)
        return T


@dataclass
class RayHits:
    """Result of casting ``R`` rays: ``range (R,) float64`` (NaN = no return),
    ``label (R,) uint8`` (0 for no return), ``hit (R,) bool``, ``cos_incidence (R,) float64``."""

    range: NDArray[np.float64]
    label: NDArray[np.uint8]
    hit: NDArray[np.bool_]
    cos_incidence: NDArray[np.float64]


def cast_rays(
    world: object,
    origins: NDArray[np.float64],
    directions: NDArray[np.float64],
    min_range: float = 0.0,
    max_range: float = math.inf,
) -> RayHits:
    """Cast rays ``origins (R, 3)`` + t ``directions (R, 3)`` (unit) into ``world`` (exact ranges)."""
    from gatsbi_cli.sim.world import World, _tensor

    if not isinstance(world, World):
        raise SimError(f"cast_rays needs a World, got {type(world).__name__}")
    o = np.asarray(origins, dtype=np.float64).reshape(-1, 3)
    d = np.asarray(directions, dtype=np.float64).reshape(-1, 3)
    rays = _tensor(np.hstack([o, d]).astype(np.float32))
    ans = world.scene().cast_rays(rays)
    t = ans["t_hit"].numpy().astype(np.float64)
    prim = ans["primitive_ids"].numpy().astype(np.int64)
    normals = ans["primitive_normals"].numpy().astype(np.float64)
    hit = (
        np.isfinite(t)
        & (prim >= 0)
        & (prim < len(world.labels))
        & (t >= min_range)
        & (t <= max_range)
    )
    rng = np.where(hit, t, np.nan)
    label = np.zeros(len(t), dtype=np.uint8)
    label[hit] = world.labels[prim[hit]]
    cosi = np.abs(np.einsum("ij,ij->i", normals, d))
    cosi[~hit] = 0.0
    return RayHits(rng, label, hit, cosi)


def intensity_of(hits: RayHits, rng: np.random.Generator) -> NDArray[np.float32]:
    """Velodyne-like 0..255 intensity from label reflectivity, incidence and range; 0 without return."""
    refl = _REFLECTIVITY[np.minimum(hits.label, len(_REFLECTIVITY) - 1)]
    r = np.where(hits.hit, hits.range, 1.0)
    val = (
        255.0
        * refl
        * (0.3 + 0.7 * hits.cos_incidence)
        * np.minimum(1.0, 20.0 / np.maximum(r, 1e-3)) ** 0.3
    )
    val = val + rng.normal(0.0, 2.0, size=len(val))
    return np.where(hits.hit, np.clip(val, 0.0, 255.0), 0.0).astype(np.float32)


@dataclass
class Sweep:
    """One sweep, ``R = columns * beams`` rays in firing order (column-major, ring fastest).

    ``points_lidar (R, 3) float64``: each return in the lidar frame of its own firing, NaN for no
    return or a drop-out; ``range (R,)`` noisy range (NaN likewise); ``intensity (R,) float32``;
    ``ring (R,) uint16``; ``label (R,) uint8`` (0 without return); ``time (R,) float32`` s after
    the sweep start; ``hit (R,) bool`` (a return, dropped or not); ``dropped (R,) bool``.
    """

    points_lidar: NDArray[np.float64]
    range: NDArray[np.float64]
    intensity: NDArray[np.float32]
    ring: NDArray[np.uint16]
    label: NDArray[np.uint8]
    time: NDArray[np.float32]
    hit: NDArray[np.bool_]
    dropped: NDArray[np.bool_]


def sweep(
    world: object,
    cfg: LidarConfig,
    p_map_base: NDArray[np.float64],
    R_map_base: NDArray[np.float64],
    rng: np.random.Generator,
) -> Sweep:
    """Cast one sweep; column ``c`` fires from body pose ``p_map_base[c] (3,)``, ``R_map_base[c] (3, 3)``.

    Pass the same pose for every column to simulate a sensor without motion distortion.
    """
    dirs_lidar = cfg.directions()  # (C, B, 3)
    C, Bm = dirs_lidar.shape[:2]
    p = np.asarray(p_map_base, dtype=np.float64).reshape(-1, 3)
    R = np.asarray(R_map_base, dtype=np.float64).reshape(-1, 3, 3)
    if len(p) != C or len(R) != C:
        raise SimError(
            f"sweep needs {C} column poses (one per firing), got {len(p)} positions and {len(R)} rotations"
        )
    T_bl = cfg.T_base_lidar()
    R_ml = R @ T_bl[:3, :3]
    origins = p + np.einsum("cij,j->ci", R, T_bl[:3, 3])
    dirs_map = np.einsum("cij,cbj->cbi", R_ml, dirs_lidar).reshape(-1, 3)
    hits = cast_rays(world, np.repeat(origins, Bm, axis=0), dirs_map, cfg.min_range, cfg.max_range)
    noisy = (
        hits.range + rng.normal(0.0, cfg.noise, size=len(hits.range))
        if cfg.noise > 0
        else hits.range.copy()
    )
    dropped = hits.hit & (rng.random(len(noisy)) < cfg.dropout)
    inten = intensity_of(hits, rng)
    noisy[dropped] = np.nan
    pts = dirs_lidar.reshape(-1, 3) * noisy[:, None]
    label = hits.label.copy()
    inten[dropped] = 0.0
    label[dropped] = 0
    period = 1.0 / cfg.rate_hz
    return Sweep(
        points_lidar=pts,
        range=noisy,
        intensity=inten,
        ring=np.tile(np.arange(Bm, dtype=np.uint16), C),
        label=label,
        time=np.repeat(np.arange(C) * (period / C), Bm).astype(np.float32),
        hit=hits.hit,
        dropped=dropped,
    )

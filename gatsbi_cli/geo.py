"""Geo-reference of the map frame and the one place WGS84 conversion happens (pymap3d).

The map frame is ENU, metres, z up. A :class:`GeoHome` ties a point of the map frame
(``p_map``, usually the take-off pose matched with the first valid NavSatFix) to a WGS84
position. ``lat``/``lon`` in degrees, ``alt`` metres above the ellipsoid/AMSL as the source gave it.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray

from gatsbi_cli.errors import GatsbiError


@dataclass(frozen=True)
class GeoHome:
    """WGS84 position ``(lat, lon, alt)`` of the map-frame point ``p_map``."""

    lat: float
    lon: float
    alt: float
    p_map: tuple[float, float, float] = (0.0, 0.0, 0.0)
    source: str = ""
    extra: dict[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        if (
            not (-90.0 <= self.lat <= 90.0)
            or not (-180.0 <= self.lon <= 180.0)
            or not math.isfinite(self.alt)
        ):
            raise GatsbiError(
                f"home {self.lat!r},{self.lon!r},{self.alt!r} is not a valid latitude,longitude,altitude"
            )

    def to_json(self) -> dict[str, Any]:
        return {
            "lat": self.lat,
            "lon": self.lon,
            "alt": self.alt,
            "p_map": list(self.p_map),
            "source": self.source,
        }

    @classmethod
    def from_json(cls, d: dict[str, Any] | None) -> GeoHome | None:
        if d is None:
            return None
        x, y, z = (float(v) for v in d.get("p_map", (0.0, 0.0, 0.0)))
        return cls(
            float(d["lat"]), float(d["lon"]), float(d["alt"]), (x, y, z), str(d.get("source", ""))
        )

    def map_to_geodetic(self, p_map: NDArray[np.float64]) -> NDArray[np.float64]:
        """Map-frame points ``(N, 3)`` -> ``(N, 3)`` of lat, lon (degrees), alt (metres)."""
        import pymap3d

        p = np.asarray(p_map, dtype=np.float64).reshape(-1, 3) - np.asarray(self.p_map)
        lat, lon, alt = pymap3d.enu2geodetic(
            p[:, 0], p[:, 1], p[:, 2], self.lat, self.lon, self.alt
        )
        return np.column_stack([lat, lon, alt])

    def geodetic_to_map(self, lla: NDArray[np.float64]) -> NDArray[np.float64]:
        """``(N, 3)`` lat, lon, alt -> map-frame points ``(N, 3)``."""
        import pymap3d

        q = np.asarray(lla, dtype=np.float64).reshape(-1, 3)
        e, n, u = pymap3d.geodetic2enu(q[:, 0], q[:, 1], q[:, 2], self.lat, self.lon, self.alt)
        return np.column_stack([e, n, u]) + np.asarray(self.p_map)


def parse_home(text: str) -> GeoHome:
    """Parse ``LAT,LON,ALT`` (the ``--home`` option)."""
    parts = text.split(",")
    try:
        lat, lon, alt = (float(v) for v in parts)
    except ValueError:
        raise GatsbiError(
            f"--home {text!r} must be LAT,LON,ALT in degrees and metres, e.g. 38.98,-76.94,40"
        ) from None
    return GeoHome(lat, lon, alt, source="--home")


def yaw_enu_to_mavlink(yaw_enu_rad: float) -> float:
    """ENU yaw (radians, counter-clockwise from east) -> MAVLink heading (degrees clockwise from north, [0, 360))."""
    return (90.0 - math.degrees(yaw_enu_rad)) % 360.0


def yaw_mavlink_to_enu(heading_deg: float) -> float:
    """MAVLink heading (degrees clockwise from north) -> ENU yaw in radians in (-pi, pi]."""
    a = math.radians(90.0 - heading_deg)
    return math.atan2(math.sin(a), math.cos(a))

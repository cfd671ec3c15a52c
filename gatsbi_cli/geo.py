"""Geo-reference of the map frame and the one place WGS84 conversion happens (pymap3d).

The map frame is ENU, metres, z up. A :class:`GeoHome` ties a point of the map frame
(``p_map``, usually the take-off pose matched with the first valid NavSatFix) to a WGS84
position. ``lat``/``lon`` in degrees, ``alt`` metres above the WGS84 ellipsoid (what a ROS
NavSatFix reports; ``--home`` takes mean-sea-level altitude and converts it).

Mean sea level is the EGM96 geoid: :func:`geoid_undulation` interpolates the 15' EGM96 grid
``egm96_15.gtx`` that Debian's ``proj-data`` package ships, through pyproj's ``vgridshift``.
:func:`check_home_near` refuses a ``--home`` far from the log's own NavSatFix.
"""

from __future__ import annotations

import functools
import math
import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from gatsbi_cli.documents import HomeJson
from gatsbi_cli.errors import GatsbiError


@dataclass(frozen=True)
class GeoHome:
    """WGS84 position of the map-frame point ``p_map``.

    Attributes
    ----------
    lat, lon : float
        Degrees.
    alt : float
        Metres above the WGS84 ellipsoid (what a NavSatFix reports).
    p_map : (float, float, float)
        The map-frame point at that position, metres.
    source : str
        Where it came from (``--home``, a NavSatFix topic).
    extra : dict
        Anything else a caller keeps with it (not written by :meth:`to_json`).

    Raises
    ------
    GatsbiError
        Latitude or longitude out of range, or an altitude that is not finite.
    """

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

    def to_json(self) -> HomeJson:
        """The home as stored in artifacts.

        Returns
        -------
        HomeJson
            Degrees, ellipsoidal metres, the map point it sits at and its source.
        """
        return {
            "lat": self.lat,
            "lon": self.lon,
            "alt": self.alt,
            "p_map": list(self.p_map),
            "source": self.source,
        }

    @classmethod
    def from_json(cls, d: dict[str, Any] | None) -> GeoHome | None:
        """The inverse of :meth:`to_json`.

        Parameters
        ----------
        d : dict, optional
            A :meth:`to_json` body; ``p_map`` defaults to the origin, ``source`` to empty.

        Returns
        -------
        GeoHome or None
            None when ``d`` is None.

        Raises
        ------
        GatsbiError
            Values out of range.
        """
        if d is None:
            return None
        x, y, z = (float(v) for v in d.get("p_map", (0.0, 0.0, 0.0)))
        return cls(
            float(d["lat"]), float(d["lon"]), float(d["alt"]), (x, y, z), str(d.get("source", ""))
        )

    def map_to_geodetic(self, p_map: NDArray[np.float64]) -> NDArray[np.float64]:
        """Map-frame points to WGS84.

        Parameters
        ----------
        p_map : ndarray, shape (N, 3)
            Map-frame points (ENU), metres.

        Returns
        -------
        ndarray, shape (N, 3), float64
            Latitude, longitude (degrees) and ellipsoidal height (metres).
        """
        import pymap3d

        p = np.asarray(p_map, dtype=np.float64).reshape(-1, 3) - np.asarray(self.p_map)
        lat, lon, alt = pymap3d.enu2geodetic(
            p[:, 0], p[:, 1], p[:, 2], self.lat, self.lon, self.alt
        )
        return np.column_stack([lat, lon, alt])

    def geodetic_to_map(self, lla: NDArray[np.float64]) -> NDArray[np.float64]:
        """WGS84 positions to map-frame points.

        Parameters
        ----------
        lla : ndarray, shape (N, 3)
            Latitude, longitude (degrees) and ellipsoidal height (metres).

        Returns
        -------
        ndarray, shape (N, 3), float64
            Map-frame points (ENU), metres.
        """
        import pymap3d

        q = np.asarray(lla, dtype=np.float64).reshape(-1, 3)
        e, n, u = pymap3d.geodetic2enu(q[:, 0], q[:, 1], q[:, 2], self.lat, self.lon, self.alt)
        return np.column_stack([e, n, u]) + np.asarray(self.p_map)


GEOID = "EGM96"
GEOID_GRIDS = ("egm96_15.gtx", "us_nga_egm96_15.tif")
GEOID_DIRS = ("/usr/share/proj", "/usr/local/share/proj")
HOME_MAX_KM = 5.0


def _grid_dirs() -> list[Path]:
    dirs = [os.environ.get(k, "") for k in ("PROJ_DATA", "PROJ_LIB")]
    out = [Path(p) for d in dirs for p in d.split(os.pathsep) if p]
    out += [Path(d) for d in GEOID_DIRS]
    try:
        import pyproj

        out.append(Path(pyproj.datadir.get_data_dir()))
    except Exception:  # noqa: BLE001 - pyproj without a data dir still has the system ones
        pass
    return out


def geoid_grid() -> Path:
    """Path of the EGM96 grid file (Debian's ``proj-data`` ``egm96_15.gtx``).

    Returns
    -------
    Path

    Raises
    ------
    GatsbiError
        No grid found; the message says what to install.
    """
    for d in _grid_dirs():
        for name in GEOID_GRIDS:
            if (d / name).is_file():
                return d / name
    raise GatsbiError(
        "mean-sea-level altitudes need the EGM96 geoid grid egm96_15.gtx, not found in "
        + ", ".join(str(d) for d in _grid_dirs())
        + "; install it with 'apt-get install proj-data' (Debian/Ubuntu) or set PROJ_DATA"
    )


@functools.lru_cache(maxsize=1)
def _geoid_transformer() -> Any:
    from pyproj import Transformer

    grid = geoid_grid()
    return Transformer.from_pipeline(
        "+proj=pipeline +step +proj=unitconvert +xy_in=deg +xy_out=rad "
        f"+step +proj=vgridshift +grids={grid} +multiplier=1 "
        "+step +proj=unitconvert +xy_in=rad +xy_out=deg"
    )


def geoid_undulation(lat: ArrayLike, lon: ArrayLike) -> NDArray[np.float64]:
    """EGM96 geoid height ``N`` (metres above the WGS84 ellipsoid): ``h_ellipsoid = h_msl + N``.

    Parameters
    ----------
    lat, lon : array_like
        Degrees, of one shape.

    Returns
    -------
    ndarray of float64
        The shape of ``lat``.

    Raises
    ------
    GatsbiError
        The EGM96 grid is missing.
    """
    la = np.asarray(lat, dtype=np.float64)
    lo = np.asarray(lon, dtype=np.float64)
    _, _, n = _geoid_transformer().transform(lo.ravel(), la.ravel(), np.zeros(la.size))
    out = np.asarray(n, dtype=np.float64).reshape(la.shape)
    if not np.all(np.isfinite(out)) or np.any(np.abs(out) > 120.0):
        raise GatsbiError(
            f"the EGM96 grid {str(geoid_grid())!r} gave no valid geoid height at {lat!r},{lon!r}"
        )
    return out


def ellipsoid_to_msl(lat: ArrayLike, lon: ArrayLike, h: ArrayLike) -> NDArray[np.float64]:
    """Ellipsoidal height to EGM96 mean-sea-level altitude.

    Parameters
    ----------
    lat, lon : array_like
        Degrees.
    h : array_like
        Metres above the WGS84 ellipsoid.

    Returns
    -------
    ndarray of float64
        Metres above mean sea level.
    """
    return np.asarray(h, dtype=np.float64) - geoid_undulation(lat, lon)


def msl_to_ellipsoid(lat: ArrayLike, lon: ArrayLike, h: ArrayLike) -> NDArray[np.float64]:
    """EGM96 mean-sea-level altitude to ellipsoidal height.

    Parameters
    ----------
    lat, lon : array_like
        Degrees.
    h : array_like
        Metres above mean sea level.

    Returns
    -------
    ndarray of float64
        Metres above the WGS84 ellipsoid.
    """
    return np.asarray(h, dtype=np.float64) + geoid_undulation(lat, lon)


def parse_home(text: str, alt_is_msl: bool = True) -> GeoHome:
    """Parse the ``--home`` option.

    Parameters
    ----------
    text
        ``LAT,LON,ALT``: WGS84 degrees; ALT metres above mean sea level (EGM96).
    alt_is_msl
        False takes ALT as the ellipsoidal height itself (``gatsbi sim`` writes it into the
        NavSatFix as given).

    Returns
    -------
    GeoHome
        The home with its ellipsoidal height, like a NavSatFix.

    Raises
    ------
    GatsbiError
        Not three numbers, out of range, or the EGM96 grid is missing.
    """
    parts = text.split(",")
    try:
        lat, lon, alt = (float(v) for v in parts)
    except ValueError:
        raise GatsbiError(
            f"--home {text!r} must be LAT,LON,ALT in degrees and metres, e.g. 38.98,-76.94,40"
        ) from None
    GeoHome(lat, lon, alt)  # range check before the geoid look-up
    if not alt_is_msl:
        return GeoHome(lat, lon, alt, source="--home")
    h = float(msl_to_ellipsoid(lat, lon, alt))
    return GeoHome(lat, lon, h, source="--home", extra={"alt_msl": alt, "datum": GEOID})


def distance_m(lat1: float, lon1: float, lat2: float, lon2: float) -> float:
    """Geodesic distance between two WGS84 points (pymap3d's Vincenty).

    Parameters
    ----------
    lat1, lon1, lat2, lon2 : float
        Degrees.

    Returns
    -------
    float
        Metres.
    """
    from pymap3d.vincenty import vdist

    if (lat1, lon1) == (lat2, lon2):
        return 0.0
    d = vdist(lat1, lon1, lat2, lon2)
    return float(np.asarray(d[0] if isinstance(d, tuple) else d))


def check_home_near(
    home: GeoHome, reference: GeoHome | None, force: bool = False, max_km: float = HOME_MAX_KM
) -> str | None:
    """Refuse a ``--home`` more than ``max_km`` from the log's own geo-reference.

    Parameters
    ----------
    home : GeoHome
        The home given.
    reference : GeoHome, optional
        The log's NavSatFix home; None: nothing to compare, the home passes.
    force : bool
        Let a far home through with a note.
    max_km : float
        The distance allowed.

    Returns
    -------
    str or None
        The note when ``force`` lets a far home through, else None.

    Raises
    ------
    GatsbiError
        The home is farther than ``max_km`` and ``force`` is not set (the message names the
        distance and a likely swap of latitude and longitude).
    """
    if reference is None:
        return None
    d = distance_m(home.lat, home.lon, reference.lat, reference.lon)
    if d <= max_km * 1000.0:
        return None
    where = (
        f"--home {home.lat:.6f},{home.lon:.6f} is {d / 1000.0:.1f} km from the log's own "
        f"NavSatFix ({reference.lat:.6f},{reference.lon:.6f})"
    )
    if force:
        return where + "; used anyway (--force)"
    swapped = (
        -90.0 <= home.lon <= 90.0
        and distance_m(home.lon, home.lat, reference.lat, reference.lon) <= max_km * 1000.0
    )
    raise GatsbiError(
        where
        + (" (latitude and longitude swapped?)" if swapped else "")
        + f"; more than {max_km:g} km away is refused, pass --force if the log's fix is wrong"
    )


def yaw_enu_to_mavlink(yaw_enu_rad: float) -> float:
    """ENU yaw to a MAVLink heading: ``(90 - degrees(yaw)) mod 360``.

    Parameters
    ----------
    yaw_enu_rad : float
        Radians, counter-clockwise from east.

    Returns
    -------
    float
        Degrees clockwise from north, in ``[0, 360)``.
    """
    return (90.0 - math.degrees(yaw_enu_rad)) % 360.0


def yaw_mavlink_to_enu(heading_deg: float) -> float:
    """MAVLink heading to ENU yaw.

    Parameters
    ----------
    heading_deg : float
        Degrees clockwise from north.

    Returns
    -------
    float
        Radians counter-clockwise from east, in ``(-pi, pi]``.
    """
    a = math.radians(90.0 - heading_deg)
    return math.atan2(math.sin(a), math.cos(a))

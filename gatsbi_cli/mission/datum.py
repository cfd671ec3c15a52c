"""Absolute mission altitudes above mean sea level (EGM96) instead of the WGS84 ellipsoid.

The builder places the mission through a :class:`~gatsbi_cli.geo.GeoHome`, whose altitude is
ellipsoidal (a NavSatFix's, or ``--home`` converted). Every absolute altitude a mission file
calls "AMSL" - the planned home, frame-0 items, the KML/GeoJSON/CSV points - is turned into
EGM96 mean-sea-level altitude here, once per :class:`Mission`, before any writer runs.
Relative altitudes (frame 3, the default) do not change.
"""

from __future__ import annotations

import numpy as np

from gatsbi_cli.geo import GEOID, geoid_undulation
from gatsbi_cli.mission.model import FRAME_GLOBAL, Mission

DATUM_KEY = "altitude_datum"
DATUM_TEXT = f"{GEOID} mean sea level (geoid heights from the 15' EGM96 grid)"


def is_msl(m: Mission) -> bool:
    """True when the mission records its altitudes as EGM96 mean sea level."""
    return m.params.get(DATUM_KEY) == DATUM_TEXT


def to_msl(m: Mission) -> Mission:
    """Convert ``m``'s absolute altitudes from ellipsoidal to EGM96 MSL in place (idempotent)."""
    if is_msl(m):
        return m
    h = m.home_lla
    m.home_lla = (h[0], h[1], h[2] - float(geoid_undulation(h[0], h[1])))
    if m.route_lla:
        r = np.asarray(m.route_lla, dtype=np.float64)
        n = geoid_undulation(r[:, 0], r[:, 1])
        m.route_lla = [
            (float(a), float(b), float(c))
            for a, b, c in zip(r[:, 0], r[:, 1], r[:, 2] - n, strict=True)
        ]
    if m.photos:
        n = geoid_undulation([p.lat for p in m.photos], [p.lon for p in m.photos])
        for p, dn in zip(m.photos, n, strict=True):
            p.alt_amsl = float(p.alt_amsl - dn)
    absolute = [it for it in m.items if it.frame == FRAME_GLOBAL and it.has_position]
    if absolute:
        n = geoid_undulation([it.lat for it in absolute], [it.lon for it in absolute])
        for it, dn in zip(absolute, n, strict=True):
            it.params[6] = float(it.params[6] - dn)
    m.params[DATUM_KEY] = DATUM_TEXT
    return m

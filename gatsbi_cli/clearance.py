"""The clearance rule shared by every command: what distance to the voxel boxes keeps a
mission 1 m from the real surface.

A LiDAR map marks a voxel free when rays pass through it, and grazing rays can pass through a
voxel that the true surface cuts: the surface can then lie anywhere inside a free-marked voxel
next to an occupied one, up to one voxel edge from the nearest occupied box. Keeping
``SURFACE_CLEARANCE_M + res`` from the boxes therefore keeps ``SURFACE_CLEARANCE_M`` from the
surface, and a measured box distance ``d`` bounds the distance to the surface from below by
``d - res`` (see :func:`surface_bound`). Measured on both sample bridges against the true mesh
(README: "Safety").
"""

from __future__ import annotations

SURFACE_CLEARANCE_M = 1.0
"""Metres every default keeps between a leg or a viewpoint and the real surface."""


def default_clearance(res: float) -> float:
    """The default distance from viewpoints and legs to occupied and unknown voxel boxes:
    1 m + one voxel, so that the real surface is at least 1 m away.

    Parameters
    ----------
    res : float
        Map resolution, metres.

    Returns
    -------
    float
        Metres.
    """
    return SURFACE_CLEARANCE_M + float(res)


def surface_bound(box_clearance: float, res: float) -> float:
    """Lower bound on the distance to the real surface of a point ``box_clearance`` from the
    nearest occupied voxel box (the surface may lie anywhere in a voxel's box).

    Parameters
    ----------
    box_clearance : float
        Distance to the nearest occupied voxel box, metres.
    res : float
        Map resolution, metres.

    Returns
    -------
    float
        Metres, at least 0.
    """
    return max(0.0, float(box_clearance) - float(res))


def below_default_warning(clearance: float, res: float) -> str | None:
    """A warning line when ``clearance`` gives less than the safe default.

    Parameters
    ----------
    clearance : float
        The clearance asked for, metres.
    res : float
        Map resolution, metres.

    Returns
    -------
    str or None
        The warning (with the surface distance it still guarantees), else None.
    """
    safe = default_clearance(res)
    if clearance + 1e-9 >= safe:
        return None
    return (
        f"warning: clearance {clearance:g} m is below the safe default {safe:g} m "
        f"({SURFACE_CLEARANCE_M:g} m + one {res:g} m voxel); legs may pass as close as "
        f"{surface_bound(clearance, res):.2f} m to the real surface"
    )

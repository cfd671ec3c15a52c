"""The inspection camera: field of view, image width, gimbal pitch range; GSD and footprints.

A :class:`Camera` is a pinhole with a horizontal and a vertical field of view (degrees), an
optional image width in pixels (for the ground sampling distance, GSD) and the pitch range of
its gimbal (degrees, 0 level, negative down). It can be given by its fields of view or by its
sensor size and focal length (:meth:`Camera.from_sensor`). Presets of common inspection cameras
are in :data:`PRESETS`; :func:`parse_camera` reads the ``--camera`` option.

Frame of one photo at ENU yaw ``psi`` (radians, CCW from east) and pitch ``theta`` (degrees):
forward ``f = (cos theta cos psi, cos theta sin psi, sin theta)``, right ``r = (sin psi,
-cos psi, 0)``, up ``u = r x f`` (no roll). A point ``P`` seen from ``C`` lies in the frustum when
``(P - C) . f > 0``, ``|(P - C) . r| <= tan(hfov / 2) (P - C) . f`` and ``|(P - C) . u| <=
tan(vfov / 2) (P - C) . f``.
"""

from __future__ import annotations

import math
import re
from dataclasses import asdict, dataclass
from typing import Any, overload

import numpy as np
from numpy.typing import NDArray

from gatsbi_cli.errors import UsageError


@dataclass(frozen=True)
class Camera:
    """One inspection camera (see the module docstring).

    name: label; hfov_deg, vfov_deg: full fields of view in (0, 180); width_px: image width in
    pixels (None: no GSD); gimbal_pitch: (min, max) degrees within -90..90; source: where the
    numbers come from.
    """

    name: str = "generic"
    hfov_deg: float = 70.0
    vfov_deg: float = 55.0
    width_px: int | None = 4000
    gimbal_pitch: tuple[float, float] = (-90.0, 30.0)
    source: str = ""

    def __post_init__(self) -> None:
        for k in ("hfov_deg", "vfov_deg"):
            v = getattr(self, k)
            if not isinstance(v, (int, float)) or not math.isfinite(v) or not 0 < v < 180:
                raise UsageError(f"camera {k} {v!r} must be degrees in (0, 180)")
        if self.width_px is not None and (not isinstance(self.width_px, int) or self.width_px <= 0):
            raise UsageError(f"camera width {self.width_px!r} must be a pixel count > 0")
        lo, hi = (float(v) for v in self.gimbal_pitch)
        if not -90.0 <= lo <= hi <= 90.0:
            raise UsageError(f"camera gimbal pitch {lo!r}:{hi!r} must be MIN:MAX within -90..90")
        object.__setattr__(self, "gimbal_pitch", (lo, hi))

    @classmethod
    def from_sensor(
        cls,
        name: str,
        sensor_w_mm: float,
        sensor_h_mm: float,
        focal_mm: float,
        width_px: int | None,
        gimbal_pitch: tuple[float, float] = (-90.0, 0.0),
        source: str = "",
    ) -> Camera:
        """A camera from its sensor size and focal length (millimetres): fov = 2 atan(s / 2f)."""
        if not (sensor_w_mm > 0 and sensor_h_mm > 0 and focal_mm > 0):
            raise UsageError(
                f"camera sensor {sensor_w_mm!r}x{sensor_h_mm!r} mm and focal length {focal_mm!r} mm "
                "must be > 0"
            )
        h = 2.0 * math.degrees(math.atan(sensor_w_mm / (2.0 * focal_mm)))
        v = 2.0 * math.degrees(math.atan(sensor_h_mm / (2.0 * focal_mm)))
        return cls(name, round(h, 3), round(v, 3), width_px, gimbal_pitch, source)

    @property
    def tilts_up(self) -> bool:
        return self.gimbal_pitch[1] > 0.0

    @overload
    def gsd_mm(self, distance: float) -> float | None: ...
    @overload
    def gsd_mm(self, distance: NDArray[np.float64]) -> NDArray[np.float64] | None: ...
    def gsd_mm(self, distance: float | NDArray[np.float64]) -> float | NDArray[np.float64] | None:
        """Ground sampling distance (mm per pixel) at ``distance`` metres, straight on (a float
        for a float, an array for an array); None when the camera's pixel width is unknown."""
        if self.width_px is None:
            return None
        d = np.asarray(distance, dtype=np.float64)
        g = 1000.0 * d * 2.0 * math.tan(math.radians(self.hfov_deg / 2.0)) / self.width_px
        return float(g) if g.ndim == 0 else g

    def distance_for_gsd(self, gsd_mm: float) -> float:
        """The distance (m) at which one pixel spans ``gsd_mm`` millimetres, straight on."""
        if self.width_px is None:
            raise UsageError(
                f"--gsd needs the camera's image width; camera {self.name!r} has none "
                "(give --camera HFOVxVFOV:WIDTH, e.g. 70x55:4000)"
            )
        if not (math.isfinite(gsd_mm) and gsd_mm > 0):
            raise UsageError(f"--gsd {gsd_mm!r} must be millimetres per pixel > 0, e.g. --gsd 2")
        return gsd_mm / 1000.0 * self.width_px / (2.0 * math.tan(math.radians(self.hfov_deg / 2)))

    def to_json(self) -> dict[str, Any]:
        d = asdict(self)
        d["gimbal_pitch"] = list(self.gimbal_pitch)
        return d

    @classmethod
    def from_json(cls, d: dict[str, Any] | None) -> Camera:
        if not d:
            return DEFAULT_CAMERA
        kw = {k: v for k, v in d.items() if k in cls.__dataclass_fields__}
        if kw.get("gimbal_pitch") is not None:
            kw["gimbal_pitch"] = tuple(kw["gimbal_pitch"])
        return cls(**kw)


#: Presets from the makers' published specifications (sensor, focal length, image width, gimbal
#: tilt; tilt ranges beyond -90 are clipped to -90, the straight-down limit of the planner).
PRESETS: dict[str, Camera] = {
    "h20-wide": Camera.from_sensor(
        "DJI Zenmuse H20 wide",
        6.29,
        4.71,
        4.5,
        4056,
        (-90.0, 30.0),
        "1/2.3in 12 MP (4056x3040, 1.55 um), f 4.5 mm (24 mm eq.), gimbal tilt -120..+30 deg",
    ),
    "h30-wide": Camera.from_sensor(
        "DJI Zenmuse H30 wide",
        9.6,
        7.2,
        6.72,
        8064,
        (-90.0, 30.0),
        "1/1.3in 48 MP (8064x6048), f 6.72 mm (24 mm eq.); up-tilt limited to +30 deg here",
    ),
    "p1-35": Camera.from_sensor(
        "DJI Zenmuse P1 35 mm",
        35.9,
        24.0,
        35.0,
        8192,
        (-90.0, 40.0),
        "full frame 35.9x24 mm 45 MP (8192x5460), DL 35 mm lens, gimbal tilt -125..+40 deg",
    ),
    "m3e-wide": Camera.from_sensor(
        "DJI Mavic 3 Enterprise wide",
        17.3,
        13.0,
        12.29,
        5280,
        (-90.0, 35.0),
        "4/3in 20 MP (5280x3956), f 12.29 mm (24 mm eq.), gimbal tilt -90..+35 deg",
    ),
    "generic": Camera(
        "generic 70x55", 70.0, 55.0, 4000, (-90.0, 30.0), "70 x 55 deg, 4000 px, -90..+30 deg"
    ),
}
DEFAULT_CAMERA_NAME = "h20-wide"
DEFAULT_CAMERA = PRESETS[DEFAULT_CAMERA_NAME]

_FOV = re.compile(r"^\s*([0-9.]+)\s*[xX]\s*([0-9.]+)\s*(?::\s*([0-9]+))?\s*$")


def parse_camera(text: str | None) -> Camera:
    """``--camera``: a preset name, ``HFOVxVFOV[:WIDTH]`` degrees (e.g. ``70x55:4000``), or
    ``sensor:W_MMxH_MM:FOCAL_MM[:WIDTH]`` (e.g. ``sensor:35.9x24:35:8192``).

    Cameras given by numbers get the gimbal range -90:+30 unless ``--gimbal-pitch`` says otherwise.
    """
    if text is None or text == "":
        return DEFAULT_CAMERA
    key = text.strip().lower()
    if key in PRESETS:
        return PRESETS[key]
    hint = (
        f"--camera {text!r}: give a preset ({', '.join(PRESETS)}), HFOVxVFOV[:WIDTH] degrees "
        "(e.g. 70x55:4000) or sensor:WxH:FOCAL[:WIDTH] in mm (e.g. sensor:35.9x24:35:8192)"
    )
    m = _FOV.match(key)
    try:
        if m:
            w = int(m.group(3)) if m.group(3) else None
            return Camera(text.strip(), float(m.group(1)), float(m.group(2)), w, (-90.0, 30.0))
        if key.startswith("sensor:"):
            parts = key.split(":")[1:]
            if len(parts) not in (2, 3):
                raise UsageError(hint)
            sw, sh = (float(v) for v in parts[0].split("x"))
            w = int(parts[2]) if len(parts) == 3 else None
            return Camera.from_sensor(text.strip(), sw, sh, float(parts[1]), w, (-90.0, 30.0))
    except ValueError:
        raise UsageError(hint) from None
    raise UsageError(hint)


__all__ = ["DEFAULT_CAMERA", "DEFAULT_CAMERA_NAME", "PRESETS", "Camera", "parse_camera"]

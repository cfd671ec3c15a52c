"""Constants shared by the inspection kernels and their C twins (a leaf module: importing it
loads neither numba nor an extension)."""

from __future__ import annotations

#: Viewpoint stages (what a candidate voxel passed), see candidates.py for their meaning.
VP_NOT_FREE = 0
VP_ALTITUDE = 1
VP_KEEP_OUT = 2
VP_CLEARANCE = 3
VP_SEALED = 4
VP_OK = 5
VP_VISIBLE = 6

#: a neighbourhood of face centres is a plane when its smallest principal variance is below
#: this share of the middle one (the surface model's normals)
PLANAR_RATIO = 0.15

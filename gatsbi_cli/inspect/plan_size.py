"""The memory check of the planner's voxel-offset tables, before any planning starts."""

from __future__ import annotations

import math

from gatsbi_cli.errors import UsageError

#: Peak bytes per voxel offset of the planner's offset tables (offsets, vectors, distances,
#: angles, masks and their temporaries).
PLAN_BYTES_PER_OFFSET = 160
PLAN_MEMORY_SHARE = 0.5


def check_plan_size(res: float, view_max: float, clearance: float | None) -> None:
    """Refuse, before planning, a view band or clearance whose voxel-offset tables (a cube of
    ``2 * distance / res`` voxels a side) cannot fit in memory, with the numbers."""
    from gatsbi_cli.fileio import available_memory, gib

    budget = PLAN_MEMORY_SHARE * available_memory()
    for option, dist in (("--view", view_max), ("--clearance", clearance)):
        if dist is None:
            continue
        side = 2.0 * math.ceil(dist / res + 0.5) + 3.0
        need = side**3 * PLAN_BYTES_PER_OFFSET
        if not need <= budget:
            fit = ((budget / PLAN_BYTES_PER_OFFSET) ** (1 / 3) - 4.0) / 2.0 * res
            raise UsageError(
                f"{option} {dist:g} m at map resolution {res:g} m needs offset tables of "
                f"{gib(need)}, {gib(budget)} available; keep {option} below {max(fit, 0):.3g} m "
                "(or plan on a coarser map)"
            )

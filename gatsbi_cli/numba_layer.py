"""The threading layer of the numba kernels that run on several threads.

numba tries TBB first; when the installed TBB is older than numba wants it prints a
``NumbaWarning`` on stderr at the first parallel call and falls back. A command's stderr is for
its own lines, so the kernels that run in parallel ask for OpenMP, then numba's own work queue,
then TBB, unless the user chose with ``NUMBA_THREADING_LAYER`` or
``NUMBA_THREADING_LAYER_PRIORITY``.
"""

from __future__ import annotations

import os

PRIORITY = ["omp", "workqueue", "tbb"]


def prefer_quiet_layer() -> None:
    """Put OpenMP and the work queue before TBB (before the first parallel kernel runs)."""
    if any(v in os.environ for v in ("NUMBA_THREADING_LAYER", "NUMBA_THREADING_LAYER_PRIORITY")):
        return
    import numba

    numba.config.THREADING_LAYER_PRIORITY = list(PRIORITY)  # type: ignore[attr-defined]

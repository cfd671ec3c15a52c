"""The 26 neighbour offsets of a safe-grid node and their lengths in node steps (a leaf module,
shared by the search kernels and their C twin)."""

from __future__ import annotations

import numpy as np

OFFSETS = np.array(
    [
        (di, dj, dk)
        for di in (-1, 0, 1)
        for dj in (-1, 0, 1)
        for dk in (-1, 0, 1)
        if (di, dj, dk) != (0, 0, 0)
    ],
    dtype=np.int64,
)
LENGTHS = np.sqrt((OFFSETS * OFFSETS).sum(axis=1)).astype(np.float64)

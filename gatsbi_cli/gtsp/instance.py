"""The GTSP instance: vertices, a partition into sets, and an integer cost between vertices.

Costs follow TSPLIB: coordinate instances keep their coordinates and compute each distance on
demand with the TSPLIB rounding rule of their ``weight_type`` (no dense n x n matrix is needed);
EXPLICIT instances carry an (n, n) int64 matrix (asymmetric allowed). Edge overrides (the route
stage's "this leg really costs c" or "this leg is impossible") are kept beside the base costs.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field, replace

import numpy as np

from gatsbi_cli.errors import InstanceError

#: Cost of a forbidden edge. Large enough that any tour using one is worse than every tour that
#: does not (for costs below ~1e9 per edge), small enough that sums of a few stay in int64 and a
#: single value fits int32 matrices.
FORBIDDEN: int = 1_000_000_000

#: Weight types with coordinates; value = coordinate dimension.
COORD_TYPES: dict[str, int] = {"EUC_2D": 2, "CEIL_2D": 2, "ATT": 2, "GEO": 2, "EUC_3D": 3}
#: Integer codes shared with the compiled solver kernels.
WEIGHT_CODES: dict[str, int] = {
    "EXPLICIT": 0,
    "EUC_2D": 1,
    "CEIL_2D": 2,
    "ATT": 3,
    "GEO": 4,
    "EUC_3D": 5,
}


def geo_radians(coords: np.ndarray) -> np.ndarray:
    """TSPLIB GEO: DDD.MM coordinates (n, 2) -> latitude/longitude radians (n, 2)."""
    pi = 3.141592
    deg = np.trunc(coords)
    minutes = coords - deg
    return pi * (deg + 5.0 * minutes / 3.0) / 180.0


def pair_costs(weight_type: str, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """TSPLIB distances between coordinate rows ``a`` (k, d) and ``b`` (k, d) -> (k,) int64.

    For GEO, ``a`` and ``b`` are already radians (see :func:`geo_radians`).
    """
    if weight_type == "GEO":
        q1 = np.cos(a[:, 1] - b[:, 1])
        q2 = np.cos(a[:, 0] - b[:, 0])
        q3 = np.cos(a[:, 0] + b[:, 0])
        arg = np.clip(0.5 * ((1.0 + q1) * q2 - (1.0 - q1) * q3), -1.0, 1.0)
        return (6378.388 * np.arccos(arg) + 1.0).astype(np.int64)
    d2 = ((a - b) ** 2).sum(axis=1)
    if weight_type == "ATT":
        r = np.sqrt(d2 / 10.0)
        t = np.floor(r + 0.5)
        return np.where(t < r, t + 1, t).astype(np.int64)
    r = np.sqrt(d2)
    if weight_type == "CEIL_2D":
        return np.ceil(r).astype(np.int64)
    return np.floor(r + 0.5).astype(np.int64)


@dataclass(eq=False)
class GtspInstance:
    """A GTSP instance.

    name: instance name; n: vertex count; sets: list of (k,) int64 0-based vertex ids partitioning
    range(n); weight_type: "EXPLICIT" or a coordinate type (EUC_2D, CEIL_2D, ATT, GEO, EUC_3D);
    matrix: (n, n) int64 for EXPLICIT; coords: (n, d) float64 for coordinate types;
    symmetric: whether cost(i, j) == cost(j, i) (EXPLICIT matrices are checked when read);
    overrides: {(i, j): cost} replacing base costs (FORBIDDEN for forbidden edges).
    """

    name: str
    n: int
    sets: list[np.ndarray]
    weight_type: str = "EXPLICIT"
    matrix: np.ndarray | None = None
    coords: np.ndarray | None = None
    comment: str = ""
    symmetric: bool = True
    overrides: dict[tuple[int, int], int] = field(default_factory=dict)

    def __post_init__(self) -> None:
        self.weight_type = self.weight_type.upper()
        self.sets = [np.asarray(s, dtype=np.int64).reshape(-1) for s in self.sets]
        if self.weight_type == "EXPLICIT":
            if self.matrix is None:
                raise InstanceError(f"instance {self.name!r}: EXPLICIT weights need a matrix")
            self.matrix = np.asarray(self.matrix, dtype=np.int64)
            if self.matrix.shape != (self.n, self.n):
                raise InstanceError(
                    f"instance {self.name!r}: matrix shape {self.matrix.shape} != ({self.n}, {self.n})"
                )
        elif self.weight_type in COORD_TYPES:
            if self.coords is None:
                raise InstanceError(f"instance {self.name!r}: {self.weight_type} needs coordinates")
            self.coords = np.asarray(self.coords, dtype=np.float64)
            dim = COORD_TYPES[self.weight_type]
            if (
                self.coords.ndim != 2
                or self.coords.shape[0] != self.n
                or self.coords.shape[1] < dim
            ):
                raise InstanceError(
                    f"instance {self.name!r}: coordinates shape {self.coords.shape} do not fit "
                    f"{self.n} vertices of {self.weight_type} (need (n, {dim}))"
                )
            self.coords = np.ascontiguousarray(self.coords[:, :dim])
            self.symmetric = True if not self.overrides else self.symmetric
        else:
            raise InstanceError(
                f"instance {self.name!r}: unknown weight type {self.weight_type!r}; "
                f"use EXPLICIT or one of {', '.join(COORD_TYPES)}"
            )
        check_partition(self.name, self.n, self.sets)
        self._set_of: np.ndarray | None = None
        self._geo: np.ndarray | None = None

    # ---- basic queries -------------------------------------------------------------------
    @property
    def m(self) -> int:
        """Number of sets."""
        return len(self.sets)

    @property
    def set_of(self) -> np.ndarray:
        """(n,) int64: the set index of every vertex."""
        if self._set_of is None:
            so = np.empty(self.n, dtype=np.int64)
            for k, s in enumerate(self.sets):
                so[s] = k
            self._set_of = so
        return self._set_of

    def solver_coords(self) -> np.ndarray | None:
        """Coordinates as the distance formula uses them (GEO: radians), or None for EXPLICIT."""
        if self.coords is None:
            return None
        if self.weight_type == "GEO":
            if self._geo is None:
                self._geo = geo_radians(self.coords)
            return self._geo
        return self.coords

    def base_costs(self, i: np.ndarray, j: np.ndarray) -> np.ndarray:
        """Base costs (no overrides) of vertex pairs ``i`` (k,), ``j`` (k,) -> (k,) int64."""
        i = np.asarray(i, dtype=np.int64)
        j = np.asarray(j, dtype=np.int64)
        if self.matrix is not None:
            return self.matrix[i, j]
        c = self.solver_coords()
        assert c is not None
        return pair_costs(self.weight_type, c[i], c[j])

    def costs(self, i: np.ndarray, j: np.ndarray) -> np.ndarray:
        """Costs of vertex pairs including overrides -> (k,) int64."""
        out = self.base_costs(i, j)
        if self.overrides:
            for k, (a, b) in enumerate(
                zip(np.asarray(i).tolist(), np.asarray(j).tolist(), strict=False)
            ):
                v = self.overrides.get((a, b))
                if v is not None:
                    out[k] = v
        return out

    def cost(self, i: int, j: int) -> int:
        """Cost of the edge from vertex ``i`` to vertex ``j`` (0-based)."""
        v = self.overrides.get((int(i), int(j)))
        if v is not None:
            return v
        return int(self.base_costs(np.array([i]), np.array([j]))[0])

    def dense_matrix(self) -> np.ndarray:
        """(n, n) int64 cost matrix including overrides (memory n*n*8 bytes: small n only)."""
        if self.matrix is not None:
            mat = self.matrix.copy()
        else:
            c = self.solver_coords()
            assert c is not None
            mat = np.empty((self.n, self.n), dtype=np.int64)
            idx = np.arange(self.n)
            for r in range(self.n):
                mat[r] = pair_costs(self.weight_type, np.broadcast_to(c[r], c.shape), c)
            mat[idx, idx] = 0
        for (a, b), v in self.overrides.items():
            mat[a, b] = v
        return mat

    def check_tour(self, tour: Sequence[int]) -> list[int]:
        """Validate a tour (one 0-based vertex per set, any order); return it as a list of ints."""
        t = [int(v) for v in tour]
        if len(t) != self.m:
            raise InstanceError(
                f"tour has {len(t)} vertices but instance {self.name!r} has {self.m} sets; "
                "a GTSP tour visits exactly one vertex of every set"
            )
        bad = [v for v in t if not 0 <= v < self.n]
        if bad:
            raise InstanceError(
                f"tour vertex {bad[0] + 1!r} (1-based) outside 1..{self.n} of instance {self.name!r}"
            )
        seen = self.set_of[np.array(t, dtype=np.int64)]
        if len(set(seen.tolist())) != self.m:
            counts = np.bincount(seen, minlength=self.m)
            k = int(np.argmax(counts != 1))
            raise InstanceError(
                f"tour visits set {k + 1} {int(counts[k])} times; it must visit every set exactly once"
            )
        return t

    def tour_cost(self, tour: Sequence[int]) -> int:
        """Cost of the closed tour visiting ``tour`` (0-based vertices) in order."""
        t = np.asarray(list(tour), dtype=np.int64)
        if t.size < 2:
            return 0
        return int(self.costs(t, np.roll(t, -1)).sum())

    # ---- derived instances ---------------------------------------------------------------
    def with_overrides(
        self, overrides: Mapping[tuple[int, int], int | None], symmetric: bool = True
    ) -> GtspInstance:
        """A copy whose edge (i, j) costs ``c`` (None: FORBIDDEN); also (j, i) when ``symmetric``.

        Vertex ids are 0-based. The original instance is not modified.
        """
        new: dict[tuple[int, int], int] = dict(self.overrides)
        for key, value in overrides.items():
            try:
                a, b = (int(key[0]), int(key[1]))
            except (TypeError, ValueError, IndexError):
                raise InstanceError(f"override key {key!r} must be a pair of vertex ids") from None
            if not (0 <= a < self.n and 0 <= b < self.n):
                raise InstanceError(
                    f"override edge {key!r} names a vertex outside 0..{self.n - 1} (0-based)"
                )
            c = FORBIDDEN if value is None else int(value)
            if c < 0:
                raise InstanceError(f"override cost {value!r} for edge {key!r} must be >= 0")
            new[(a, b)] = c
            if symmetric:
                new[(b, a)] = c
        sym = self.symmetric and all(new.get((b, a)) == c for (a, b), c in new.items())
        if self.matrix is not None:
            mat = self.matrix.copy()
            for (a, b), c in new.items():
                mat[a, b] = c
            if self.symmetric and not sym:
                sym = bool(np.array_equal(mat, mat.T))
            return replace(self, matrix=mat, overrides={}, symmetric=sym)
        return replace(self, overrides=new, symmetric=sym)


def check_partition(name: str, n: int, sets: Sequence[np.ndarray]) -> None:
    """Raise InstanceError unless ``sets`` are non-empty and partition range(n) exactly."""
    if n < 1:
        raise InstanceError(f"instance {name!r}: DIMENSION {n!r} must be at least 1")
    if not sets:
        raise InstanceError(f"instance {name!r}: no sets; GTSP_SET_SECTION must list at least one")
    owner = np.full(n, -1, dtype=np.int64)
    for k, s in enumerate(sets):
        if s.size == 0:
            raise InstanceError(
                f"instance {name!r}: set {k + 1} is empty; every set needs a vertex"
            )
        bad = s[(s < 0) | (s >= n)]
        if bad.size:
            raise InstanceError(
                f"instance {name!r}: set {k + 1} names vertex {int(bad[0]) + 1!r}, outside 1..{n}"
            )
        prev = owner[s]
        clash = np.flatnonzero(prev >= 0)
        if clash.size:
            v = int(s[clash[0]])
            other = int(prev[clash[0]])
            where = "twice in" if other == k else f"in set {other + 1} and in"
            raise InstanceError(
                f"instance {name!r}: vertex {v + 1} is {where} set {k + 1}; sets must be disjoint"
            )
        if np.unique(s).size != s.size:
            raise InstanceError(f"instance {name!r}: set {k + 1} lists a vertex twice")
        owner[s] = k
    missing = np.flatnonzero(owner < 0)
    if missing.size:
        raise InstanceError(
            f"instance {name!r}: vertex {int(missing[0]) + 1} belongs to no set "
            f"({missing.size} such vertices); every vertex must be in exactly one set"
        )


def nint(x: float) -> int:
    """TSPLIB nint: round half up."""
    return int(math.floor(x + 0.5))

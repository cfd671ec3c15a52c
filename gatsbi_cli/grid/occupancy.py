"""Sparse OctoMap-style occupancy grid: log-odds voxels in 16^3 blocks, compiled ray traversal.

:class:`OccupancyGrid` follows OctoMap's sensor model and ``insertPointCloud`` semantics
exactly (see ``../shared/formats/README.md``): per scan the origin voxel and the voxels along
each ray are updated with the miss log-odds, the end voxels with the hit log-odds, each voxel
at most once per scan, occupied winning over free; a point beyond ``max_range`` clears only up
to ``max_range`` and marks nothing occupied; a point whose end voxel is the origin voxel marks
nothing free. ``min_range`` (not an OctoMap option) drops points closer than it entirely.

Voxels never observed are unknown and hold NaN inside allocated blocks; blocks never touched
are not allocated at all, so a 500 m x 500 m x 100 m site at 0.2 m costs only what was seen.

The kernels are the C extension ``gatsbi_cli.grid._cgrid`` (built at install, no numba needed
to load it) or, where it was not built, the numba kernels of ``gatsbi_cli.grid._kernels``; both
give bit-identical maps. ``GATSBI_GRID_KERNELS=numba`` chooses the numba ones. Either is
imported on first use.
"""

from __future__ import annotations

import math
import threading
from dataclasses import asdict, dataclass
from types import ModuleType

import numpy as np
from numpy.typing import ArrayLike, NDArray

from gatsbi_cli.errors import MapError

BLOCK = 16
BLOCK_VOXELS = BLOCK**3
TREE_MAX = 32768


def logodds(p: float) -> float:
    """OctoMap's ``logodds(p)``: ``(float) log(p / (1 - p))``, returned as a Python float."""
    return float(np.float32(math.log(p / (1.0 - p))))


@dataclass(frozen=True)
class SensorModel:
    """OctoMap's occupancy sensor model (probabilities; log-odds derived as float32)."""

    prob_hit: float = 0.7
    prob_miss: float = 0.4
    clamp_min: float = 0.1192
    clamp_max: float = 0.971
    threshold: float = 0.5

    def __post_init__(self) -> None:
        checks = [
            (0.5 < self.prob_hit < 1.0, "prob_hit", self.prob_hit, "in (0.5, 1), e.g. 0.7"),
            (0.0 < self.prob_miss < 0.5, "prob_miss", self.prob_miss, "in (0, 0.5), e.g. 0.4"),
            (0.0 < self.clamp_min < 1.0, "clamp_min", self.clamp_min, "in (0, 1), e.g. 0.1192"),
            (0.0 < self.clamp_max < 1.0, "clamp_max", self.clamp_max, "in (0, 1), e.g. 0.971"),
            (0.0 < self.threshold < 1.0, "threshold", self.threshold, "in (0, 1), e.g. 0.5"),
        ]
        for ok, name, value, hint in checks:
            if not (isinstance(value, (int, float)) and ok):
                raise MapError(f"sensor model {name} {value!r} must be {hint}")
        if not (self.clamp_min < self.threshold < self.clamp_max):
            raise MapError(
                f"clamping {self.clamp_min!r}..{self.clamp_max!r} must enclose the occupancy "
                f"threshold {self.threshold!r} (e.g. 0.1192 < 0.5 < 0.971)"
            )

    @property
    def hit_log(self) -> float:
        return logodds(self.prob_hit)

    @property
    def miss_log(self) -> float:
        return logodds(self.prob_miss)

    @property
    def clamp_min_log(self) -> float:
        return logodds(self.clamp_min)

    @property
    def clamp_max_log(self) -> float:
        return logodds(self.clamp_max)

    @property
    def threshold_log(self) -> float:
        return logodds(self.threshold)

    def to_json(self) -> dict[str, float]:
        return asdict(self)


def _kernels() -> ModuleType:
    """The grid kernels in use: the C extension if it was built (and not overridden by
    ``GATSBI_GRID_KERNELS=numba`` or ``GATSBI_KERNELS=numba``), else the numba kernels. Both
    keep the same storage, so a grid may meet either (``ckernels`` caches the import)."""
    from gatsbi_cli.ckernels import c_extension

    mod = c_extension("grid._cgrid")
    if mod is None:
        from gatsbi_cli.grid import _kernels as nk

        mod = nk
    return mod


def kernel_backend() -> str:
    """``"c"`` or ``"numba"``: which grid kernels this process uses."""
    return "numba" if _kernels().__name__.endswith("._kernels") else "c"


def kernel_paths() -> str:
    """How this process traces rays, for benchmarks: ``"numba"``, or the C kernel's ways
    (``"c, scan window, AVX2"``: a scan with a max range into a dense window around its
    origin, eight rays at a time where the CPU has AVX2; ``"c, blocks"`` when switched off)."""
    if kernel_backend() == "numba":
        return "numba"
    window, simd, _ = _kernels().paths()
    return "c, " + ("scan window" if window else "blocks") + (", AVX2" if simd else ", no AVX2")


#: int64 words of scan bits per block: 0..63 the voxels updated this scan, 64..127 those a ray
#: freed and not yet updated (the C kernels defer free updates to the end of a scan; the numba
#: ones use words 0..63 only)
SCAN_MASK_WORDS = 128


class _Store:
    """Blocks of one grid (or of one thread's share): log-odds, scan bitmasks and tags, block
    keys, hash table, block count. Allocated and grown by NumPy, filled by the kernels."""

    def __init__(self, cap: int) -> None:
        self.lo = np.empty((cap, BLOCK_VOXELS), dtype=np.float32)
        self.bits = np.empty((cap, SCAN_MASK_WORDS), dtype=np.int64)
        self.tags = np.empty(cap, dtype=np.int64)
        self.bkeys = np.empty(cap, dtype=np.int64)
        self.htab = np.full(_pow2(4 * cap), -1, dtype=np.int32)
        self.nb = np.zeros(1, dtype=np.int64)
        self.resume = np.zeros(3, dtype=np.int64)
        self.counts = np.zeros(4, dtype=np.int64)
        #: the C kernel's scan window (a bitmap of the voxels around a scan's origin, see
        #: ``_cgrid.c``), allocated when a scan first asks for it: at most 32 MiB and its ray
        #: pool, e.g. 1.0 MB at 0.5 m / 40 m, 4.2 MB at 0.2 m / 30 m (0.1 m up to 31 m)
        self.win = np.zeros(0, dtype=np.uint64)

    @property
    def n_blocks(self) -> int:
        return int(self.nb[0])

    def grow(self, need: int) -> None:
        """Make room for ``need`` more blocks (capacity x1.1 at least) and a larger hash table.

        Block arrays grow in place (``ndarray.resize``: realloc, which moves large arrays by
        remapping pages instead of copying), so the peak memory stays near the map's size.
        """
        nb = self.n_blocks
        cap = len(self.lo)
        if nb + need > cap:
            new_cap = max(int(cap * 1.1) + 16, nb + need + 16)
            for a in (self.lo, self.bits, self.tags, self.bkeys):
                a.resize((new_cap, *a.shape[1:]), refcheck=False)
        cap = len(self.lo)
        if 2 * cap > len(self.htab):
            self.htab = np.full(_pow2(4 * cap), -1, dtype=np.int32)
            _kernels().rehash(self.htab, self.bkeys, nb)

    @property
    def nbytes(self) -> int:
        return self.n_blocks * (BLOCK_VOXELS * 4 + SCAN_MASK_WORDS * 8 + 8 + 8) + self.htab.nbytes

    @property
    def reserved_bytes(self) -> int:
        return (
            self.lo.nbytes
            + self.win.nbytes
            + self.bits.nbytes
            + self.tags.nbytes
            + self.bkeys.nbytes
            + self.htab.nbytes
        )


def _scan_origin(origin: ArrayLike) -> NDArray[np.float64]:
    """A scan origin as ``(3,) float64``; one clear error unless it is 3 finite numbers."""
    o = np.asarray(origin, dtype=np.float64).reshape(-1)
    if o.shape != (3,) or not np.all(np.isfinite(o)):
        raise MapError(f"scan origin {o.tolist()!r} must be 3 finite numbers")
    return o


class OccupancyGrid:
    """Sparse log-odds grid at resolution ``res`` (metres) with OctoMap's ray semantics.

    ``max_range`` ``None`` means unlimited (OctoMap's ``maxrange = -1``). ``threads=2`` splits
    the blocks between two threads by block parity (``_kernels_mt``): the same voxels and
    log-odds, the ray traversal done by both threads, the updates shared.
    """

    def __init__(
        self,
        res: float,
        sensor: SensorModel | None = None,
        max_range: float | None = None,
        min_range: float = 0.0,
        initial_blocks: int = 64,
        threads: int = 1,
    ) -> None:
        if not (isinstance(res, (int, float)) and math.isfinite(res) and res > 0):
            raise MapError(f"resolution {res!r} must be a positive number of metres, e.g. 0.5")
        if not (math.isfinite(min_range) and min_range >= 0):
            raise MapError(f"min range {min_range!r} must be >= 0 metres")
        if max_range is not None and not (math.isfinite(max_range) and max_range > min_range):
            raise MapError(
                f"max range {max_range!r} must be greater than the min range {min_range!r}"
            )
        if threads not in (1, 2):
            raise MapError(f"threads {threads!r} must be 1 or 2")
        self.res = float(res)
        self.sensor = sensor or SensorModel()
        self.max_range = None if max_range is None else float(max_range)
        self.min_range = float(min_range)
        self.threads = threads
        self.scans = 0
        cap = max(1, int(initial_blocks))
        self._stores = [_Store(cap) for _ in range(threads)]
        s = self.sensor
        self._hit = np.float32(s.hit_log)
        self._miss = np.float32(s.miss_log)
        self._cmin = np.float32(s.clamp_min_log)
        self._cmax = np.float32(s.clamp_max_log)

    @property
    def counts(self) -> NDArray[np.int64]:
        """(end points marked occupied, rays traced, rays clipped at max range, points dropped
        below min range) so far."""
        c = self._stores[0].counts.copy()
        for st in self._stores[1:]:
            c[0] += st.counts[0]
        return c

    # -- insertion --------------------------------------------------------------------------
    def insert_scan(self, points: ArrayLike, origin: ArrayLike) -> None:
        """Integrate one scan: world-frame ``points (N, 3)`` seen from ``origin (3,)``.

        Points and origin are rounded to float32 as OctoMap does; non-finite points are ignored.
        """
        pts = np.asarray(points)
        if pts.ndim != 2 or pts.shape[1] != 3:
            raise MapError(f"scan points must have shape (N, 3), got {pts.shape!r}")
        o = _scan_origin(origin)
        pts32 = pts.astype(np.float32)
        # every value finite exactly when their float64 sum is (no float32 sum of up to 2**53
        # values reaches float64's range); the per-row test only when some value is not
        with np.errstate(invalid="ignore"):  # inf - inf: NaN, quietly
            total = float(pts32.sum(dtype=np.float64))
        if not math.isfinite(total):
            pts32 = pts32[np.isfinite(pts32).all(axis=1)]
        pts32 = np.ascontiguousarray(pts32)
        o32 = o.astype(np.float32)
        self.scans += 1
        maxrange = -1.0 if self.max_range is None else self.max_range
        self._integrate(pts32, o32, maxrange)

    def clear_rays(self, towards: ArrayLike, origin: ArrayLike, reach: float) -> None:
        """Rays of the last :meth:`insert_scan` that returned nothing: clear each from ``origin``
        for ``reach`` metres towards ``towards (N, 3)`` (points further than ``reach``), marking
        nothing occupied, as OctoMap treats a cloud's points beyond its max range. They belong
        to that scan: a voxel it already updated is not updated again (occupied still wins)."""
        if not (math.isfinite(reach) and reach > self.min_range):
            raise MapError(f"reach {reach!r} must be a number of metres above the min range")
        if self.scans == 0:
            raise MapError("clear_rays belongs to a scan: call insert_scan first")
        o = _scan_origin(origin)
        d = np.asarray(towards, dtype=np.float64).reshape(-1, 3) - o
        d = d[np.isfinite(d).all(axis=1)]
        n = np.linalg.norm(d, axis=1)
        d = d[n > 0] / n[n > 0, None]
        # beyond the reach, so the kernel clips every ray there and marks no end point
        ends = np.ascontiguousarray((o + d * (reach + 1.0)).astype(np.float32))
        self._integrate(ends, o.astype(np.float32), float(reach))

    def _integrate(
        self, pts32: NDArray[np.float32], o32: NDArray[np.float32], maxrange: float
    ) -> None:
        if self.threads == 2:
            self._insert_two(pts32, o32, maxrange)
            return
        self._fill(self._stores[0], -1, pts32, o32, maxrange)

    def _fill(
        self,
        st: _Store,
        part: int,
        pts32: NDArray[np.float32],
        o32: NDArray[np.float32],
        maxrange: float,
    ) -> None:
        """One scan into one store (``part`` -1: every block; 0/1: the blocks of that parity),
        growing the store until the kernel is done."""
        k = _kernels()
        st.resume[:] = 0
        # the C kernel's window; the numba kernels take none
        extra = (st.win,) if kernel_backend() == "c" else ()
        while True:
            status = k.integrate_scan(
                pts32, o32, self.res, maxrange, self.min_range, self._hit, self._miss, self._cmin,
                self._cmax, self.scans, part, st.resume, st.htab, st.bkeys, st.lo, st.bits,
                st.tags, st.nb, st.counts, *extra,
            )  # fmt: skip
            if status == k.DONE:
                return
            if extra and status == k.NEED_WINDOW:
                st.win = np.zeros(int(st.resume[2]), dtype=np.uint64)
                extra = (st.win,)
                continue
            st.grow(int(st.resume[2]))

    def _insert_two(
        self, pts32: NDArray[np.float32], o32: NDArray[np.float32], maxrange: float
    ) -> None:
        a, b = self._stores
        if kernel_backend() == "c":
            # the C kernel releases the GIL: one part in a second thread, one here
            failed: list[BaseException] = []

            def other() -> None:
                try:
                    self._fill(b, 1, pts32, o32, maxrange)
                except BaseException as exc:  # re-raised in the caller's thread
                    failed.append(exc)

            t = threading.Thread(target=other, name="gatsbi-grid-part1")
            t.start()
            try:
                self._fill(a, 0, pts32, o32, maxrange)
            finally:
                t.join()
            if failed:
                raise failed[0]
            return
        from gatsbi_cli.grid import _kernels_mt as mt

        a.resume[:] = 0
        b.resume[:] = 0
        while True:
            status = mt.integrate_two(
                pts32, o32, self.res, maxrange, self.min_range, self._hit, self._miss, self._cmin,
                self._cmax, self.scans,
                (a.resume, a.htab, a.bkeys, a.lo, a.bits, a.tags, a.nb, a.counts),
                (b.resume, b.htab, b.bkeys, b.lo, b.bits, b.tags, b.nb, b.counts),
            )  # fmt: skip
            done = _kernels().DONE
            if status[0] == done and status[1] == done:
                return
            for st, s in ((a, status[0]), (b, status[1])):
                if s != done:
                    st.grow(int(st.resume[2]))

    # -- queries --------------------------------------------------------------------------
    @property
    def n_blocks(self) -> int:
        return sum(st.n_blocks for st in self._stores)

    @property
    def nbytes(self) -> int:
        """Bytes of map memory in use (allocated blocks, their tags, the hash tables)."""
        return sum(st.nbytes for st in self._stores)

    @property
    def reserved_bytes(self) -> int:
        """Bytes reserved for blocks and hash (capacity, touched or not)."""
        return sum(st.reserved_bytes for st in self._stores)

    def to_arrays(self) -> tuple[NDArray[np.int32], NDArray[np.float32]]:
        """Known voxels: signed keys ``(K, 3) int32`` (OctoMap key - 32768) and log-odds ``(K,)
        float32``, in a fixed order (blocks sorted by (z, y, x) block key, then voxels in
        (z, y, x) order inside each block), independent of the order scans created blocks and
        of the number of threads."""
        k = _kernels()
        bkeys = np.concatenate([st.bkeys[: st.n_blocks] for st in self._stores])
        part = np.concatenate([np.full(st.n_blocks, i) for i, st in enumerate(self._stores)])
        local = np.concatenate([np.arange(st.n_blocks) for st in self._stores])
        counts = np.zeros(sum(st.n_blocks for st in self._stores), dtype=np.int64)
        at = 0
        for st in self._stores:
            k.count_known(st.lo, st.n_blocks, counts[at : at + st.n_blocks])
            at += st.n_blocks
        order = np.argsort(bkeys, kind="stable")
        starts = np.concatenate([[0], np.cumsum(counts[order])]).astype(np.int64)
        n = int(starts[-1])
        keys = np.empty((n, 3), dtype=np.int32)
        vals = np.empty(n, dtype=np.float32)
        for i, st in enumerate(self._stores):
            sel = part[order] == i
            k.export_known(
                st.lo,
                st.bkeys,
                np.ascontiguousarray(local[order][sel]),
                np.ascontiguousarray(starts[:-1][sel]),
                keys,
                vals,
            )
        return keys, vals

    def logodds_at_keys(self, keys: ArrayLike) -> NDArray[np.float32]:
        """Log-odds ``(N,) float32`` of signed keys ``(N, 3)``; NaN where unknown."""
        k = np.ascontiguousarray(np.asarray(keys, dtype=np.int64).reshape(-1, 3) + TREE_MAX)
        out = np.full(len(k), np.nan, dtype=np.float32)
        if self.threads == 1:
            st = self._stores[0]
            _kernels().lookup(k, st.htab, st.bkeys, st.lo, out)
            return out
        owner = ((k >> 4).sum(axis=1)) & 1
        for i, st in enumerate(self._stores):
            sel = owner == i
            sub = np.empty(int(sel.sum()), dtype=np.float32)
            _kernels().lookup(np.ascontiguousarray(k[sel]), st.htab, st.bkeys, st.lo, sub)
            out[sel] = sub
        return out

    def logodds_at(self, points: ArrayLike) -> NDArray[np.float32]:
        """Log-odds ``(N,) float32`` of the voxels holding map-frame points; NaN where unknown."""
        p = np.asarray(points, dtype=np.float64).reshape(-1, 3)
        return self.logodds_at_keys(np.floor(p * (1.0 / self.res)).astype(np.int64))

    def stats(self) -> dict[str, int]:
        keys, vals = self.to_arrays()
        occ = int((vals >= np.float32(self.sensor.threshold_log)).sum())
        return {
            "scans": self.scans,
            "known": len(vals),
            "occupied": occ,
            "free": len(vals) - occ,
            "blocks": self.n_blocks,
            "map_bytes": self.nbytes,
        }


def _pow2(n: int) -> int:
    return 1 << max(4, (int(n) - 1).bit_length())

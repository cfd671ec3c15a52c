"""The map artifact (``.gmap``) every stage after ``gatsbi map`` reads, and its dense view.

Voxel keys are signed integer voxel indices ``key = floor(x * (1 / res))`` per axis (OctoMap's
key minus 32768); voxel ``key`` covers ``[key * res, (key + 1) * res)`` and its centre is
``(key + 0.5) * res``. Only known voxels are stored (sparse): unknown is everything absent.

``.gmap`` file format, version 1: a NumPy ``.npz`` archive (no pickles) with

- ``meta``: a 0-d unicode array holding JSON ``{"format": "gatsbi-map", "version": 1, "res",
  "frame", "home" (GeoHome JSON or null), "params" (sensor model and map options), "source"
  (log file name), "takeoff" ([x, y, z] or null), "segmented" (bool), "segment" (options)}``;
- ``keys`` ``(K, 3) int32`` and ``logodds`` ``(K,) float32``: the environment grid;
- ``bridge_keys`` ``(B, 3) int32`` and ``bridge_logodds`` ``(B,) float32``: the bridge grid built at
  map time from bridge points (may be empty);
- ``classes`` ``(K,) int8``: class per environment voxel (``CLASS_*``), all ``CLASS_UNSET``
  until ``gatsbi segment`` ran;
- ``trajectory`` ``(T, 4) float64``: stamp, x, y, z of the sensor origin per scan;
- ``photos`` ``(P, 8) float64`` (optional, several flights): the photos flights took, one row
  ``flight, index, stamp, x, y, z, yaw (rad ENU), pitch (deg)``; ``meta.flights`` lists the
  flights (see :mod:`gatsbi_cli.flights`). The faces these photos saw are the inspected surface.
"""

from __future__ import annotations

import json
import math
import os
import zipfile
import zlib
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from gatsbi_cli.errors import GatsbiError, MapError
from gatsbi_cli.fileio import atomic_write, available_memory, gib, parse_json
from gatsbi_cli.geo import GeoHome

MAP_FORMAT = "gatsbi-map"
MAP_VERSION = 1

STATE_UNKNOWN = -1
STATE_FREE = 0
STATE_OCCUPIED = 1

CLASS_UNSET = 0  # not classified (unknown voxels, or segment not run)
CLASS_FREE = 1
CLASS_OBSTACLE = 2  # occupied, not bridge
CLASS_BRIDGE = 3  # V_BN: bridge, not yet inspected
CLASS_INSPECTED = 4  # V_BI: bridge, already inspected
CLASS_NAMES = {
    CLASS_UNSET: "unset",
    CLASS_FREE: "free",
    CLASS_OBSTACLE: "obstacle",
    CLASS_BRIDGE: "bridge",
    CLASS_INSPECTED: "inspected",
}

DEFAULT_THRESHOLD_LOGODDS = 0.0  # p >= 0.5 means occupied
KEY_HALF = 32768  # signed keys span -32768..32767 per axis (OctoMap's 16-bit keys)


def keys_of(points: ArrayLike, res: float) -> NDArray[np.int64]:
    """Voxel keys ``(N, 3) int64`` of points ``(N, 3)``: ``floor(p * (1 / res))``."""
    return np.floor(np.asarray(points, dtype=np.float64) * (1.0 / res)).astype(np.int64)


def centers_of(keys: ArrayLike, res: float) -> NDArray[np.float64]:
    """Voxel centres ``(N, 3) float64`` of keys ``(N, 3)``."""
    return (np.asarray(keys, dtype=np.float64) + 0.5) * res


@dataclass
class DenseVoxels:
    """A dense box of voxels cut out of a :class:`SiteMap` for planning.

    ``state[i, j, k]`` is ``STATE_*`` of the voxel with key ``origin_key + (i, j, k)``;
    ``cls`` the ``CLASS_*`` codes. Anything outside the box is unknown.
    """

    res: float
    origin_key: NDArray[np.int64]  # (3,)
    state: NDArray[np.int8]  # (nx, ny, nz)
    cls: NDArray[np.int8]  # (nx, ny, nz)

    @property
    def shape(self) -> tuple[int, int, int]:
        s = self.state.shape
        return (int(s[0]), int(s[1]), int(s[2]))

    @property
    def lower(self) -> NDArray[np.float64]:
        """Map-frame corner of the box, ``(3,)``."""
        return self.origin_key.astype(np.float64) * self.res

    @property
    def upper(self) -> NDArray[np.float64]:
        return (self.origin_key + np.asarray(self.shape)).astype(np.float64) * self.res

    def index_of(self, points: ArrayLike) -> NDArray[np.int64]:
        """Local indices ``(N, 3)`` (possibly out of the box) of map-frame points."""
        return keys_of(points, self.res) - self.origin_key

    def inside(self, idx: ArrayLike) -> NDArray[np.bool_]:
        """Mask ``(...)``: local indices ``(..., 3)`` inside the box."""
        idx = np.asarray(idx)
        return np.all((idx >= 0) & (idx < np.asarray(self.shape)), axis=-1)

    def state_at(self, points: ArrayLike) -> NDArray[np.int8]:
        """``STATE_*`` per point ``(N,)``; outside the box is ``STATE_UNKNOWN``."""
        idx = self.index_of(np.asarray(points).reshape(-1, 3))
        ok = self.inside(idx)
        out = np.full(len(idx), STATE_UNKNOWN, dtype=np.int8)
        i = idx[ok]
        out[ok] = self.state[i[:, 0], i[:, 1], i[:, 2]]
        return out

    def centers(self, idx: ArrayLike) -> NDArray[np.float64]:
        """Map-frame centres of local indices ``(N, 3)``."""
        return centers_of(np.asarray(idx) + self.origin_key, self.res)


def _write_npy(fh: Any, arr: NDArray[Any]) -> None:
    """``np.lib.format.write_array(fh, arr, allow_pickle=False)``, the same bytes: NumPy's
    version 1.0 header (``write_array`` chooses it for every header this short), then the array's
    own memory (no ``tobytes`` copy) where it is one C-ordered block of plain numbers."""
    fmt = np.lib.format
    if (
        type(arr) is not np.ndarray
        or not arr.flags.c_contiguous
        or arr.dtype.kind not in "biuf"
        or arr.size == 0
    ):
        fmt.write_array(fh, arr, allow_pickle=False)
        return
    fmt.write_array_header_1_0(fh, fmt.header_data_from_array_1_0(arr))
    fh.write(arr.reshape(-1).view(np.uint8).data)


@dataclass
class SiteMap:
    """Sparse occupancy of a site (environment grid, bridge grid, classes) plus provenance.

    Written by :func:`gatsbi_cli.grid.mapping.build_map`, classified by ``gatsbi segment``, read
    by every later stage; :meth:`save` and :meth:`load` are the ``.gmap`` archive.

    Attributes
    ----------
    res : float
        Voxel size, metres (> 0).
    keys, logodds : ndarray, shape (N, 3) int32 and (N,) float32
        The environment grid: every known voxel and its occupancy log-odds.
    bridge_keys, bridge_logodds : ndarray, shape (B, 3) int32 and (B,) float32
        The bridge grid (from a bridge topic or label field); empty without one.
    classes : ndarray, shape (N,), int8
        ``CLASS_*`` per voxel of ``keys`` (``CLASS_UNSET`` before segmentation).
    trajectory, photos : ndarray, shape (T, 4) and (P, 8)
        Survey poses ``t, x, y, z``; photos already taken (:data:`PHOTO_COLUMNS`).
    frame, home, takeoff, params, source, segment, flights, threshold
        Map frame name, geo-reference, take-off point, mapping options, source log, segmentation
        options, inserted flights, occupancy threshold (log-odds).
    """

    res: float
    keys: NDArray[np.int32]
    logodds: NDArray[np.float32]
    bridge_keys: NDArray[np.int32] = field(default_factory=lambda: np.zeros((0, 3), np.int32))
    bridge_logodds: NDArray[np.float32] = field(default_factory=lambda: np.zeros(0, np.float32))
    classes: NDArray[np.int8] | None = None
    trajectory: NDArray[np.float64] = field(default_factory=lambda: np.zeros((0, 4)))
    frame: str = "map"
    home: GeoHome | None = None
    takeoff: tuple[float, float, float] | None = None
    params: dict[str, Any] = field(default_factory=dict)
    source: str = ""
    segmented: bool = False
    segment: dict[str, Any] = field(default_factory=dict)
    threshold: float = DEFAULT_THRESHOLD_LOGODDS
    photos: NDArray[np.float64] = field(default_factory=lambda: np.zeros((0, PHOTO_COLUMNS)))
    flights: list[dict[str, Any]] = field(default_factory=list)

    def __post_init__(self) -> None:
        if not (self.res > 0):
            raise MapError(f"map resolution {self.res!r} must be > 0")
        self.keys = np.ascontiguousarray(self.keys, dtype=np.int32).reshape(-1, 3)
        self.logodds = np.ascontiguousarray(self.logodds, dtype=np.float32).reshape(-1)
        if len(self.keys) != len(self.logodds):
            raise MapError(f"map has {len(self.keys)} keys but {len(self.logodds)} log-odds values")
        self.bridge_keys = np.ascontiguousarray(self.bridge_keys, dtype=np.int32).reshape(-1, 3)
        self.bridge_logodds = np.ascontiguousarray(self.bridge_logodds, dtype=np.float32).reshape(
            -1
        )
        if self.classes is None:
            self.classes = np.zeros(len(self.keys), dtype=np.int8)
        self.classes = np.ascontiguousarray(self.classes, dtype=np.int8).reshape(-1)
        self.photos = np.asarray(self.photos, dtype=np.float64).reshape(-1, PHOTO_COLUMNS)

    # -- queries -------------------------------------------------------------------------
    @property
    def occupied(self) -> NDArray[np.bool_]:
        """Mask over ``keys``: occupied (log-odds >= threshold)."""
        return self.logodds >= self.threshold

    @property
    def bridge_occupied(self) -> NDArray[np.bool_]:
        return self.bridge_logodds >= self.threshold

    def class_keys(self, cls: int) -> NDArray[np.int32]:
        """Keys ``(K, 3)`` of the voxels of class ``cls`` (a ``CLASS_*`` code)."""
        assert self.classes is not None
        return self.keys[self.classes == cls]

    def counts(self) -> dict[str, int]:
        """Voxel counts: known, occupied, free and, once segmented, one per class name."""
        assert self.classes is not None
        occ = self.occupied
        out = {"known": int(len(self.keys)), "occupied": int(occ.sum()), "free": int((~occ).sum())}
        if self.segmented:
            for code, name in CLASS_NAMES.items():
                if code not in (CLASS_UNSET, CLASS_FREE):
                    out[name] = int((self.classes == code).sum())
        return out

    def bounds_keys(
        self, occupied_only: bool = False
    ) -> tuple[NDArray[np.int64], NDArray[np.int64]]:
        """Inclusive min and max key ``(3,)`` of known (or occupied) voxels; MapError when none."""
        k = self.keys[self.occupied] if occupied_only else self.keys
        if len(k) == 0:
            raise MapError(
                "the map holds no known voxels; map a log with scans inside pose coverage"
            )
        return k.min(axis=0).astype(np.int64), k.max(axis=0).astype(np.int64)

    def dense(
        self,
        pad: int = 0,
        lo_key: NDArray[np.int64] | None = None,
        hi_key: NDArray[np.int64] | None = None,
    ) -> DenseVoxels:
        """A dense view over the known voxels' bounding box, or over the given keys.

        Parameters
        ----------
        pad : int
            Voxels added on every side of the bounding box (when a bound is not given).
        lo_key, hi_key : ndarray, shape (3,), int64, optional
            Inclusive corners of the box; default: the bounding box grown by ``pad``.

        Returns
        -------
        DenseVoxels
            States and classes of the box; voxels not in the map are unknown.

        Raises
        ------
        MapError
            An empty box, or a map without known voxels.
        """
        assert self.classes is not None
        if lo_key is None or hi_key is None:
            lo, hi = self.bounds_keys()
            lo_key = lo - pad if lo_key is None else lo_key
            hi_key = hi + pad if hi_key is None else hi_key
        lo_key = np.asarray(lo_key, dtype=np.int64)
        shape = tuple(int(v) for v in (np.asarray(hi_key, dtype=np.int64) - lo_key + 1))
        if min(shape) <= 0:
            raise MapError(f"empty dense box {lo_key.tolist()}..{np.asarray(hi_key).tolist()}")
        state = np.full(shape, STATE_UNKNOWN, dtype=np.int8)
        cls = np.zeros(shape, dtype=np.int8)
        idx = self.keys.astype(np.int64) - lo_key
        ok = np.all((idx >= 0) & (idx < np.asarray(shape)), axis=1)
        i = idx[ok]
        state[i[:, 0], i[:, 1], i[:, 2]] = np.where(
            self.occupied[ok], STATE_OCCUPIED, STATE_FREE
        ).astype(np.int8)
        cls[i[:, 0], i[:, 1], i[:, 2]] = self.classes[ok]
        return DenseVoxels(self.res, lo_key, state, cls)

    # -- persistence ---------------------------------------------------------------------
    def meta_json(self) -> dict[str, object]:
        """The ``meta`` member of the ``.gmap`` archive (JSON-ready)."""
        return {
            "format": MAP_FORMAT,
            "version": MAP_VERSION,
            "res": self.res,
            "frame": self.frame,
            "home": self.home.to_json() if self.home else None,
            "takeoff": list(self.takeoff) if self.takeoff is not None else None,
            "params": self.params,
            "source": self.source,
            "segmented": self.segmented,
            "segment": self.segment,
            "threshold": self.threshold,
            **({"flights": self.flights} if self.flights else {}),
        }

    def save(self, path: str | os.PathLike[str]) -> None:
        """Write the map as a ``.gmap`` archive (a zip of ``.npy`` members), atomically.

        Parameters
        ----------
        path : str or os.PathLike
            The file to write; nothing is left behind when writing fails.

        Raises
        ------
        GatsbiError
            The file cannot be written (:class:`UsageError` when its folder is missing or not
            writable; a full disk or read-only file system otherwise).
        """
        assert self.classes is not None
        arrays = {
            "meta": np.array(json.dumps(self.meta_json(), allow_nan=False)),
            "keys": self.keys,
            "logodds": self.logodds,
            "bridge_keys": self.bridge_keys,
            "bridge_logodds": self.bridge_logodds,
            "classes": self.classes,
            "trajectory": np.asarray(self.trajectory, dtype=np.float64).reshape(-1, 4),
        }
        if len(self.photos):
            arrays["photos"] = self.photos
        # Members are stored, not deflated (GMAP_COMPRESSION): a 15-million-voxel map writes
        # in a sixth of the time and loads faster, for files about seven times larger.
        with atomic_write(path, "wb") as fh, zipfile.ZipFile(fh, "w", GMAP_COMPRESSION) as zf:
            for name, arr in arrays.items():
                with zf.open(f"{name}.npy", "w", force_zip64=True) as member:
                    _write_npy(member, np.asanyarray(arr))

    @classmethod
    def load(cls, path: str | os.PathLike[str]) -> SiteMap:
        """Read a ``.gmap`` archive, or an OctoMap ``.bt``/``.ot`` file (chosen by suffix).

        Parameters
        ----------
        path : str or os.PathLike
            The map file.

        Returns
        -------
        SiteMap
            An OctoMap file gives an unsegmented map with its pruned leaves expanded to voxels.

        Raises
        ------
        MapError
            The file is missing, not a map, of an unknown version, or its arrays are inconsistent.
        """
        p = Path(path)
        if p.suffix in (".bt", ".ot"):
            return cls._from_octomap(p)
        if not p.is_file():
            raise MapError(
                f"map {str(path)!r} does not exist; make one with 'gatsbi map LOG -o {p.name}'"
            )
        meta, arrays = read_gmap_archive(p)
        kw: dict[str, Any] = {**check_meta(meta, str(path)), **arrays}
        kw["photos"] = read_photos_member(p)
        return cls(**kw)

    @classmethod
    def _from_octomap(cls, p: Path) -> SiteMap:
        """An OctoMap ``.bt``/``.ot`` file as a map (pruned leaves expanded to voxels)."""
        from gatsbi_cli.grid.octomap_io import read_tree

        tree = read_tree(p)
        keys, vals = tree.expand()
        return cls(
            res=tree.res,
            keys=keys,
            logodds=vals,
            params={
                "octomap": {
                    "kind": tree.kind,
                    "id": tree.tree_id,
                    "nodes": tree.size,
                    **tree.leaf_counts(),
                }
            },
            source=p.name,
            threshold=tree.threshold,
        )


#: How ``save`` writes members; ``load`` reads stored and deflated archives alike.
GMAP_COMPRESSION = zipfile.ZIP_STORED

#: Columns of the ``photos`` array: flight, index, stamp, x, y, z, yaw (rad), pitch (deg).
PHOTO_COLUMNS = 8


def read_photos_member(p: Path) -> NDArray[np.float64]:
    """The optional ``photos`` array of a ``.gmap`` ``(P, 8)`` (empty when absent), checked."""
    path = str(p)
    with zipfile.ZipFile(p) as zf:
        if "photos.npy" not in zf.namelist():
            return np.zeros((0, PHOTO_COLUMNS))
        dt, shape, nbytes = _member_header(zf, "photos.npy", path)
        if dt.str != "<f8" or len(shape) != 2 or shape[1] != PHOTO_COLUMNS:
            raise _bad_map(path, f"photos is {dt} {shape}, not (P, {PHOTO_COLUMNS}) float64")
        if nbytes > LOAD_MEMORY_SHARE * available_memory():
            raise _bad_map(path, f"photos declares {gib(nbytes)}")
        try:
            with zf.open("photos.npy") as fh:
                a = np.lib.format.read_array(fh, allow_pickle=False)
        except (ValueError, OSError, EOFError, zipfile.BadZipFile, zlib.error) as exc:
            raise _bad_map(path, f"photos cannot be read ({type(exc).__name__})") from None
    if a.size and not np.all(np.isfinite(a)):
        raise _bad_map(path, "photos holds non-finite values (NaN or infinity)")
    return np.asarray(a, dtype=np.float64)


#: Arrays of a ``.gmap`` archive: name -> (dtype, trailing shape, length group).
GMAP_ARRAYS: dict[str, tuple[str, tuple[int, ...], str]] = {
    "keys": ("<i4", (3,), "K"),
    "logodds": ("<f4", (), "K"),
    "bridge_keys": ("<i4", (3,), "B"),
    "bridge_logodds": ("<f4", (), "B"),
    "classes": ("|i1", (), "K"),
    "trajectory": ("<f8", (4,), "T"),
}
#: Share of the available memory the arrays of one map may take when loaded.
LOAD_MEMORY_SHARE = 0.5
#: Largest ``meta.npy`` member (a JSON string), bytes.
META_MAX = 64 << 20
#: Map resolutions a ``.gmap`` may declare, metres.
RES_RANGE = (1e-4, 1e4)


def _bad_map(path: str, why: str) -> MapError:
    return MapError(
        f"{path!r} is not a valid gatsbi map: {why}; it may be truncated, corrupted or of "
        "another kind (.gmap from 'gatsbi map', or .bt/.ot)"
    )


def _member_header(zf: zipfile.ZipFile, name: str, path: str) -> tuple[Any, tuple[int, ...], int]:
    """Dtype, shape and data offset of ``name`` read from its ``.npy`` header alone."""
    try:
        info = zf.getinfo(name)
    except KeyError:
        raise _bad_map(path, f"member {name!r} is missing") from None
    try:
        with zf.open(info) as fh:
            version = np.lib.format.read_magic(fh)
            if version == (1, 0):
                shape, fortran, dtype = np.lib.format.read_array_header_1_0(fh)
            elif version in ((2, 0), (3, 0)):
                shape, fortran, dtype = np.lib.format.read_array_header_2_0(fh)
            else:
                raise ValueError(f"npy version {version}")
            offset = fh.tell()
    except (ValueError, OSError, EOFError, zipfile.BadZipFile, zlib.error) as exc:
        raise _bad_map(path, f"member {name!r} has no valid array header ({exc})") from None
    if fortran:
        raise _bad_map(path, f"member {name!r} is stored in Fortran order")
    if dtype.hasobject:
        raise _bad_map(path, f"member {name!r} holds Python objects")
    declared = int(np.prod(shape, dtype=np.float64) * dtype.itemsize) if shape else dtype.itemsize
    if declared != info.file_size - offset:
        raise _bad_map(
            path,
            f"member {name!r} declares {tuple(shape)} {dtype} ({declared} bytes) but holds "
            f"{info.file_size - offset} bytes",
        )
    return dtype, tuple(int(v) for v in shape), declared


def read_gmap_archive(p: Path) -> tuple[dict[str, object], dict[str, NDArray[np.generic]]]:
    """The meta JSON and the arrays of a ``.gmap``, every header checked before any inflating.

    Declared dtypes and shapes must be the format's and agree with each other and with the
    archive's member sizes, and the total must fit in memory; only then are arrays read.
    """
    path = str(p)
    try:
        zf = zipfile.ZipFile(p)
    except zipfile.BadZipFile:
        raise _bad_map(path, "not a zip archive") from None
    except OSError as exc:
        raise MapError(f"cannot read map {path!r}: {exc.strerror or exc}") from None
    with zf:
        headers = {name: _member_header(zf, f"{name}.npy", path) for name in ("meta", *GMAP_ARRAYS)}
        mdt, mshape, mbytes = headers["meta"]
        if mdt.kind != "U" or mshape != () or mbytes > META_MAX:
            raise _bad_map(path, f"meta is {mdt} {mshape}, not one JSON string")
        lengths: dict[str, int] = {}
        total = 0
        for name, (want, tail, group) in GMAP_ARRAYS.items():
            dt, shape, nbytes = headers[name]
            if dt.str != want and not (want == "|i1" and dt.str == "i1"):
                raise _bad_map(path, f"{name} is {dt} (dtype {dt.str!r}), not {np.dtype(want)}")
            if len(shape) != 1 + len(tail) or shape[1:] != tail:
                want_shape = "(N" + "".join(f", {t}" for t in tail) + ")"
                raise _bad_map(path, f"{name} has shape {shape}, not {want_shape}")
            n = shape[0]
            if lengths.setdefault(group, n) != n:
                raise _bad_map(
                    path, f"{name} has {n} rows but its companion arrays {lengths[group]}"
                )
            total += nbytes
        budget = LOAD_MEMORY_SHARE * available_memory()
        if total > budget:
            raise MapError(
                f"map {path!r} declares {gib(total)} of arrays, more than the {gib(budget)} "
                "this machine can spare; load it on a larger machine or re-map at a coarser --res"
            )
        try:
            with zf.open("meta.npy") as fh:
                meta_text = str(np.lib.format.read_array(fh, allow_pickle=False)[()])
            arrays = {}
            for name in GMAP_ARRAYS:
                with zf.open(f"{name}.npy") as fh:
                    arrays[name] = np.lib.format.read_array(fh, allow_pickle=False)
        except (ValueError, OSError, EOFError, zipfile.BadZipFile, zlib.error) as exc:
            raise _bad_map(path, f"an array cannot be read ({type(exc).__name__})") from None
    meta = parse_json(meta_text, path, "gatsbi map meta", MapError)
    if not isinstance(meta, dict):
        raise _bad_map(path, f"meta is a JSON {type(meta).__name__}, not an object")
    check_arrays(arrays, path)
    return meta, arrays


def check_arrays(arrays: Mapping[str, NDArray[np.generic]], path: str) -> None:
    """Values of the map arrays: finite, keys in the OctoMap key range, classes among
    ``CLASS_*``. Raises :class:`MapError`.
    """
    for name in ("keys", "bridge_keys"):
        k = arrays[name]
        if k.size and (int(k.min()) < -KEY_HALF or int(k.max()) >= KEY_HALF):
            raise _bad_map(
                path,
                f"{name} holds the voxel key {int(k.min()) if int(k.min()) < -KEY_HALF else int(k.max())}, "
                f"outside the key range {-KEY_HALF}..{KEY_HALF - 1}",
            )
    for name in ("logodds", "bridge_logodds", "trajectory"):
        a = arrays[name]
        if a.size and not np.all(np.isfinite(a)):
            bad = int(np.count_nonzero(~np.isfinite(a)))
            raise _bad_map(path, f"{name} holds {bad} non-finite values (NaN or infinity)")
    c = arrays["classes"]
    if c.size and (int(c.min()) < 0 or int(c.max()) > max(CLASS_NAMES)):
        bad = int(c.min()) if int(c.min()) < 0 else int(c.max())
        raise _bad_map(path, f"classes holds the class {bad}, not one of 0..{max(CLASS_NAMES)}")


def _finite(v: Any) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v)


def check_meta(meta: Mapping[str, object], path: str) -> dict[str, Any]:
    """The :class:`SiteMap` keyword arguments of a ``.gmap`` meta, every field type-checked."""
    m: dict[str, Any] = dict(meta)
    if m.get("format") != MAP_FORMAT:
        raise MapError(f"{path!r} is not a gatsbi map (format {m.get('format')!r})")
    ver = m.get("version")
    if not isinstance(ver, int) or isinstance(ver, bool) or not 1 <= ver <= MAP_VERSION:
        raise MapError(
            f"{path!r} has map version {ver!r}; this gatsbi reads 1..{MAP_VERSION}, "
            "upgrade gatsbi or regenerate the map"
        )
    res: Any = m.get("res")
    if not _finite(res) or not RES_RANGE[0] <= float(res) <= RES_RANGE[1]:
        raise _bad_map(
            path, f"res {res!r} is not a resolution in {RES_RANGE[0]:g}..{RES_RANGE[1]:g} m"
        )
    takeoff = m.get("takeoff")
    if takeoff is not None and not (
        isinstance(takeoff, list) and len(takeoff) == 3 and all(_finite(v) for v in takeoff)
    ):
        raise _bad_map(path, f"takeoff {takeoff!r} is not null or [x, y, z]")
    for name in ("params", "segment"):
        if not isinstance(m.get(name, {}), dict):
            raise _bad_map(path, f"{name} {m.get(name)!r} is not a JSON object")
    for name in ("frame", "source"):
        if not isinstance(m.get(name, ""), str):
            raise _bad_map(path, f"{name} {m.get(name)!r} is not a string")
    if not isinstance(m.get("segmented", False), bool):
        raise _bad_map(path, f"segmented {m.get('segmented')!r} is not true or false")
    threshold: Any = m.get("threshold", DEFAULT_THRESHOLD_LOGODDS)
    if not _finite(threshold):
        raise _bad_map(path, f"threshold {threshold!r} is not a finite log-odds value")
    flights = m.get("flights", [])
    if not (isinstance(flights, list) and all(isinstance(f, dict) for f in flights)):
        raise _bad_map(path, f"flights {flights!r} is not a list of JSON objects")
    home_doc = m.get("home")
    try:
        home = GeoHome.from_json(home_doc) if home_doc is not None else None
        if home is not None and not all(map(math.isfinite, home.p_map)):
            raise ValueError("p_map")
    except (GatsbiError, TypeError, ValueError, KeyError, AttributeError):
        raise _bad_map(path, f"home {home_doc!r} is not a WGS84 geo-reference") from None
    return {
        "res": float(res),
        "frame": str(m.get("frame", "map")),
        "home": home,
        "takeoff": None
        if takeoff is None
        else (float(takeoff[0]), float(takeoff[1]), float(takeoff[2])),
        "params": dict(m.get("params", {})),
        "source": str(m.get("source", "")),
        "segmented": bool(m.get("segmented", False)),
        "segment": dict(m.get("segment", {})),
        "threshold": float(threshold),
        "flights": [dict(f) for f in flights],
    }

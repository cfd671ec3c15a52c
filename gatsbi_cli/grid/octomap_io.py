"""OctoMap ``.bt`` (binary, maximum likelihood) and ``.ot`` (full log-odds) reading and writing.

Layout as OctoMap defines it (``../shared/formats/README.md``): a text header (``# Octomap
OcTree binary file`` or ``# Octomap OcTree file``, ``#`` comments, ``id``, ``size <nodes>``,
``res``, ``data``), then the nodes in pre-order depth-first from the root. Unsigned keys are
``floor(x / res) + 32768``; the child index at depth ``d`` is ``bx + 2 by + 4 bz`` with ``b*`` bit
``15 - d`` of the keys. Pre-order equals sorting nodes by the Morton code of their key prefix
(padded with zeros) and then by depth, which is how the writers order the nodes without recursion.

A :class:`~gatsbi_cli.sitemap.SiteMap` stores voxels at the finest resolution, so
``SiteMap.load`` expands (:meth:`OctoTree.expand`) a pruned leaf at depth ``d`` into its ``8 ** (16 - d)`` voxels;
:func:`read_tree` keeps the tree level (leaves with their depth) for counts and checks.
The writers rebuild the tree bottom-up and prune the way OctoMap does (eight leaf children
with equal values become one leaf; for ``.bt`` after reduction to free/occupied).
"""

from __future__ import annotations

import os
import struct
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Protocol

import numpy as np
from numpy.typing import NDArray

from gatsbi_cli.errors import MapError
from gatsbi_cli.fileio import atomic_write
from gatsbi_cli.grid.occupancy import SensorModel

DEPTH = 16
TREE_MAX = 32768
BT_HEADER = "# Octomap OcTree binary file"
OT_HEADER = "# Octomap OcTree file"
# bytes after the float32 log-odds of one .ot node, per tree type
OT_EXTRA = {"OcTree": 0, "ColorOcTree": 3, "OcTreeStamped": 4}
MAX_EXPANDED_VOXELS = 40_000_000

CODE_FREE = 1
CODE_OCC = 2
CODE_INNER = 3


@dataclass
class OctoTree:
    """Leaves of an OctoMap tree at tree level.

    ``leaf_keys (L, 3) int64`` unsigned key of each leaf's lowest corner voxel, ``leaf_depth (L,)
    int8`` (16 = one voxel; depth d covers ``2 ** (16 - d)`` voxels per axis), ``leaf_logodds (L,)
    float32``; ``size`` the node count (inner nodes + leaves) as read.
    """

    kind: str  # "bt" or "ot"
    tree_id: str
    res: float
    size: int
    inner: int
    leaf_keys: NDArray[np.int64]
    leaf_depth: NDArray[np.int8]
    leaf_logodds: NDArray[np.float32]
    threshold: float = 0.0

    @property
    def occupied(self) -> NDArray[np.bool_]:
        return self.leaf_logodds >= self.threshold

    def leaf_counts(self) -> dict[str, int]:
        occ = self.occupied
        return {
            "nodes": self.size,
            "inner": self.inner,
            "leaves": len(occ),
            "occupied_leaves": int(occ.sum()),
            "free_leaves": int((~occ).sum()),
        }

    def voxel_counts(self) -> dict[str, int]:
        """Voxels at the finest resolution that the leaves cover."""
        n = (np.int64(8) ** (DEPTH - self.leaf_depth.astype(np.int64))).astype(np.int64)
        occ = self.occupied
        return {"occupied": int(n[occ].sum()), "free": int(n[~occ].sum())}

    def expand(
        self, max_voxels: int = MAX_EXPANDED_VOXELS
    ) -> tuple[NDArray[np.int32], NDArray[np.float32]]:
        """Signed voxel keys ``(K, 3) int32`` and log-odds ``(K,) float32`` covered by the leaves."""
        span = (np.int64(1) << (DEPTH - self.leaf_depth.astype(np.int64))).astype(np.int64)
        total = int((span**3).sum())
        if total > max_voxels:
            raise MapError(
                f"the OctoMap's leaves cover {total} voxels at {self.res!r} m, more than the "
                f"{max_voxels} this reader expands; crop or coarsen the map in OctoMap first"
            )
        keys_out = []
        vals_out = []
        for s in np.unique(span):
            sel = span == s
            base = self.leaf_keys[sel]
            vals = self.leaf_logodds[sel]
            s_i = int(s)
            if s_i == 1:
                keys_out.append(base)
                vals_out.append(vals)
                continue
            g = np.arange(s_i, dtype=np.int64)
            off = np.stack(np.meshgrid(g, g, g, indexing="ij"), axis=-1).reshape(-1, 3)
            keys_out.append((base[:, None, :] + off[None, :, :]).reshape(-1, 3))
            vals_out.append(np.repeat(vals, len(off)))
        if not keys_out:
            return np.zeros((0, 3), np.int32), np.zeros(0, np.float32)
        keys = np.concatenate(keys_out) - TREE_MAX
        vals = np.concatenate(vals_out).astype(np.float32)
        order = np.lexsort((keys[:, 2], keys[:, 1], keys[:, 0]))
        return keys[order].astype(np.int32), vals[order]


# -- reading -------------------------------------------------------------------------------
def _read_header(raw: bytes, path: Path) -> tuple[str, str, float, int, int]:
    """(kind, id, res, size, offset of the data) from the text header."""
    nl = raw.find(b"\n")
    first = raw[: nl if nl >= 0 else 80].decode("latin-1").rstrip("\r")
    if first.startswith(BT_HEADER):
        kind = "bt"
    elif first.startswith(OT_HEADER):
        kind = "ot"
    else:
        raise MapError(
            f"{str(path)!r} is not an OctoMap file: first line {first[:60]!r}, expected "
            f"{BT_HEADER!r} (.bt) or {OT_HEADER!r} (.ot)"
        )
    pos = nl + 1
    tree_id, res, size = "OcTree", None, None
    while True:
        end = raw.find(b"\n", pos)
        if end < 0:
            raise MapError(f"{str(path)!r} is truncated: its header has no 'data' line")
        line = raw[pos:end].decode("latin-1").strip()
        pos = end + 1
        if not line or line.startswith("#"):
            continue
        token, _, value = line.partition(" ")
        try:
            if token == "id":
                tree_id = value.strip()
            elif token == "size":
                size = int(value)
            elif token == "res":
                res = float(value)
            elif token == "data":
                break
            else:
                raise MapError(f"{str(path)!r}: unknown OctoMap header line {line!r}")
        except ValueError:
            raise MapError(f"{str(path)!r}: bad OctoMap header line {line!r}") from None
    if res is None or not (res > 0) or size is None or size < 0:
        raise MapError(
            f"{str(path)!r}: OctoMap header lacks a valid 'res' ({res!r}) or 'size' ({size!r})"
        )
    return kind, tree_id, res, size, pos


def _child_offsets(depth: int) -> NDArray[np.int64]:
    """Key offset ``(8, 3)`` of child i of a node at ``depth``."""
    bit = 1 << (DEPTH - 1 - depth)
    i = np.arange(8)
    return np.stack([(i & 1), (i >> 1) & 1, (i >> 2) & 1], axis=1).astype(np.int64) * bit


_OFFSETS = [[tuple(int(v) for v in row) for row in _child_offsets(d)] for d in range(DEPTH)]


def _parse_bt(data: memoryview, path: Path) -> tuple[list[tuple[int, int, int, int, int]], int]:
    """Leaves ``(kx, ky, kz, depth, code)`` and the number of inner nodes of a .bt body."""
    leaves: list[tuple[int, int, int, int, int]] = []
    n = len(data)
    pos = 0
    inner = 0
    stack: list[tuple[int, int, int, int]] = [(0, 0, 0, 0)]
    while stack:
        kx, ky, kz, d = stack.pop()
        if pos + 2 > n:
            raise MapError(
                f"{str(path)!r} is truncated: the tree data ends after {n} bytes, inside node {inner + 1}"
            )
        word = data[pos] | (data[pos + 1] << 8)
        pos += 2
        inner += 1
        offs = _OFFSETS[d]
        pending = []
        for i in range(8):
            code = (word >> (2 * i)) & 3
            if code == 0:
                continue
            ox, oy, oz = offs[i]
            if code == CODE_INNER:
                if d + 1 >= DEPTH:
                    raise MapError(f"{str(path)!r} is corrupt: a voxel-level node claims children")
                pending.append((kx + ox, ky + oy, kz + oz, d + 1))
            else:
                leaves.append((kx + ox, ky + oy, kz + oz, d + 1, code))
        stack.extend(reversed(pending))
    return leaves, inner


def _parse_ot(
    data: memoryview, extra: int, path: Path
) -> tuple[list[tuple[int, int, int, int, float]], int]:
    """Leaves ``(kx, ky, kz, depth, logodds)`` and the number of inner nodes of a .ot body."""
    leaves: list[tuple[int, int, int, int, float]] = []
    n = len(data)
    rec = 4 + extra + 1
    unpack = struct.Struct("<f").unpack_from
    pos = 0
    inner = 0
    stack: list[tuple[int, int, int, int]] = [(0, 0, 0, 0)]
    while stack:
        kx, ky, kz, d = stack.pop()
        if pos + rec > n:
            raise MapError(
                f"{str(path)!r} is truncated: the tree data ends after {n} bytes, inside a node at depth {d}"
            )
        value = unpack(data, pos)[0]
        mask = data[pos + 4 + extra]
        pos += rec
        if mask == 0:
            if d == 0:
                continue  # a lone root: an empty tree
            leaves.append((kx, ky, kz, d, value))
            continue
        if d >= DEPTH:
            raise MapError(f"{str(path)!r} is corrupt: a voxel-level node claims children")
        inner += 1
        offs = _OFFSETS[d]
        for i in range(7, -1, -1):
            if mask & (1 << i):
                ox, oy, oz = offs[i]
                stack.append((kx + ox, ky + oy, kz + oz, d + 1))
    return leaves, inner


def _parse_compiled(
    data: NDArray[np.uint8], kind: str, extra: int, size: int, path: Path
) -> tuple[NDArray[np.int64], NDArray[np.int8], NDArray[np.float32], int]:
    """The compiled parsers for large bodies (the grid's C extension, else their numba twins in
    ``_io_kernels``): (keys, depth, value or code, inner)."""
    from types import ModuleType

    from gatsbi_cli.ckernels import c_extension

    found = c_extension("grid._cgrid")
    if found is None:
        from gatsbi_cli.grid import _io_kernels

        found = _io_kernels
    k: ModuleType = found

    keys = np.empty((size, 3), dtype=np.int64)
    depth = np.empty(size, dtype=np.int8)
    if kind == "bt":
        code = np.empty(size, dtype=np.int8)
        status, nl, inner = k.parse_bt(data, keys, depth, code)
        vals = code.astype(np.float32)
    else:
        vals = np.empty(size, dtype=np.float32)
        status, nl, inner = k.parse_ot(data, extra, keys, depth, vals)
    if status == -1:
        raise MapError(
            f"{str(path)!r} is truncated: the tree data ends after {len(data)} bytes, inside node {inner + 1}"
        )
    if status == -2:
        raise MapError(f"{str(path)!r} is corrupt: a voxel-level node claims children")
    if status == -3:
        raise MapError(
            f"{str(path)!r}: the data holds more nodes than the header's size {size}; the file is corrupt"
        )
    return keys[:nl], depth[:nl], vals[:nl], int(inner)


def read_tree(path: str | os.PathLike[str], compiled_above: int = 1 << 20) -> OctoTree:
    """Read an OctoMap ``.bt`` or ``.ot`` file (kind from its first line) at tree level.

    Bodies larger than ``compiled_above`` bytes are parsed by compiled kernels (C, or numba
    where the C extension was not built: about a hundred times faster than the pure-Python walk
    used for small files)."""
    p = Path(path)
    if not p.is_file():
        raise MapError(f"OctoMap file {str(path)!r} does not exist")
    raw = p.read_bytes()
    kind, tree_id, res, size, pos = _read_header(raw, p)
    data = memoryview(raw)[pos:]
    model = SensorModel()
    if kind == "ot" and size and tree_id not in OT_EXTRA:
        raise MapError(
            f"{str(path)!r} holds an OctoMap {tree_id!r}; this reader knows {sorted(OT_EXTRA)}"
        )
    if size and len(data) > compiled_above:
        keys, depth, vals, inner = _parse_compiled(
            np.frombuffer(data, dtype=np.uint8), kind, OT_EXTRA.get(tree_id, 0), size, p
        )
    else:
        if size == 0:
            leaves_bt: list[Any] = []
            inner = 0
        elif kind == "bt":
            leaves_bt, inner = _parse_bt(data, p)
        else:
            leaves_bt, inner = _parse_ot(data, OT_EXTRA[tree_id], p)
        arr = np.asarray(leaves_bt, dtype=np.float64).reshape(-1, 5)
        keys = arr[:, :3].astype(np.int64)
        depth = arr[:, 3].astype(np.int8)
        vals = arr[:, 4].astype(np.float32)
    if kind == "bt":
        vals = np.where(
            vals == CODE_OCC, np.float32(model.clamp_max_log), np.float32(model.clamp_min_log)
        ).astype(np.float32)
    read_nodes = inner + len(keys)
    if size and read_nodes != size:
        raise MapError(
            f"{str(path)!r}: the header says {size} nodes but the data holds {read_nodes}; the file is corrupt"
        )
    return OctoTree(
        kind, tree_id, res, size, inner, keys, depth, vals, threshold=model.threshold_log
    )


class VoxelMap(Protocol):
    """What the writers need of a map (a :class:`~gatsbi_cli.sitemap.SiteMap`): sparse voxel
    keys ``(N, 3) int`` with float32 log-odds for the environment and bridge grids."""

    res: float
    threshold: float
    keys: NDArray[np.int32]
    logodds: NDArray[np.float32]
    bridge_keys: NDArray[np.int32]
    bridge_logodds: NDArray[np.float32]


# -- writing -------------------------------------------------------------------------------
def _spread(v: NDArray[np.int64]) -> NDArray[np.uint64]:
    """Spread the 16 low bits of ``v`` to every third bit."""
    x = v.astype(np.uint64) & np.uint64(0xFFFF)
    x = (x | (x << np.uint64(16))) & np.uint64(0x0000FF0000FF)
    x = (x | (x << np.uint64(8))) & np.uint64(0x00F00F00F00F)
    x = (x | (x << np.uint64(4))) & np.uint64(0x0C30C30C30C3)
    x = (x | (x << np.uint64(2))) & np.uint64(0x249249249249)
    return x


def morton(keys: NDArray[np.int64]) -> NDArray[np.uint64]:
    """Morton code of unsigned keys ``(N, 3)``: digit per level = ``bx + 2 by + 4 bz``."""
    return (
        _spread(keys[:, 0])
        | (_spread(keys[:, 1]) << np.uint64(1))
        | (_spread(keys[:, 2]) << np.uint64(2))
    )


@dataclass
class _Tree:
    """All nodes of a tree built from voxels: unsigned key prefix, depth, value, child mask, codes."""

    keys: NDArray[np.int64]  # (M, 3) lowest voxel key under each node
    depth: NDArray[np.int64]  # (M,)
    value: NDArray[np.float32]  # (M,) log-odds (inner: max of children)
    mask: NDArray[np.uint8]  # (M,) bit i: child i exists
    codes: NDArray[np.uint16]  # (M,) .bt child codes, 2 bits per child


def _build(keys_u: NDArray[np.int64], vals: NDArray[np.float32], prune_on: NDArray[Any]) -> _Tree:
    """Tree over voxels ``keys_u (K, 3)`` (unsigned) with ``vals``; siblings prune when all eight
    are leaves with equal ``prune_on`` values (``.bt``: the free/occupied code; ``.ot``: log-odds)."""
    lvl = keys_u.copy()  # level coordinates: key >> (16 - d)
    val = vals.astype(np.float32)
    pv = np.asarray(prune_on)
    leaf = np.ones(len(lvl), dtype=bool)
    mask = np.zeros(len(lvl), dtype=np.uint8)
    codes = np.zeros(len(lvl), dtype=np.uint16)
    out_keys, out_depth, out_val, out_mask, out_codes = [], [], [], [], []
    code_of_leaf_occ = np.where(pv == 1, CODE_OCC, CODE_FREE) if pv.dtype == np.int8 else None
    for d in range(DEPTH, 0, -1):
        parent = lvl >> 1
        idx = ((lvl[:, 0] & 1) | ((lvl[:, 1] & 1) << 1) | ((lvl[:, 2] & 1) << 2)).astype(np.int64)
        packed = parent[:, 0] | (parent[:, 1] << 16) | (parent[:, 2] << 32)
        # group siblings by parent with one sort; reductions per group by reduceat / bincount
        order = np.argsort(packed, kind="stable")
        sp = packed[order]
        head = np.ones(len(sp), dtype=bool)
        head[1:] = sp[1:] != sp[:-1]
        starts = np.flatnonzero(head)
        uniq = sp[starts]
        m = len(uniq)
        inv = np.empty(len(sp), dtype=np.int64)
        inv[order] = np.cumsum(head) - 1
        count = np.diff(np.append(starts, len(sp)))
        pmask = np.bincount(
            inv, weights=(np.int64(1) << idx).astype(np.float64), minlength=m
        ).astype(np.int64)
        vmax = np.maximum.reduceat(val[order], starts) if m else np.zeros(0, np.float32)
        if code_of_leaf_occ is not None:
            ccode = np.where(leaf, code_of_leaf_occ, CODE_INNER).astype(np.int64)
        else:
            ccode = np.where(leaf, np.where(val >= 0, CODE_OCC, CODE_FREE), CODE_INNER).astype(
                np.int64
            )
        pcodes = np.bincount(
            inv, weights=(ccode << (2 * idx)).astype(np.float64), minlength=m
        ).astype(np.int64)
        pvf = pv.astype(np.float64)[order]
        pmin = np.minimum.reduceat(pvf, starts) if m else np.zeros(0)
        pmx = np.maximum.reduceat(pvf, starts) if m else np.zeros(0)
        all_leaf = np.bincount(inv, weights=leaf.astype(np.float64), minlength=m) == count
        prune = (count == 8) & all_leaf & (pmin == pmx)
        if d == 1:
            prune[:] = False  # the root stays an inner node
        keep = ~prune[inv]
        out_keys.append(lvl[keep] << (DEPTH - d))
        out_depth.append(np.full(int(keep.sum()), d, dtype=np.int64))
        out_val.append(val[keep])
        out_mask.append(mask[keep])
        out_codes.append(codes[keep])
        # parents become this loop's next level: pruned ones are leaves holding the common value
        lvl = np.stack([uniq & 0xFFFF, (uniq >> 16) & 0xFFFF, uniq >> 32], axis=1)
        val = vmax
        first = order[starts]  # one child per parent (all equal where it matters: pruned ones)
        pv = pv[first]
        leaf = prune
        mask = np.where(prune, 0, pmask).astype(np.uint8)
        codes = np.where(prune, 0, pcodes).astype(np.uint16)
        if code_of_leaf_occ is not None:
            code_of_leaf_occ = code_of_leaf_occ[first]
    if len(keys_u):
        out_keys.append(lvl << DEPTH)
        out_depth.append(np.zeros(len(lvl), dtype=np.int64))
        out_val.append(val)
        out_mask.append(mask)
        out_codes.append(codes)
    if not out_keys:
        return _Tree(
            np.zeros((0, 3), np.int64),
            np.zeros(0, np.int64),
            np.zeros(0, np.float32),
            np.zeros(0, np.uint8),
            np.zeros(0, np.uint16),
        )
    keys = np.concatenate(out_keys)
    depth = np.concatenate(out_depth)
    order = np.lexsort((depth, morton(keys)))
    return _Tree(
        keys[order],
        depth[order],
        np.concatenate(out_val)[order].astype(np.float32),
        np.concatenate(out_mask)[order],
        np.concatenate(out_codes)[order],
    )


def _grid_arrays(sm: VoxelMap, grid: str) -> tuple[NDArray[np.int64], NDArray[np.float32]]:
    if grid == "env":
        k, v = sm.keys, sm.logodds
    elif grid == "bridge":
        k, v = sm.bridge_keys, sm.bridge_logodds
    else:
        raise MapError(f"grid {grid!r} must be 'env' or 'bridge'")
    ku = k.astype(np.int64) + TREE_MAX
    if len(ku) and (ku.min() < 0 or ku.max() >= 2 * TREE_MAX):
        raise MapError(
            f"map keys exceed OctoMap's 16-bit key range at {sm.res!r} m; use a coarser resolution"
        )
    return ku, v.astype(np.float32)


def _header(kind: str, size: int, res: float) -> bytes:
    first = BT_HEADER if kind == "bt" else OT_HEADER
    return (
        f"{first}\n# (feel free to add / change comments, but leave the first line as it is!)\n#\n"
        f"# written by gatsbi\nid OcTree\nsize {size}\nres {res!r}\ndata\n"
    ).encode("ascii")


def bt_bytes(sm: VoxelMap, grid: str = "env") -> bytes:
    """The ``.bt`` file of a map's grid (maximum likelihood: occupied iff log-odds >= threshold)."""
    ku, v = _grid_arrays(sm, grid)
    state = (v >= np.float32(sm.threshold)).astype(np.int8)
    ml = np.where(
        state == 1, np.float32(SensorModel().clamp_max_log), np.float32(SensorModel().clamp_min_log)
    )
    tree = _build(ku, ml.astype(np.float32), state)
    inner = tree.mask != 0
    body = tree.codes[inner].astype("<u2").tobytes()
    return _header("bt", len(tree.depth), sm.res) + body


def ot_bytes(sm: VoxelMap, grid: str = "env") -> bytes:
    """The ``.ot`` file of a map's grid (float32 log-odds per node; inner nodes hold their children's max)."""
    ku, v = _grid_arrays(sm, grid)
    tree = _build(ku, v, v)
    rec = np.zeros(len(tree.depth), dtype=[("v", "<f4"), ("m", "u1")])
    rec["v"] = tree.value
    rec["m"] = tree.mask
    return _header("ot", len(tree.depth), sm.res) + rec.tobytes()


def write_bt(sm: VoxelMap, path: str | os.PathLike[str], grid: str = "env") -> None:
    """Write ``sm``'s environment (or bridge) grid as an OctoMap ``.bt`` atomically."""
    data = bt_bytes(sm, grid)
    with atomic_write(path, "wb") as fh:
        fh.write(data)


def write_ot(sm: VoxelMap, path: str | os.PathLike[str], grid: str = "env") -> None:
    """Write ``sm``'s environment (or bridge) grid as an OctoMap ``.ot`` atomically."""
    data = ot_bytes(sm, grid)
    with atomic_write(path, "wb") as fh:
        fh.write(data)

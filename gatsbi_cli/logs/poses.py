"""Pose tracks and a TF buffer: interpolation at a stamp, never extrapolation.

A :class:`Track` is a time series of rigid transforms (linear position, slerp rotation); a
query outside its coverage by more than ``tol`` seconds returns ``None``. The
:class:`TfBuffer` holds one parent per child frame (static or dynamic edges) and composes frame
chains. Transforms are 4x4 float64 matrices named ``T_parent_child`` (``p_parent = T @ p_child``).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from types import ModuleType
from typing import TypedDict

import numpy as np
from numpy.typing import NDArray

from gatsbi_cli.ckernels import c_extension
from gatsbi_cli.errors import LogError
from gatsbi_cli.logs.messages import PoseSample

DEFAULT_TOL = 0.1  # seconds of pose coverage tolerance at either end of a track
MIN_GAP_S = 1.0  # poses further apart than max(MIN_GAP_S, GAP_FACTOR x median step) are a hole
GAP_FACTOR = 10.0

#: A run of pose samples: times (K,), positions (K, 3), quaternions (K, 4) x, y, z, w.
Chunk = tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]


def quat_ok(q: NDArray[np.float64]) -> bool:
    """A usable quaternion: finite and not (near) zero length (plain floats: this runs once
    per pose message, where NumPy's per-call cost on 4 numbers dominated)."""
    x, y, z, w = q.tolist()
    if not (math.isfinite(x) and math.isfinite(y) and math.isfinite(z) and math.isfinite(w)):
        return False
    return x * x + y * y + z * z + w * w > 1e-12


def _median(x: NDArray[np.float64]) -> float:
    """``np.median`` of finite values, the same number, without the ``numpy.ma`` import (25 ms
    of every short command) its NaN check makes."""
    n = x.size
    s = np.partition(x, [(n - 1) // 2, n // 2])
    return float(s[n // 2]) if n % 2 else float((s[n // 2 - 1] + s[n // 2]) / 2.0)


def usable_rows(p: NDArray[np.float64], q: NDArray[np.float64]) -> NDArray[np.bool_]:
    """Per row of ``p (K, 3)`` and ``q (K, 4)``: :func:`finite3` and :func:`quat_ok`, the same
    arithmetic."""
    x, y, z, w = q[:, 0], q[:, 1], q[:, 2], q[:, 3]
    fin = np.isfinite(p).all(axis=1) & np.isfinite(q).all(axis=1)
    with np.errstate(over="ignore", invalid="ignore"):
        norm = x * x + y * y + z * z + w * w
    return fin & (norm > 1e-12)


def finite3(p: NDArray[np.float64]) -> bool:
    """All three numbers of ``p`` finite."""
    x, y, z = p.tolist()
    return math.isfinite(x) and math.isfinite(y) and math.isfinite(z)


def identities(k: int) -> NDArray[np.float64]:
    """(k, 4, 4) identity matrices (``np.broadcast_to(np.eye(4), (k, 4, 4)).copy()``)."""
    T = np.zeros((k, 4, 4))
    T[:, _DIAG, _DIAG] = 1.0
    return T


_DIAG = np.arange(4)


def matrix(p: NDArray[np.float64], R: NDArray[np.float64]) -> NDArray[np.float64]:
    """(3,) translation and (3, 3) rotation -> (4, 4) transform."""
    T = np.eye(4)
    T[:3, :3] = R
    T[:3, 3] = p
    return T


def quat_to_matrix(q: NDArray[np.float64]) -> NDArray[np.float64]:
    """Quaternion x, y, z, w (normalised here) -> (3, 3) rotation matrix."""
    x, y, z, w = np.asarray(q, dtype=np.float64) / math.sqrt(float(np.dot(q, q)))
    return np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
            [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
            [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
        ]
    )


def quat_multiply(a: NDArray[np.float64], b: NDArray[np.float64]) -> NDArray[np.float64]:
    """Hamilton products ``a * b`` of quaternions ``(K, 4)`` x, y, z, w."""
    ax, ay, az, aw = a.T
    bx, by, bz, bw = b.T
    return np.stack(
        [
            aw * bx + ax * bw + ay * bz - az * by,
            aw * by - ax * bz + ay * bw + az * bx,
            aw * bz + ax * by - ay * bx + az * bw,
            aw * bw - ax * bx - ay * by - az * bz,
        ],
        axis=1,
    )


def rotvec_to_quats(rv: NDArray[np.float64]) -> NDArray[np.float64]:
    """Rotation vectors ``(K, 3)`` (axis times angle, radians) -> unit quaternions ``(K, 4)``."""
    angle = np.linalg.norm(rv, axis=1)
    small = angle < 1e-3
    # sin(angle / 2) / angle, by its Taylor series where the quotient loses precision
    scale = np.where(
        small,
        0.5 - angle**2 / 48.0 + angle**4 / 3840.0,
        np.sin(0.5 * angle) / np.where(small, 1.0, angle),
    )
    return np.concatenate([rv * scale[:, None], np.cos(0.5 * angle)[:, None]], axis=1)


def step_rotvecs(q: NDArray[np.float64]) -> NDArray[np.float64]:
    """Rotation vectors ``(M - 1, 3)`` from each unit quaternion to the next, the short way."""
    conj = q[:-1] * np.array([-1.0, -1.0, -1.0, 1.0])
    r = quat_multiply(conj, q[1:])
    r[r[:, 3] < 0] *= -1.0  # q and -q are one rotation: take the one with w >= 0
    s = np.linalg.norm(r[:, :3], axis=1)
    angle = 2.0 * np.arctan2(s, r[:, 3])
    small = s < 1e-12
    return r[:, :3] * np.where(small, 2.0, angle / np.where(small, 1.0, s))[:, None]


def quats_to_matrices(q: NDArray[np.float64]) -> NDArray[np.float64]:
    """Unit quaternions ``(K, 4)`` x, y, z, w -> rotation matrices ``(K, 3, 3)``."""
    x, y, z, w = q.T
    return np.stack(
        [
            1 - 2 * (y * y + z * z),
            2 * (x * y - z * w),
            2 * (x * z + y * w),
            2 * (x * y + z * w),
            1 - 2 * (x * x + z * z),
            2 * (y * z - x * w),
            2 * (x * z - y * w),
            2 * (y * z + x * w),
            1 - 2 * (x * x + y * y),
        ],
        axis=1,
    ).reshape(-1, 3, 3)


def extrinsic_matrix(extrinsic: Sequence[float]) -> NDArray[np.float64]:
    """``(x, y, z, roll, pitch, yaw)`` (metres, radians; R = Rz(yaw) Ry(pitch) Rx(roll)) -> (4, 4)."""
    vals = [float(v) for v in extrinsic]
    if len(vals) != 6 or not all(math.isfinite(v) for v in vals):
        raise LogError(
            f"extrinsic {tuple(extrinsic)!r} must be 6 finite numbers x,y,z,roll,pitch,yaw "
            "(metres, radians)"
        )
    x, y, z, roll, pitch, yaw = vals
    cr, sr, cp, sp, cy, sy = (
        math.cos(roll),
        math.sin(roll),
        math.cos(pitch),
        math.sin(pitch),
        math.cos(yaw),
        math.sin(yaw),
    )
    R = np.array(
        [
            [cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr],
            [sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr],
            [-sp, cp * sr, cp * cr],
        ]
    )
    return matrix(np.array([x, y, z]), R)


class Track:
    """Transforms over time. ``t``: (M,) seconds sorted, ``p``: (M, 3), ``q``: (M, 4) x, y, z, w."""

    def __init__(
        self, t: NDArray[np.float64], p: NDArray[np.float64], q: NDArray[np.float64]
    ) -> None:
        order = np.argsort(t, kind="stable")
        t, p, q = t[order], p[order], q[order]
        # keep the last sample of equal stamps, so times are strictly increasing
        keep = np.ones(t.shape[0], dtype=bool)
        keep[:-1] = t[1:] != t[:-1]
        self.t, self.p, self.q = t[keep], p[keep], q[keep]
        if self.t.size == 0:
            raise LogError("a pose track needs at least one pose")
        self._slerp: tuple[NDArray[np.float64], NDArray[np.float64]] | None = None
        # a hole in the poses (a dropout) is not bridged: beyond this gap there is no coverage
        steps = np.diff(self.t)
        self.max_gap = max(MIN_GAP_S, GAP_FACTOR * _median(steps)) if steps.size else 0.0

    @classmethod
    def from_samples(cls, samples: Sequence[PoseSample]) -> Track:
        """A track from pose samples, in the order given."""
        return cls(
            np.array([s.stamp for s in samples], dtype=np.float64),
            np.array([s.p for s in samples], dtype=np.float64).reshape(-1, 3),
            np.array([s.q for s in samples], dtype=np.float64).reshape(-1, 4),
        )

    @classmethod
    def from_chunks(cls, chunks: Sequence[Chunk]) -> Track:
        """A track from runs of samples ``(t (K,), p (K, 3), q (K, 4))``, in the order given
        (the same track as :meth:`from_samples` of those samples)."""
        return cls(
            np.concatenate([c[0] for c in chunks]).astype(np.float64, copy=False),
            np.concatenate([c[1] for c in chunks]).astype(np.float64, copy=False).reshape(-1, 3),
            np.concatenate([c[2] for c in chunks]).astype(np.float64, copy=False).reshape(-1, 4),
        )

    @property
    def start(self) -> float:
        """First stamp, seconds."""
        return float(self.t[0])

    @property
    def end(self) -> float:
        """Last stamp, seconds."""
        return float(self.t[-1])

    def __len__(self) -> int:
        return int(self.t.size)

    def covers(self, t: float, tol: float = DEFAULT_TOL) -> bool:
        """True when ``t`` lies within the track's span, widened by ``tol`` seconds."""
        return self.start - tol <= t <= self.end + tol

    def at(self, t: float, tol: float = DEFAULT_TOL) -> NDArray[np.float64] | None:
        """(4, 4) transform at ``t`` (clamped to the ends within ``tol``), or None outside."""
        ok, T = self.at_many(np.array([t], dtype=np.float64), tol)
        return T[0] if ok[0] else None

    def _rotation_at(self, t: float) -> NDArray[np.float64]:
        R: NDArray[np.float64] = self._rotations(np.array([t]))[0]
        return R

    def _slerp_tables(self) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """Unit quaternions ``(M, 4)`` and the rotation vector ``(M - 1, 3)`` of each step, once."""
        if self._slerp is None:
            q = self.q / np.linalg.norm(self.q, axis=1, keepdims=True)
            self._slerp = (q, step_rotvecs(q))
        return self._slerp

    def _rotations(self, t: NDArray[np.float64]) -> NDArray[np.float64]:
        """(K, 3, 3) slerp rotations at times ``t`` inside [start, end], all in one pass."""
        if self.t.size == 1:
            return np.broadcast_to(quat_to_matrix(self.q[0]), (t.size, 3, 3)).copy()
        i = np.clip(np.searchsorted(self.t, t, side="right") - 1, 0, self.t.size - 2)
        a = (t - self.t[i]) / (self.t[i + 1] - self.t[i])
        return self._slerp_at(i, a)

    def _slerp_at(self, i: NDArray[np.intp], a: NDArray[np.float64]) -> NDArray[np.float64]:
        """(K, 3, 3) rotations at fraction ``a`` of the steps ``i -> i + 1``."""
        q, rv = self._slerp_tables()
        r = rotvec_to_quats(rv[i] * a[:, None])
        ck = c_extension("logs._clogs")
        if ck is None:
            return quats_to_matrices(quat_multiply(q[i], r))
        out = np.empty((i.size, 3, 3), dtype=np.float64)
        ck.rotations(np.ascontiguousarray(q[i]), np.ascontiguousarray(r), out)
        return out

    def at_many(
        self, t: NDArray[np.float64], tol: float = DEFAULT_TOL
    ) -> tuple[NDArray[np.bool_], NDArray[np.float64]]:
        """Vectorized :meth:`at`: ``t`` (K,) -> (ok (K,) bool, T (K, 4, 4)); identity where not ok."""
        t = np.asarray(t, dtype=np.float64).reshape(-1)
        ck = c_extension("logs._clogs")
        if ck is not None and self.t.size > 1:
            return self._at_many_c(ck, t, tol)
        ok = (t >= self.start - tol) & (t <= self.end + tol)
        T = identities(t.size)
        if not ok.any():
            return ok, T
        idx = np.flatnonzero(ok)
        tc = np.clip(t[idx], self.start, self.end)
        if self.t.size == 1:
            p = np.broadcast_to(self.p[0], (tc.size, 3))
        else:
            i = np.clip(np.searchsorted(self.t, tc, side="right") - 1, 0, self.t.size - 2)
            bridged = (self.t[i + 1] - self.t[i]) <= self.max_gap
            if not bridged.all():
                ok[idx[~bridged]] = False
                idx, tc, i = idx[bridged], tc[bridged], i[bridged]
            a = (tc - self.t[i]) / (self.t[i + 1] - self.t[i])
            p = self.p[i] + a[:, None] * (self.p[i + 1] - self.p[i])
        if idx.size:
            # the rotations at the same steps and fractions (as _rotations(tc) finds them)
            T[idx, :3, :3] = self._rotations(tc) if self.t.size == 1 else self._slerp_at(i, a)
            T[idx, :3, 3] = p
        return ok, T

    def _at_many_c(
        self, ck: ModuleType, t: NDArray[np.float64], tol: float
    ) -> tuple[NDArray[np.bool_], NDArray[np.float64]]:
        """:meth:`at_many` in C, around NumPy's sines, cosines and powers: the same numbers."""
        q, rv = self._slerp_tables()
        t = np.ascontiguousarray(t)
        k = t.size
        ok = np.empty(k, dtype=np.bool_)
        rows, i = np.empty(k, dtype=np.int64), np.empty(k, dtype=np.int64)
        a, angle = np.empty(k), np.empty(k)
        pos, v = np.empty((k, 3)), np.empty((k, 3))
        tt, pp = np.ascontiguousarray(self.t), np.ascontiguousarray(self.p)
        lo, hi = self.start - tol, self.end + tol
        args = (lo, hi, self.start, self.end, float(self.max_gap))
        m = ck.track_prep(t, tt, pp, np.ascontiguousarray(rv), *args, ok, rows, i, a, pos, v, angle)
        T = np.empty((k, 4, 4))
        g = angle[:m]
        # rotvec_to_quats' sines, cosines and fourth powers, as NumPy computes them
        sn, cs, g4 = np.sin(0.5 * g), np.cos(0.5 * g), g**4
        ck.track_finish(rows[:m], i[:m], pos[:m], v[:m], g, sn, cs, g4, np.ascontiguousarray(q), T)
        return ok, T


class TfEdge(TypedDict):
    """One edge of the TF tree: ``parent -> child``, from ``/tf_static`` or not, transforms seen."""

    child: str
    parent: str
    static: bool
    count: int


class TfBuffer:
    """All transforms of ``/tf`` and ``/tf_static``: one parent per child, static or dynamic."""

    def __init__(self, tol: float = DEFAULT_TOL) -> None:
        self.tol = tol
        self.parent: dict[str, str] = {}
        self.static: dict[str, NDArray[np.float64]] = {}
        self.counts: dict[str, int] = {}
        self.warnings: list[str] = []
        self._samples: dict[str, list[Chunk]] = {}
        self.tracks: dict[str, Track] = {}
        self._bad_quats = 0

    def add(self, s: PoseSample, static: bool) -> None:
        """Add one parent->child transform (frame names already without a leading '/')."""
        if not s.frame or not s.child or s.frame == s.child:
            return
        if not quat_ok(s.q) or not finite3(s.p):
            self._bad_quats += 1
            return
        old = self.parent.get(s.child)
        if old is not None and old != s.frame:
            msg = f"TF frame {s.child!r} has two parents {old!r} and {s.frame!r}; using {old!r}"
            if msg not in self.warnings:
                self.warnings.append(msg)
            return
        self.parent[s.child] = s.frame
        self.counts[s.child] = self.counts.get(s.child, 0) + 1
        if static:
            self.static[s.child] = matrix(s.p, quat_to_matrix(s.q))
        else:
            one = (np.array([s.stamp], dtype=np.float64), s.p.reshape(1, 3), s.q.reshape(1, 4))
            self._samples.setdefault(s.child, []).append(one)

    def add_rows(
        self,
        pairs: Sequence[tuple[str, str]],
        pair: NDArray[np.int64],
        t: NDArray[np.float64],
        p: NDArray[np.float64],
        q: NDArray[np.float64],
        static: NDArray[np.bool_],
    ) -> None:
        """Many :meth:`add` calls at once, the same result: row ``i`` is the transform
        ``pairs[pair[i]]`` (parent, child) at ``t[i]`` with ``p[i]``, ``q[i]``, from
        ``/tf_static`` when ``static[i]``. Rows are taken in order; where a child has two
        parents (the order decides which one is kept) they go one by one through :meth:`add`."""
        if pair.size == 0:
            return
        good = usable_rows(p, q)
        named = np.array([bool(f) and bool(c) and f != c for f, c in pairs], dtype=bool)[pair]
        rows = np.flatnonzero(named & good)
        frames: dict[str, set[str]] = {}
        for k in sorted(set(pair[rows].tolist())):
            frames.setdefault(pairs[k][1], set()).add(pairs[k][0])
        if any(len(fs) > 1 or self.parent.get(c, f) != f for c, fs in frames.items() for f in fs):
            for i in range(pair.size):  # a child with two parents: the order decides
                f, c = pairs[int(pair[i])]
                self.add(PoseSample(float(t[i]), f, c, p[i].copy(), q[i].copy()), bool(static[i]))
            return
        self._bad_quats += int((named & ~good).sum())
        names = sorted(frames)
        child = np.searchsorted(names, [c for _, c in pairs])  # child index of each pair
        for sel, what in (
            (rows, "edge"),
            (rows[static[rows]], "static"),
            (rows[~static[rows]], "track"),
        ):
            if sel.size == 0:
                continue
            crow = child[pair[sel]]
            ks, first = np.unique(crow, return_index=True)
            for k in ks[np.argsort(first)].tolist():  # the order add() meets the children in
                c, mine = names[k], sel[crow == k]
                if what == "edge":
                    self.parent[c] = next(iter(frames[c]))
                    self.counts[c] = self.counts.get(c, 0) + int(mine.size)
                elif what == "static":
                    last = int(mine[-1])
                    self.static[c] = matrix(p[last], quat_to_matrix(q[last]))
                else:
                    self._samples.setdefault(c, []).append((t[mine], p[mine], q[mine]))

    def finalize(self) -> None:
        """Build the dynamic tracks (call once after the last :meth:`add`)."""
        for child, samples in self._samples.items():
            if child not in self.static:
                self.tracks[child] = Track.from_chunks(samples)
        self._samples.clear()
        if self._bad_quats:
            self.warnings.append(
                f"{self._bad_quats} TF transforms with a zero or non-finite quaternion ignored"
            )

    @property
    def frames(self) -> list[str]:
        """Every frame of the tree, sorted."""
        return sorted(set(self.parent) | set(self.parent.values()))

    def is_static(self, child: str) -> bool:
        """True when the edge to ``child`` comes from ``/tf_static``."""
        return child in self.static

    def chain(self, frame: str) -> list[str]:
        """``[frame, parent, grandparent, ..., root]``."""
        out = [frame]
        while out[-1] in self.parent:
            nxt = self.parent[out[-1]]
            if nxt in out:
                raise LogError(f"TF frames form a loop: {' -> '.join([*out, nxt])}")
            out.append(nxt)
        return out

    def root(self, frame: str) -> str:
        """The root frame above ``frame``."""
        return self.chain(frame)[-1]

    def to_ancestor(self, frame: str, ancestor: str, t: float) -> NDArray[np.float64] | None:
        """``T_ancestor_frame`` at ``t``; None when an edge does not cover ``t``.

        Raises LogError when ``ancestor`` is not on the chain of ``frame``.
        """
        chain = self.chain(frame)
        if ancestor not in chain:
            raise LogError(
                f"TF has no chain from {frame!r} up to {ancestor!r}; {frame!r} leads to "
                f"{' -> '.join(chain)}"
            )
        T = np.eye(4)
        for child in chain[: chain.index(ancestor)]:
            if child in self.static:
                E = self.static[child]
            else:
                E_or_none = self.tracks[child].at(t, self.tol)
                if E_or_none is None:
                    return None
                E = E_or_none
            T = E @ T
        return T

    def to_ancestor_many(
        self, frame: str, ancestor: str, t: NDArray[np.float64]
    ) -> tuple[NDArray[np.bool_], NDArray[np.float64]]:
        """Vectorized :meth:`to_ancestor`: (ok (K,), T_ancestor_frame (K, 4, 4))."""
        chain = self.chain(frame)
        if ancestor not in chain:
            self.to_ancestor(frame, ancestor, 0.0)  # raises the explanatory LogError
        t = np.asarray(t, dtype=np.float64).reshape(-1)
        ok = np.ones(t.size, dtype=bool)
        T = identities(t.size)
        for child in chain[: chain.index(ancestor)]:
            if child in self.static:
                T = self.static[child] @ T
            else:
                ok_e, E = self.tracks[child].at_many(t, self.tol)
                ok &= ok_e
                T = E @ T
        return ok, T

    def coverage(self, frame: str, ancestor: str) -> tuple[float, float] | None:
        """Time span where every dynamic edge from ``frame`` up to ``ancestor`` has data (None: all static)."""
        chain = self.chain(frame)
        lo, hi = -math.inf, math.inf
        dynamic = False
        for child in chain[: chain.index(ancestor)] if ancestor in chain else []:
            if child in self.tracks:
                dynamic = True
                lo, hi = max(lo, self.tracks[child].start), min(hi, self.tracks[child].end)
        return (lo, hi) if dynamic else None

    def moving_frame(self, frame: str) -> str:
        """The deepest frame on ``frame``'s chain with a dynamic parent edge (the body); else the root."""
        for f in self.chain(frame):
            if f in self.tracks:
                return f
        return self.root(frame)

    def tree(self) -> list[TfEdge]:
        """``[{child, parent, static, count}]`` sorted by child, for ``gatsbi info``."""
        return [
            {
                "child": c,
                "parent": p,
                "static": c in self.static,
                "count": self.counts.get(c, 0),
            }
            for c, p in sorted(self.parent.items())
        ]

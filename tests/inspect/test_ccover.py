"""The covering model's C set-cover kernels (``inspect._ccover``) against their numba twins
(``inspect._cover_kernels``): the same photo lists, greedy choice (ties included) and
alternatives, bit for bit, on seeded random visibility lists."""

from __future__ import annotations

import numpy as np
import pytest

from gatsbi_cli.inspect import cover_kernels as CK

C = CK.c_extension("inspect._ccover")


def test_the_install_built_the_cover_kernels() -> None:
    assert C is not None, "the README's install should build gatsbi_cli.inspect._ccover"


def _axes(rng: np.random.Generator, n: int) -> np.ndarray:
    """Camera axes (optical, right, down) as rows: random rotations, and straight down/up."""
    out = []
    for _ in range(n):
        q, r = np.linalg.qr(rng.normal(size=(3, 3)))
        out.append((q * np.sign(np.diag(r))).T)
    out.append(np.array([[0.0, 0.0, -1.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]]))
    out.append(np.array([[0.0, 0.0, 1.0], [1.0, 0.0, 0.0], [0.0, -1.0, 0.0]]))
    return np.ascontiguousarray(out, dtype=np.float64)


def _lists(rng: np.random.Generator, n_pos: int, n_face: int):
    sizes = rng.integers(0, 60, n_pos)
    ptr = np.concatenate([[0], np.cumsum(sizes)]).astype(np.int64)
    face = np.concatenate([rng.choice(n_face, s, replace=False) for s in sizes]).astype(np.int64)
    d = rng.normal(size=(len(face), 3))
    dirs = (d / np.linalg.norm(d, axis=1, keepdims=True)).astype(np.float32)
    return ptr, face, dirs


@pytest.mark.parametrize("seed", range(5))
def test_cover_kernels_match_numba(seed: int) -> None:
    from gatsbi_cli.inspect import _cover_kernels as N

    rng = np.random.default_rng(seed)
    n_pos, n_face = int(rng.integers(1, 80)), 300
    ptr, face, dirs = _lists(rng, n_pos, n_face)
    axes = _axes(rng, int(rng.integers(1, 9)))
    th, tv = 0.6, 0.45
    pp_c, pf_c = CK.photo_lists(ptr, face, dirs, axes, th, tv)
    pp_n, pf_n = N.photo_lists(ptr, face, dirs, axes, th, tv)
    assert np.array_equal(pp_c, pp_n) and np.array_equal(pf_c, pf_n) and len(pf_c) > 0
    # weights with many equal values (ties: the lowest photo index) and some zeros
    weight = rng.integers(0, 4, n_face).astype(np.float64) * 0.25
    for min_gain, cap in ((0.1, 10**6), (1.0, 10**6), (0.1, 3)):
        cov_c = np.asarray(weight <= 0)
        cov_n = cov_c.copy()
        ch_c = CK.greedy_sets(pp_c, pf_c, weight, cov_c, min_gain, cap)
        ch_n = N.greedy_sets(pp_n, pf_n, weight, cov_n, min_gain, cap)
        assert np.array_equal(ch_c, ch_n) and np.array_equal(cov_c, cov_n)
    assert len(ch_c) > 0
    n_o = len(axes)
    cnt = np.zeros(n_face, dtype=np.int64)
    for j in ch_c:
        cnt[pf_c[pp_c[j] : pp_c[j + 1]]] += 1
    pos = rng.integers(0, 6, (n_pos, 3)).astype(np.float64)  # equal distances: ties
    nb = [np.flatnonzero(np.abs(pos - pos[j // n_o]).max(axis=1) <= 3) for j in ch_c]
    nb_ptr = np.concatenate([[0], np.cumsum([len(x) for x in nb])]).astype(np.int64)
    nb_idx = np.concatenate(nb).astype(np.int64)
    for share, kmax in ((0.0, 4), (0.3, 2), (0.9, 1)):
        args = (pp_c, pf_c, weight, cnt, ch_c, nb_ptr, nb_idx, pos, n_o, share, kmax)
        assert np.array_equal(CK.alternatives(*args), N.alternatives(*args))


def test_bad_arrays_are_refused() -> None:
    ptr = np.array([0, 2], np.int64)
    face = np.array([0, 5], np.int64)
    with pytest.raises(ValueError, match="inconsistent"):  # face 5 of 3 weights
        C.greedy_sets(ptr, face, np.ones(3), np.zeros(3, bool), 0.1, 4, np.zeros(4, np.int64))
    with pytest.raises(TypeError, match="element type"):
        C.photo_lists(
            ptr, face, np.zeros((2, 3)), np.zeros((1, 3, 3)), 0.5, 0.5, np.zeros(2, np.int64)
        )
    with pytest.raises(TypeError, match="in place"):
        CK.greedy_sets(ptr, np.array([0, 1]), np.ones(3), np.zeros(3, np.int8), 0.1, 4)
    # found crashing by an AddressSanitizer run: faces past the last photo's list (the reverse
    # index used unset entries), and a photo count per position that overflowed the check
    for p_, f_ in ((np.array([0, 1]), np.array([0, 1])), (ptr, np.array([0, 1, 2]))):
        with pytest.raises(ValueError, match="inconsistent"):
            C.greedy_sets(p_, f_, np.ones(3), np.zeros(3, bool), 0.1, 4, np.zeros(4, np.int64))
    pp, pf = np.array([0, 1, 2, 3, 4], np.int64), np.array([0, 1, 2, 0], np.int64)
    for n_o in (2**62, 2**63 - 1):
        with pytest.raises(ValueError, match="inconsistent"):
            C.alternatives(
                pp, pf, np.ones(3), np.ones(3, np.int64), np.array([0], np.int64),
                np.array([0, 1], np.int64), np.array([0], np.int64), np.zeros((1, 3)), n_o, 0.5,
                np.zeros((1, 2), np.int64),
            )  # fmt: skip

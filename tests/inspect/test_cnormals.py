"""The surface model's face normals in C (``inspect._cnormals``) against their numba twin
(``_surface_kernels.smooth_normals``): the same normals, bit for bit, on random voxel sets and on
a staircase approximating a slanted plane (where the estimate must follow the plane)."""

from __future__ import annotations

import numpy as np
import pytest

from gatsbi_cli.inspect import normal_kernels as NK

N = np.array([[1, 0, 0], [-1, 0, 0], [0, 1, 0], [0, -1, 0], [0, 0, 1], [0, 0, -1]])


def test_the_install_built_the_normal_kernels() -> None:
    assert NK.c_extension("inspect._cnormals") is not None


def _faces(occ: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    has = np.zeros(occ.shape, np.uint8)
    idx = np.argwhere(occ)
    fv, fd = [], []
    for d in range(6):
        nb = idx + N[d]
        inside = np.all((nb >= 0) & (nb < np.array(occ.shape)), axis=1)
        exposed = np.ones(len(idx), bool)
        exposed[inside] = ~occ[nb[inside, 0], nb[inside, 1], nb[inside, 2]]
        e = idx[exposed]
        has[e[:, 0], e[:, 1], e[:, 2]] |= np.uint8(1 << d)
        fv.append(e)
        fd.append(np.full(len(e), d))
    return has, np.concatenate(fv).astype(np.int64), np.concatenate(fd).astype(np.int64)


def _scenes() -> list[np.ndarray]:
    rng = np.random.default_rng(12)
    out = [rng.random(tuple(int(v) for v in rng.integers(4, 18, 3))) < p for p in (0.05, 0.3, 0.6)]
    x, y, z = np.meshgrid(np.arange(24), np.arange(10), np.arange(20), indexing="ij")
    out.append(z <= 0.4 * x + 2)  # a 22-degree slope of voxel steps
    out.append(np.zeros((3, 3, 3), bool))  # no face
    return out


@pytest.mark.parametrize("scene", range(5))
@pytest.mark.parametrize("w", [1, 2])
def test_normals_match_numba(scene: int, w: int) -> None:
    from gatsbi_cli.inspect import _surface_kernels as S

    has, fvox, fdir = _faces(_scenes()[scene])
    got = NK.smooth_normals(has, fvox, fdir, w)
    want = S.smooth_normals(has, fvox, fdir, w)
    assert got.dtype == np.float64 and got.shape == (len(fvox), 3)
    assert np.array_equal(got, want)
    if scene == 3 and w == 2:  # the slope's top faces follow the plane: tilted off the z axis
        top = (fdir == 4) & (fvox[:, 0] > 4) & (fvox[:, 0] < 19)
        tilt = np.degrees(np.arccos(got[top, 2]))
        assert np.median(tilt) == pytest.approx(np.degrees(np.arctan(0.4)), abs=4.0)


def test_bad_arrays_are_refused() -> None:
    c = NK.c_extension("inspect._cnormals")
    has = np.zeros((2, 2, 2), np.uint8)
    with pytest.raises(ValueError, match="fdir"):
        c.smooth_normals(has, np.zeros((1, 3), np.int64), np.array([7]), 1, 0.15, np.zeros((1, 3)))
    with pytest.raises(TypeError, match="element type"):
        c.smooth_normals(
            has.astype(bool), np.zeros((1, 3), np.int64), np.array([0]), 1, 0.15, np.zeros((1, 3))
        )


def test_only_lapacks_dsyevd_is_taken() -> None:
    """set_dsyevd calls through the capsule it is given: a capsule of another kind (it jumped
    into the datetime API under AddressSanitizer) or another LAPACK routine is refused, and the
    one set before stays."""
    import datetime  # noqa: F401 (its C API capsule)

    from scipy.linalg import cython_lapack

    c = NK.c_extension("inspect._cnormals")
    assert c is not None
    with pytest.raises(TypeError, match="not LAPACK's dsyevd"):
        c.set_dsyevd(datetime.datetime_CAPI)
    with pytest.raises(TypeError, match="not LAPACK's dsyevd"):
        c.set_dsyevd(cython_lapack.__pyx_capi__["dsyev"])  # type: ignore[attr-defined]
    c.set_dsyevd(cython_lapack.__pyx_capi__["dsyevd"])  # type: ignore[attr-defined]
    occ = np.zeros((5, 5, 5), bool)
    occ[1:4, 1:4, 1:4] = True
    has, fv, fd = _faces(occ)
    out = NK.smooth_normals(has, fv, fd, 1)
    assert np.isfinite(out).all()

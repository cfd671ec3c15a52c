"""What makes ``gatsbi map`` fast end to end: numpy slerp (no scipy), stored ``.gmap`` members."""

from __future__ import annotations

import subprocess
import sys
import zipfile
from pathlib import Path

import numpy as np
import pytest

from gatsbi_cli.logs.poses import Track
from gatsbi_cli.sitemap import SiteMap
from tests.conftest import ROOT, SAMPLE_DATA


@pytest.mark.parametrize("step", [1.0, 1e-3, 1e-9, 0.0])
def test_track_rotations_match_scipy_slerp(step: float) -> None:
    """Rotations at 2,000 times equal scipy's Slerp to 1e-14, with sign-flipped, unnormalised
    quaternions and steps from a radian down to none."""
    from scipy.spatial.transform import Rotation, Slerp

    rng = np.random.default_rng(3)
    n = 200
    t = np.cumsum(rng.uniform(0.01, 0.1, n))
    rv = np.cumsum(rng.normal(size=(n, 3)) * step, axis=0)
    q = Rotation.from_rotvec(rv).as_quat() * rng.uniform(0.5, 2.0, (n, 1))
    q[::5] *= -1.0
    times = np.concatenate([t[[0, 7, -1]], np.sort(rng.uniform(t[0], t[-1], 2000))])
    want = Slerp(t, Rotation.from_quat(q))(times).as_matrix()
    ok, T = Track(t, np.zeros((n, 3)), q).at_many(times)
    assert ok.all()
    np.testing.assert_allclose(T[:, :3, :3], want, rtol=0, atol=1e-14)


def test_map_command_imports_no_scipy_spatial(tmp_path: Path) -> None:
    """``gatsbi map`` on the sample log imports no scipy.spatial, open3d or matplotlib (numba itself imports bare scipy)."""
    out = tmp_path / "g.gmap"
    code = (
        "import sys\n"
        "from gatsbi_cli.cli.main import main\n"
        "try:\n"
        f"    main(['-q', 'map', {str(SAMPLE_DATA / 'box_girder.mcap')!r}, '--end', '10', "
        f"'--res', '1.0', '-o', {str(out)!r}])\n"
        "except SystemExit as exc:\n"
        "    assert not exc.code, exc.code\n"
        "heavy = sorted(m for m in ('scipy.spatial', 'open3d', 'matplotlib') if m in sys.modules)\n"
        "assert not heavy, heavy\n"
    )
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=ROOT)
    assert r.returncode == 0, r.stderr
    assert len(SiteMap.load(out).keys) > 0


def _small_map() -> SiteMap:
    rng = np.random.default_rng(5)
    keys = np.unique(rng.integers(-50, 50, (3000, 3)), axis=0).astype(np.int32)
    return SiteMap(
        res=0.25,
        keys=keys,
        logodds=rng.normal(size=len(keys)).astype(np.float32),
        trajectory=rng.normal(size=(4, 4)),
    )


def test_gmap_members_are_stored_and_numpy_reads_them(tmp_path: Path) -> None:
    sm = _small_map()
    path = tmp_path / "m.gmap"
    sm.save(path)
    with zipfile.ZipFile(path) as zf:
        assert {i.compress_type for i in zf.infolist()} == {zipfile.ZIP_STORED}
        assert sum(i.file_size for i in zf.infolist()) == sum(
            i.compress_size for i in zf.infolist()
        )
    with np.load(path) as z:
        np.testing.assert_array_equal(z["keys"], sm.keys)


def test_deflated_gmap_of_earlier_versions_still_loads(tmp_path: Path) -> None:
    """Maps written before (deflated members) load to the same arrays as the stored ones."""
    sm = _small_map()
    stored, deflated = tmp_path / "s.gmap", tmp_path / "d.gmap"
    sm.save(stored)
    with (
        zipfile.ZipFile(stored) as src,
        zipfile.ZipFile(deflated, "w", zipfile.ZIP_DEFLATED) as dst,
    ):
        for info in src.infolist():
            dst.writestr(info.filename, src.read(info), compresslevel=1)
    assert deflated.stat().st_size < stored.stat().st_size
    a, b = SiteMap.load(stored), SiteMap.load(deflated)
    for name in ("keys", "logodds", "classes", "trajectory", "bridge_keys"):
        np.testing.assert_array_equal(getattr(a, name), getattr(b, name))
    assert a.meta_json() == b.meta_json()


def test_poses_and_tf_in_one_pass_and_no_rosbags() -> None:
    """Placing the sample log's scans reads TF and the pose topic in one pass, then the clouds,
    straight from the mcap's chunks: rosbags is never opened (every type the map reads has a
    direct decoder)."""
    from gatsbi_cli.logs import open_log
    from gatsbi_cli.logs.mcap_chunks import McapCdrBackend

    calls: list[list[str]] = []
    with open_log(SAMPLE_DATA / "box_girder.mcap") as src:
        backend = src.backend
        assert isinstance(backend, McapCdrBackend)
        read = backend.messages

        def spy(topics, *args, **kwargs):  # type: ignore[no-untyped-def]
            calls.append(sorted(topics))
            return read(topics, *args, **kwargs)

        backend.messages = spy  # type: ignore[method-assign]
        assert sum(1 for _ in src.iter_scans(end=5)) == 5  # 1 Hz clouds in [0, 5) s
        assert backend._rosbags is None
    assert calls == [["/pose", "/tf", "/tf_static"], ["/lidar/points"]]


def test_rosbags_builds_no_fallback_typestore_for_a_log_with_definitions() -> None:
    """rosbags on the same log (its reader for other mcaps) never builds its fallback
    typestores: the log defines its own types (they are built on first need: ``fallbacks``
    holds ROS2 humble's definitions)."""
    from gatsbi_cli.logs.formats import RosbagsBackend, _LazyStore

    backend = RosbagsBackend([SAMPLE_DATA / "box_girder.mcap"], "mcap (ros2 profile)", ros1=False)
    try:
        n = sum(1 for _ in backend.messages(["/pose", "/tf", "/tf_static"]))
        assert n > 100
        assert backend._fallbacks is None
        assert "sensor_msgs/msg/PointCloud2" in _LazyStore(backend).fielddefs
        assert backend._fallbacks is not None and len(backend._fallbacks) == 2
    finally:
        backend.close()


def test_track_gap_median_is_numpys() -> None:
    """The pose-gap median (no ``numpy.ma`` import) is ``np.median``, for odd and even counts."""
    from gatsbi_cli.logs.poses import _median

    rng = np.random.default_rng(8)
    for n in (1, 2, 3, 4, 7, 10, 999, 1000):
        x = np.abs(rng.normal(size=n)) * rng.uniform(1e-3, 10.0)
        assert _median(x) == float(np.median(x))

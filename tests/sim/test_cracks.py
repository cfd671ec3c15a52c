"""The crack studies: the true-surface model judged through the photos, and the map-key model."""

from __future__ import annotations

import numpy as np
import pytest

from gatsbi_cli.errors import SimError
from gatsbi_cli.mission.score import MissionPhotos
from gatsbi_cli.sim.online_score import crack_study, crack_study_map, crack_study_surface
from gatsbi_cli.sim.world import World


def plate(x1: float, y0: float, y1: float) -> World:
    """A flat bridge plate ``[0, x1] x [y0, y1]`` at z = 0.3, facing up (normal +z)."""
    v = np.array([[0, y0, 0.3], [x1, y0, 0.3], [x1, y1, 0.3], [0, y1, 0.3]], dtype=np.float64)
    return World(v, np.array([[0, 1, 2], [0, 2, 3]]), np.array([1, 1]), {})


def down_photo(x: float, y: float, z: float, yaw: float = 0.0) -> MissionPhotos:
    return MissionPhotos(
        position=np.array([[x, y, z]]),
        yaw=np.array([yaw]),
        pitch=np.array([-90.0]),
        path=np.zeros((0, 3)),
    )


def test_a_photo_that_sees_the_whole_plate_finds_every_crack() -> None:
    c = crack_study_surface(plate(4.0, 0.0, 4.0), down_photo(2.0, 2.0, 5.3), 0.5, trials=200)
    assert c["seen_surface_fraction"] == 1.0
    assert c["found_mean"] == 1.0 and c["found_std"] == 0.0
    assert c["surface_voxels"] == 64 and c["cracks_per_trial"] == 6


def test_cracks_are_found_where_the_frustum_falls() -> None:
    # 5 m above the plate, looking down with yaw 0: the 55 deg vertical field of view spans
    # x = +-5 tan(27.5 deg) = +-2.603 m, the 70 deg horizontal one y = +-3.50 m; the plate is
    # 10 m x 2 m from x = 0: the part x < 2.603 m is seen, 26.0 % of it
    c = crack_study_surface(plate(10.0, -1.0, 1.0), down_photo(0.0, 0.0, 5.3), 0.5, seed=3)
    assert c["seen_surface_fraction"] == pytest.approx(0.2603, abs=0.01)
    assert c["found_mean"] == pytest.approx(0.2603, abs=0.01)
    assert 0.0 < c["found_std"] < 0.2


def test_a_photo_from_below_or_too_far_finds_nothing() -> None:
    w = plate(4.0, 0.0, 4.0)
    below = MissionPhotos(
        np.array([[2.0, 2.0, -4.7]]), np.zeros(1), np.array([90.0]), np.zeros((0, 3))
    )
    assert crack_study_surface(w, below, 0.5, trials=50)["found_mean"] == 0.0  # back face
    assert crack_study_surface(w, down_photo(2.0, 2.0, 14.0), 0.5, trials=50)["found_mean"] == 0.0
    # incidence: from 8 m aside and 2 m up the plate is seen at about 76 deg (limit 60)
    side = MissionPhotos(
        np.array([[-8.0, 2.0, 2.3]]), np.zeros(1), np.array([-14.0]), np.zeros((0, 3))
    )
    assert crack_study_surface(w, side, 0.5, trials=50)["found_mean"] == 0.0


def test_the_map_key_model_counts_inspected_voxels_only() -> None:
    w = plate(4.0, 0.0, 4.0)
    keys = np.array([[i, j, 0] for i in range(8) for j in range(4)], dtype=np.int64)  # half
    c = crack_study(w, keys, 0.5, trials=2000, seed=1)
    assert c["surface_voxels"] == 64 and c["inspected_surface_voxels"] == 32
    assert c["found_mean"] == pytest.approx(0.5, abs=0.02)


def test_the_papers_model_on_the_map_counts_its_bridge_voxels_in_v_bi() -> None:
    """40 occupied bridge voxels (30 of them inspected), a free voxel and an obstacle voxel that
    V_BI also names (a voxel that stopped being bridge): 30 of 40 found, on average."""
    from gatsbi_cli.sitemap import CLASS_BRIDGE, CLASS_INSPECTED, CLASS_OBSTACLE, SiteMap

    keys = np.array([[i, 0, 0] for i in range(42)], dtype=np.int32)
    lo = np.full(42, 2.0, dtype=np.float32)
    lo[40] = -1.0
    cls = np.array([CLASS_INSPECTED] * 30 + [CLASS_BRIDGE] * 10 + [1, CLASS_OBSTACLE], np.int8)
    sm = SiteMap(res=0.5, keys=keys, logodds=lo, classes=cls, segmented=True)
    done = keys[[*range(30), 40, 41]].astype(np.int64)
    c = crack_study_map(sm, done, trials=4000, seed=2)
    assert c["surface_voxels"] == 40 and c["inspected_surface_voxels"] == 30
    assert c["cracks_per_trial"] == 4 and c["found_mean"] == pytest.approx(0.75, abs=0.02)
    with pytest.raises(SimError, match="no bridge voxel"):
        crack_study_map(SiteMap(res=0.5, keys=keys, logodds=lo, classes=np.ones(42, np.int8)), done)


def test_no_bridge_surface_is_a_clear_error() -> None:
    w = plate(4.0, 0.0, 4.0)
    w.labels[:] = 0
    with pytest.raises(SimError, match="no bridge surface"):
        crack_study_surface(w, down_photo(2.0, 2.0, 5.3), 0.5, trials=5)


def test_surface_under_other_geometry_is_not_exposed() -> None:
    from gatsbi_cli.sim.mesh import MeshBuilder

    # a 2 x 2 x 1 m block standing on a 4 x 4 x 1 m slab: the slab's top under the block and the
    # block's bottom (4 m^2 each) are covered, 56 of the 64 m^2 exposed
    mb = MeshBuilder()
    mb.box((0, 0, 0), (4, 4, 1), 1)
    mb.box((1, 1, 1), (3, 3, 2), 1)
    v, t, lab = mb.arrays()
    w = World(v, t, lab, {})
    c = crack_study_surface(w, down_photo(2.0, 2.0, 30.0), 0.5, trials=20)
    assert c["exposed_fraction"] == pytest.approx(56 / 64, abs=0.01)
    assert c["found_mean"] == 0.0 and c["exposed_found_mean"] == 0.0

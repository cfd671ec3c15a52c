"""Worlds: sizes and labels of every bridge kind, placement, truth-file round trip, trajectories."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from gatsbi_cli.errors import SimError
from gatsbi_cli.sim import KINDS, FlightConfig, World, build_trajectory, make_world
from gatsbi_cli.sim.world import Placement


@pytest.mark.parametrize("kind", list(KINDS))
def test_every_kind_has_realistic_size_and_labels(kind: str) -> None:
    w = make_world(kind, seed=0, offset=(0.0, 0.0, 0.0), heading_deg=0.0)
    span, width, deck = (w.meta["params"][k] for k in ("span", "width", "deck_height"))
    assert 20 <= span <= 60 and 5 <= deck <= 12
    lo, hi = w.bridge_bounds()
    # span along x plus the abutments, deck width across, top at or above the deck
    assert span <= hi[0] - lo[0] <= span + 4.0
    assert width - 0.1 <= hi[1] - lo[1] <= width + 3.0
    assert hi[2] == pytest.approx(w.meta["top"], abs=0.3)
    assert set(np.unique(w.labels)) == {0, 1, 2}
    # the deck top is a bridge surface at deck height: a ray down onto mid-deck hits label 1 there
    from gatsbi_cli.sim import cast_rays

    probe = np.array([[2.0, 0.3, deck + 20.0]])
    h = cast_rays(w, probe, np.array([[0.0, 0.0, -1.0]]))
    assert h.label[0] == 1
    assert deck - 0.05 <= probe[0, 2] - h.range[0] <= w.meta["top"] + 0.05


def test_kinds_are_different_structures() -> None:
    sizes = {k: len(make_world(k, obstacles=False, terrain=0.0).triangles) for k in KINDS}
    assert len(set(sizes.values())) == len(KINDS)


def test_parameters_change_the_bridge() -> None:
    a = make_world("steel", span=30.0, width=8.0, height=7.0, offset=(0, 0, 0))
    lo, hi = a.bridge_bounds()
    assert 30.0 <= hi[0] - lo[0] <= 34.0
    assert a.meta["deck_height"] == 7.0


def test_offset_and_heading_place_the_bridge() -> None:
    w = make_world("arch", offset=(100.0, -50.0, 0.0), heading_deg=90.0, obstacles=False)
    lo, hi = w.bridge_bounds()
    centre = (lo + hi) / 2
    assert centre[0] == pytest.approx(100.0, abs=0.1) and centre[1] == pytest.approx(-50.0, abs=0.1)
    # heading 90: the span runs north, so the bounding box is long in y
    assert hi[1] - lo[1] > 40.0 > hi[0] - lo[0]
    pl = Placement((100.0, -50.0, 0.0), math.radians(90.0))
    np.testing.assert_allclose(
        pl.to_local(pl.apply(np.array([[1.0, 2.0, 3.0]]))), [[1.0, 2.0, 3.0]], atol=1e-12
    )


def test_seed_changes_obstacles_not_bridge() -> None:
    a, b = make_world("covered", seed=1), make_world("covered", seed=2)
    np.testing.assert_array_equal(
        a.vertices[a.triangles[a.labels == 1]], b.vertices[b.triangles[b.labels == 1]]
    )
    assert not np.array_equal(a.vertices, b.vertices)
    c = make_world("covered", seed=1)
    np.testing.assert_array_equal(a.vertices, c.vertices)


def test_ground_is_zero_at_home_and_obstacles_exist() -> None:
    w = make_world("box_girder", seed=4)
    assert w.distance(np.zeros((1, 3)))[0] < 0.02
    counts = w.counts()
    assert counts["other"] > 100 and counts["ground"] > 1000 and counts["bridge"] > 100
    flat = make_world("box_girder", seed=4, obstacles=False, terrain=0.0)
    assert "other" not in flat.counts()


def test_truth_file_round_trip(tmp_path: Path) -> None:
    w = make_world("iron_truss", seed=7)
    w.meta["home"] = [38.9897, -76.9378, 40.0]
    p = tmp_path / "truth.npz"
    w.save(p)
    r = World.load(p)
    np.testing.assert_array_equal(r.vertices, w.vertices)
    np.testing.assert_array_equal(r.triangles, w.triangles)
    np.testing.assert_array_equal(r.labels, w.labels)
    assert r.triangles.dtype == np.int32 and r.labels.dtype == np.uint8
    assert r.meta["kind"] == "iron_truss" and r.meta["home"] == [38.9897, -76.9378, 40.0]
    assert r.meta["params"]["seed"] == 7
    with np.load(p) as z:
        assert set(z.files) == {"vertices", "triangles", "labels", "meta"}


def test_bad_world_inputs(tmp_path: Path) -> None:
    with pytest.raises(SimError, match="unknown bridge kind 'suspension'"):
        make_world("suspension")
    with pytest.raises(SimError, match="--span"):
        make_world("arch", span=-5.0)
    with pytest.raises(SimError, match="does not exist"):
        World.load(tmp_path / "nope.npz")
    bad = tmp_path / "bad.npz"
    bad.write_bytes(b"not a zip")
    with pytest.raises(SimError, match="not a gatsbi world file"):
        World.load(bad)
    good = tmp_path / "good.npz"
    make_world("covered", obstacles=False).save(good)
    cut = tmp_path / "cut.npz"
    cut.write_bytes(good.read_bytes()[: good.stat().st_size // 2])
    with pytest.raises(SimError, match="not a gatsbi world file"):
        World.load(cut)
    other = tmp_path / "other.npz"
    np.savez(other, a=np.zeros(3))
    with pytest.raises(SimError, match="not a gatsbi world file"):
        World.load(other)


def test_trajectory_takes_off_laps_both_sides_and_lands() -> None:
    w = make_world("arch", seed=0, heading_deg=30.0)
    cfg = FlightConfig(speed=3.0, laps=1)
    tr = build_trajectory(w, cfg)
    np.testing.assert_allclose(tr.p[0], [0, 0, 0.3], atol=1e-9)
    np.testing.assert_allclose(tr.p[-1], [0, 0, 0.3], atol=0.05)
    speed = np.linalg.norm(np.diff(tr.p, axis=0), axis=1) / np.diff(tr.t)
    assert speed.max() < 3.0 * 1.05
    lo, hi = w.bridge_bounds()
    centre = (lo + hi) / 2
    for h in tr.heights:
        at = np.abs(tr.p[:, 2] - h) < 0.05
        ang = np.unwrap(np.arctan2(tr.p[at, 1] - centre[1], tr.p[at, 0] - centre[0]))
        assert ang.max() - ang.min() > 2 * math.pi * 0.97  # one full lap around the bridge
        # the lap keeps the standoff from the bridge
        d = w.distance(tr.p[at][::50])
        assert d.min() > 2.0
    # heading faces the bridge axis on the laps (within a few degrees after smoothing)
    from gatsbi_cli.sim.flight import nearest_on_axis

    at = np.abs(tr.p[:, 2] - tr.heights[0]) < 0.05
    look = nearest_on_axis(w, tr.p[at, :2]) - tr.p[at, :2]
    err = np.angle(np.exp(1j * (tr.yaw[at] - np.arctan2(look[:, 1], look[:, 0]))))
    assert np.percentile(np.abs(err), 95) < math.radians(5.0)
    # yaw rate stays smooth
    assert np.abs(np.diff(tr.yaw) / np.diff(tr.t)).max() < 0.6


def test_flight_through_an_obstacle_is_refused() -> None:
    from gatsbi_cli.sim import simulate_flight

    w = make_world("arch", seed=0)
    with pytest.raises(SimError, match="passes .* m from the world"):
        simulate_flight(w, FlightConfig(heights=(5.0,), standoff=1.0, duration=60.0))


def test_a_500_m_span_is_built_and_above_the_limit_is_refused() -> None:
    """Spans up to MAX_SPAN_M are accepted: a 500 m box girder along x is 500 m long (plus its
    abutment seats, as at 30 m); one metre above the limit gives a SimError naming --span."""
    from gatsbi_cli.sim.world import MAX_SPAN_M

    lo, hi = make_world("box_girder", span=500.0, offset=(0, 0, 0), obstacles=False).bridge_bounds()
    assert 500.0 <= hi[0] - lo[0] <= 504.0
    with pytest.raises(SimError, match="--span between 10 and 1000"):
        make_world("box_girder", span=MAX_SPAN_M + 1.0)

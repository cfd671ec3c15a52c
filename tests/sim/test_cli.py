"""``gatsbi sim`` end to end: help, a small real run, one-line errors that write nothing, sample_data."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from tests.conftest import SAMPLE_DATA, run_cli, run_gatsbi

SMALL = [
    "--span",
    "24",
    "--width",
    "6",
    "--deck-height",
    "6",
    "--duration",
    "20",
    "--decimate",
    "10",
    "--azimuth-step",
    "3",
]


def test_help_documents_every_parameter() -> None:
    code, out, _ = run_cli(["sim", "--help"])
    assert code == 0
    for opt in [
        "--bridge", "--out", "--truth", "--seed", "--format", "--span", "--width", "--deck-height", "--offset",
        "--heading", "--standoff", "--height", "--laps", "--speed", "--duration", "--azimuth-step", "--noise",
        "--dropout", "--decimate", "--home", "--bridge-topic", "--extrinsic", "--compression", "--obstacles",
    ]:  # fmt: skip
        assert opt in out, opt
    for kind in ("arch", "box_girder", "covered", "iron_truss", "steel"):
        assert kind in out


def test_small_run_writes_log_and_truth(tmp_path: Path) -> None:
    out, truth = tmp_path / "c.bag", tmp_path / "c_truth.npz"
    code, stdout, err = run_cli(
        ["sim", "--bridge", "covered", "--out", str(out), "--truth", str(truth), "--seed", "3", "--json",
         "--home", "47.0,8.0,400", *SMALL]
    )  # fmt: skip
    assert code == 0, err
    summary = json.loads(stdout)
    assert summary["format"] == "ros1" and summary["scans"] == 20 and summary["points"] > 1000
    assert "/lidar/bridge_points" not in summary["topics"] and "/lidar/points" in summary["topics"]
    assert out.stat().st_size == summary["bytes"]
    assert "wrote" in err
    from gatsbi_cli.sim import World

    w = World.load(truth)
    assert w.meta["kind"] == "covered" and w.meta["home"] == [47.0, 8.0, 400.0]
    assert w.meta["params"]["span"] == 24.0 and w.meta["log"]["scans"] == 20
    assert w.meta["flight"]["lidar"]["azimuth_step_deg"] == 3.0
    code, stdout, err = run_cli(
        [
            "sim",
            "--bridge",
            "covered",
            "--out",
            str(tmp_path / "b.mcap"),
            "--bridge-topic",
            "on",
            "--json",
            *SMALL,
        ]
    )
    assert code == 0, err
    assert "/lidar/bridge_points" in json.loads(stdout)["topics"]


@pytest.mark.parametrize(
    ("args", "code", "match"),
    [
        (["--bridge", "suspension"], 2, "'suspension' is not one of"),
        (["--bridge", "arch", "--azimuth-step", "0"], 2, "--azimuth-step 0.0"),
        (["--bridge", "arch", "--home", "95,0,0"], 2, "not a valid latitude"),
        (["--bridge", "arch", "--offset", "1,2"], 2, "--offset '1,2' must be 3"),
        (["--bridge", "arch", "--height", "abc"], 2, "--height 'abc'"),
        (["--bridge", "arch", "--laps", "0"], 2, "--laps 0"),
        (["--bridge", "arch", "--span", "1500"], 2, "--span between 10 and 1000"),
        (["--bridge", "arch", "--compression", "zstd"], 2, "not available for ros1"),
        (["--bridge", "arch", "--standoff", "1", "--height", "5"], 2, "passes .* m from the world"),
    ],
)
def test_bad_values_give_one_line_and_no_output(
    tmp_path: Path, args: list[str], code: int, match: str
) -> None:
    import re

    out = tmp_path / "x.bag"
    rc, _, err = run_cli(["sim", "--out", str(out), "--truth", str(tmp_path / "t.npz"), *args])
    assert rc == code, err
    lines = err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error: ") and re.search(match, lines[0]), err
    assert list(tmp_path.iterdir()) == []


def test_unknown_suffix_is_a_clear_error_without_traceback(tmp_path: Path) -> None:
    r = run_gatsbi(["sim", "--bridge", "arch", "--out", str(tmp_path / "x.txt")])
    assert r.returncode == 2  # every sim parameter is an option: usage
    assert "Traceback" not in r.stderr and "suffix '.txt'" in r.stderr
    assert list(tmp_path.iterdir()) == []


@pytest.mark.parametrize(
    ("name", "clouds", "kind"), [("box_girder.mcap", 1, "box_girder"), ("arch.bag", 2, "arch")]
)
def test_sample_data_is_small_and_described(name: str, clouds: int, kind: str) -> None:
    from rosbags.highlevel import AnyReader

    from gatsbi_cli.sim import World

    log = SAMPLE_DATA / name
    assert log.stat().st_size <= 8 * 1024 * 1024
    with AnyReader([log]) as r:
        counts = {c.topic: c.msgcount for c in r.connections}
        types = {c.topic: c.msgtype for c in r.connections}
    assert sum(t == "sensor_msgs/msg/PointCloud2" for t in types.values()) == clouds
    assert counts["/lidar/points"] > 100 and counts["/pose"] > 2000 and counts["/fix"] > 500
    w = World.load(SAMPLE_DATA / name.replace(".mcap", "_truth.npz").replace(".bag", "_truth.npz"))
    assert w.meta["kind"] == kind and w.meta["log"]["path"] == name
    assert w.meta["log"]["scans"] == counts["/lidar/points"]
    readme = (SAMPLE_DATA / "README.md").read_text()
    assert f"--out {name}" in readme
    assert np.isfinite(w.vertices).all()


def test_gatsbi_info_describes_a_sim_log(tmp_path: Path) -> None:
    out = tmp_path / "s.mcap"
    code, _, err = run_cli(["sim", "--bridge", "steel", "--out", str(out), *SMALL])
    assert code == 0, err
    code, stdout, err = run_cli(["info", str(out), "--json"])
    assert code == 0, err
    doc = json.loads(stdout)
    topics = {t["name"]: t for t in doc["topics"]}
    assert set(topics) == {"/lidar/points", "/tf", "/tf_static", "/pose", "/fix"}
    assert topics["/lidar/points"]["count"] == 20 and topics["/lidar/points"]["frame_ids"] == [
        "lidar"
    ]
    assert topics["/pose"]["count"] == 401 and topics["/pose"]["frame_ids"] == ["map"]
    assert doc["duration_s"] == pytest.approx(20.1, abs=0.11)
    assert (
        doc["choice"]["cloud"]["topic"] == "/lidar/points"
        and doc["choice"]["geo"]["topic"] == "/fix"
    )
    edges = {(e["parent"], e["child"], e["static"]) for e in doc["tf"]["edges"]}
    assert edges == {("map", "base_link", False), ("base_link", "lidar", True)}


def test_sample_readme_command_regenerates_box_girder(tmp_path: Path) -> None:
    """The README's command still makes the committed sample (bytes may differ across CPUs/versions)."""
    import re
    import shlex

    from gatsbi_cli.sim import World

    readme = (SAMPLE_DATA / "README.md").read_text()
    line = next(
        ln for ln in readme.splitlines() if re.match(r"gatsbi sim --bridge box_girder ", ln)
    )
    args = shlex.split(line)[1:]
    args = [str(tmp_path / a) if a.endswith((".mcap", ".npz")) else a for a in args]
    code, _, err = run_cli([*args, "--json"])
    assert code == 0, err
    new, old = (
        World.load(tmp_path / "box_girder_truth.npz"),
        World.load(SAMPLE_DATA / "box_girder_truth.npz"),
    )
    np.testing.assert_allclose(new.vertices, old.vertices, atol=1e-9)
    np.testing.assert_array_equal(new.labels, old.labels)
    assert new.meta["log"]["scans"] == old.meta["log"]["scans"]
    assert (
        abs(new.meta["log"]["points"] - old.meta["log"]["points"])
        <= 0.002 * old.meta["log"]["points"]
    )
    size_new, size_old = (
        (tmp_path / "box_girder.mcap").stat().st_size,
        (SAMPLE_DATA / "box_girder.mcap").stat().st_size,
    )
    assert abs(size_new - size_old) <= 0.01 * size_old
